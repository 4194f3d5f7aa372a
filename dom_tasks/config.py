"""Where dom's Hydra configs live, and the resolvers they use.

``configs/`` holds the groups ``task/``, ``perception/`` and ``controller/`` and the top-level
``experiment.yaml`` that composes one of each.
"""

from __future__ import annotations

import secrets
from functools import cache
from pathlib import Path

from omegaconf import OmegaConf

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
EXPERIMENT = "experiment"
GROUPS = ("task", "perception", "controller")


@cache
def run_token() -> str:
    """Six hex digits drawn once per process: makes each run directory name unique."""
    return secrets.token_hex(3)


def register_resolvers() -> None:
    """Register ``${dom_run_token:}`` with OmegaConf (idempotent)."""
    if not OmegaConf.has_resolver("dom_run_token"):
        OmegaConf.register_new_resolver("dom_run_token", run_token)


def group_options(group: str) -> list[str]:
    """Names of the options of a config group, e.g. ``group_options("task")``."""
    return sorted(p.stem for p in (CONFIG_DIR / group).glob("*.yaml"))
