"""Where dom's Hydra configs live, and the resolvers they use.

``configs/`` holds the groups ``task/``, ``perception/`` and ``controller/`` and the top-level
``experiment.yaml`` that composes one of each.
"""

from __future__ import annotations

import secrets
from collections.abc import Sequence
from functools import cache
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
EXPERIMENT = "experiment"
GROUPS = ("task", "perception", "controller")


@cache
def run_token() -> str:
    """Six hex digits drawn once per process: makes each run directory name unique."""
    return secrets.token_hex(3)


def run_dir(resume: str | None, new: str) -> str:
    """The run directory: ``resume`` when resuming a run, else the ``new`` one."""
    return resume if resume else new


def launch_subdir(resume: str | None, stamp: str) -> str:
    """Where Hydra records a launch (``hydra.output_subdir``): ``.hydra`` for a new run; for a resumed one a
    per-launch ``.hydra/resume_<stamp>_<token>``, so the record of how the run started is never rewritten."""
    return f".hydra/resume_{stamp}_{run_token()}" if resume else ".hydra"


def register_resolvers() -> None:
    """Register ``${dom_run_token:}``, ``${dom_run_dir:resume,new}`` and ``${dom_launch_subdir:resume,stamp}``
    with OmegaConf (idempotent)."""
    for name, resolver in (("dom_run_token", run_token), ("dom_run_dir", run_dir),
                           ("dom_launch_subdir", launch_subdir)):
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, resolver)


def compose_experiment(overrides: Sequence[str]) -> dict:
    """The experiment config ``tools/run.py`` would run for these command-line ``overrides``, resolved, as a
    plain dict (Hydra's own ``hydra.*`` overrides and flags are left out)."""
    register_resolvers()
    kept = [o for o in overrides if not o.startswith(("-", "hydra.", "hydra/", "+hydra", "~hydra"))]
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(EXPERIMENT, overrides=kept)
    return OmegaConf.to_container(cfg, resolve=True)


def group_config(group: str, option: str, overrides: Sequence[str] = ()) -> dict:
    """``configs/<group>/<option>.yaml`` composed (its defaults list included), as a plain dict; ``overrides``
    (e.g. ``["task=square_grab"]``) set the rest of the experiment its interpolations read."""
    if option not in group_options(group):
        raise ValueError(f"no {group} config {option!r}; choose from {group_options(group)}")
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(EXPERIMENT, overrides=[f"{group}={option}", *overrides])
    return OmegaConf.to_container(cfg[group], resolve=True)


def task_name(env_id: str) -> str:
    """The ``configs/task`` option (e.g. ``"slit_open"``) whose ``env_id`` is ``env_id``; ValueError if none."""
    for option in group_options("task"):
        if group_config("task", option)["env_id"] == env_id:
            return option
    raise ValueError(f"no configs/task option has env_id {env_id!r}")


def group_options(group: str) -> list[str]:
    """Names of the options of a config group, e.g. ``group_options("task")``."""
    return sorted(p.stem for p in (CONFIG_DIR / group).glob("*.yaml"))
