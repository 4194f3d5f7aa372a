"""Hydra plumbing: where dom's configs live, what installed packages add, how tools compose an experiment, and
the typed schemas of plugin arguments.

* :mod:`.sources`: dom's ``configs/`` and installed packages' configs (:func:`extend_search_path`, called by
  dom's Hydra SearchPathPlugin before every composition);
* :mod:`.resolvers`: ``${dom_run_dir:...}`` and the other resolvers the configs use;
* :mod:`.compose`: :func:`compose_experiment`, :func:`group_config`, :func:`perception_config` for tools and tests;
* :mod:`.plugin_schema`: a plugin's arguments as a dataclass schema, from its signature.
"""

from dom_experiments.config.compose import (
                                            EXPERIMENT,
                                            GROUPS,
                                            compose_experiment,
                                            group_config,
                                            perception_config,
                                            perception_overrides,
                                            task_name,
)
from dom_experiments.config.resolvers import refuse_missing_values, register_resolvers
from dom_experiments.config.sources import (
                                            CONFIG_DIR,
                                            ConfigClashError,
                                            available_options,
                                            extend_search_path,
                                            group_options,
                                            signature_config,
)

__all__ = ["CONFIG_DIR", "EXPERIMENT", "GROUPS", "ConfigClashError", "available_options", "compose_experiment",
           "extend_search_path", "group_config", "group_options", "perception_config", "perception_overrides",
           "refuse_missing_values", "register_resolvers", "signature_config", "task_name"]
