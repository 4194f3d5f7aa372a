"""Experiment and group configs composed as ``tools/run.py`` would compose them, for tools and tests."""

from __future__ import annotations

from collections.abc import Sequence

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, OmegaConf

from dom_experiments.config.resolvers import register_resolvers
from dom_experiments.config.sources import CONFIG_DIR, available_options, group_options

EXPERIMENT = "experiment"
"""The top-level config (``configs/experiment.yaml``)."""
GROUPS = ("task", "perception", "controller")
"""The plugin groups an experiment composes one option of each."""


def compose_experiment(overrides: Sequence[str]) -> dict:
    """The experiment config ``tools/run.py`` would run for these command-line ``overrides``, resolved, as a
    plain dict (Hydra's own ``hydra.*`` overrides and flags are left out). Inside a running Hydra app over dom's
    ``configs/`` (``tools/study.py``) it composes through that app's Hydra, which cannot be initialised twice."""
    register_resolvers()
    kept = [o for o in overrides if not o.startswith(("-", "hydra.", "hydra/", "+hydra", "~hydra"))]
    return OmegaConf.to_container(_compose(kept), resolve=True)


def _compose(overrides: Sequence[str]) -> DictConfig:
    """The experiment config for ``overrides``: through the running Hydra app's (its config path must be dom's
    ``configs/``: ``tools/study.py``, ``tools/train_perception.py``), which cannot be initialised twice, or a
    Hydra of its own."""
    register_resolvers()
    if GlobalHydra.instance().is_initialized():
        return compose(EXPERIMENT, overrides=list(overrides))
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        return compose(EXPERIMENT, overrides=list(overrides))


def group_config(group: str, option: str, overrides: Sequence[str] = ()) -> dict:
    """``configs/<group>/<option>.yaml`` composed (its defaults list included), as a plain dict; ``overrides``
    (e.g. ``["task=square_grab"]``) set the rest of the experiment its interpolations read. ``option`` may also
    be one an installed package adds (:func:`available_options`)."""
    if option not in available_options(group):
        raise ValueError(f"no {group} config {option!r}; choose from {available_options(group)}")
    return OmegaConf.to_container(_compose([f"{group}={option}", *overrides])[group], resolve=True)


def perception_overrides(spec: str) -> list[str]:
    """The experiment overrides that select perception ``spec``: a ``configs/perception`` option (``oracle``,
    ``keygrid``: ``["perception=keygrid"]``), or a model of ``models/perception/manifest.json`` by name
    (``keygrid_fast_fixed_pixels``: its family, its size and the model: ``["perception=keygrid",
    "perception_sizes@perception=fast", "perception.model=keygrid_fast_fixed_pixels"]``), so that tools can take
    either as one word. ValueError naming both lists for anything else."""
    from perception.common.model_manifest import load_manifest

    if spec in available_options("perception"):
        return [f"perception={spec}"]
    models = load_manifest()
    if spec in models:
        entry = models[spec]
        return [f"perception={entry.family}", f"perception_sizes@perception={entry.size}", f"perception.model={spec}"]
    raise ValueError(f"{spec!r} is neither a perception option ({', '.join(available_options('perception'))}) nor a "
                     f"model of models/perception/manifest.json ({', '.join(sorted(models))})")


def perception_config(spec: str, overrides: Sequence[str] = ()) -> dict:
    """The resolved perception config of :func:`perception_overrides` ``(spec)`` with ``overrides`` (e.g.
    ``["task=square_grab"]``), as a plain dict."""
    return OmegaConf.to_container(_compose([*perception_overrides(spec), *overrides])["perception"], resolve=True)


def task_name(env_id: str) -> str:
    """The ``configs/task`` option (e.g. ``"slit_open"``) whose ``env_id`` is ``env_id``; ValueError if none."""
    for option in group_options("task"):
        if group_config("task", option)["env_id"] == env_id:
            return option
    raise ValueError(f"no configs/task option has env_id {env_id!r}")
