"""dom's Hydra SearchPathPlugin: installed packages' configs for dom's apps (docs/plugins.md).

Hydra imports every module under the ``hydra_plugins`` namespace package when any Hydra app starts, so this one
imports nothing of dom until it sees dom's ``configs/`` on an app's search path; then
:func:`dom_experiments.config.extend_search_path` appends the config folders installed packages declare (entry
points ``dom.configs``) and stores the configs of YAML-less plugins in the ConfigStore, and
each room's ``store_schemas`` stores the typed schemas of the experiment and the tools' configs.
"""

from __future__ import annotations

from importlib.util import find_spec
from pathlib import Path

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin


def _dom_config_dir() -> Path | None:
    """dom's ``configs/`` (``dom_experiments.config.CONFIG_DIR``) found without importing dom; None if absent."""
    spec = find_spec("dom_experiments")
    if spec is None or spec.origin is None:
        return None
    return Path(spec.origin).resolve().parents[1] / "configs"


def _is_dom_app(search_path: ConfigSearchPath) -> bool:
    config_dir = _dom_config_dir()
    if config_dir is None:
        return False
    for element in search_path.get_path():
        path = element.path or ""
        if not path.startswith("pkg://") and Path(path.removeprefix("file://")).resolve() == config_dir:
            return True
    return False


def _schema_stores() -> list:
    """The typed schemas of dom's configs, each room's ``store_schemas``: the experiment (``tools/run.py``), the
    study, collection and training tools'."""
    from dom_experiments.collection import schema as collection
    from dom_experiments.config import perception_training_schema as train_perception
    from dom_experiments.loop import schema as loop
    from dom_experiments.rl_training import schema as rl_training
    from dom_experiments.study import schema as study

    return [loop.store_schemas, study.store_schemas, collection.store_schemas, train_perception.store_schemas,
            rl_training.store_schemas]


class DomSearchPathPlugin(SearchPathPlugin):
    """Adds installed packages' config folders (and YAML-less plugins' configs) to dom's apps' search path."""

    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        if _is_dom_app(search_path):
            from dom_experiments.config import extend_search_path

            extend_search_path(search_path)
            for store_schemas in _schema_stores():
                store_schemas()
