"""The resolvers dom's configs use (``${dom_run_dir:...}``, ``${dom_label:...}``, ...), and the refusal of a
mandatory value (``???``) nobody gave, which ``dom_run_dir`` runs before Hydra makes a run directory."""

from __future__ import annotations

import secrets
from collections.abc import Iterator
from functools import cache

from omegaconf import DictConfig, OmegaConf

from dom_experiments.config.sources import CONFIG_DIR, PLUGIN_ENTRY_POINTS, discover


@cache
def run_token() -> str:
    """Six hex digits drawn once per process: makes each run directory name unique."""
    return secrets.token_hex(3)


def run_dir(resume: str | None, new: str) -> str:
    """The run directory: ``resume`` when resuming a run, else the ``new`` one."""
    return resume if resume else new


def label(preset: str | None, *options: str) -> str:
    """A run's label (in its directory's name): its ``preset`` when it has one, else its chosen ``options``
    (perception, controller), ``_``-joined."""
    return preset if preset else "_".join(options)


def launch_subdir(resume: str | None, stamp: str) -> str:
    """Where Hydra records a launch (``hydra.output_subdir``): ``.hydra`` for a new run; for a resumed one a
    per-launch ``.hydra/resume_<stamp>_<token>``, so the record of how the run started is never rewritten."""
    return f".hydra/resume_{stamp}_{run_token()}" if resume else ".hydra"


def _run_dir_resolver(resume: str | None, new: str, *, _root_: DictConfig) -> str:
    """``${dom_run_dir:...}``: :func:`run_dir`, after :func:`refuse_missing_values` on the whole config. Hydra
    resolves the run directory before it makes it, so a mandatory value left out fails before anything is written."""
    refuse_missing_values(_root_)
    return run_dir(resume, new)


def model_weights(model: str | None, task: str, default: str | None) -> str | None:
    """``${dom_model_weights:model,task,default}``, a learned perception config's ``weights``: its own ``default``
    file where ``model`` is null, else the file of the model so named in ``models/perception/manifest.json`` for
    ``task`` (:func:`perception.common.model_manifest.model_file`), relative to the checkout as the configs' own."""
    if model is None:
        return default
    from perception.common.model_manifest import model_file  # here: importing perception loads torch

    return str(model_file(model, task).relative_to(CONFIG_DIR.parent))


def register_resolvers() -> None:
    """Register ``${dom_run_token:}``, ``${dom_run_dir:resume,new}``, ``${dom_launch_subdir:resume,stamp}``,
    ``${dom_label:preset,option,...}`` (:func:`label`) and ``${dom_model_weights:model,task,default}``
    (:func:`model_weights`) with OmegaConf (idempotent). ``dom_run_dir`` also refuses a config with a mandatory
    value (``???``) left out (:func:`refuse_missing_values`)."""
    for name, resolver in (("dom_run_token", run_token), ("dom_run_dir", _run_dir_resolver),
                           ("dom_launch_subdir", launch_subdir), ("dom_label", label),
                           ("dom_model_weights", model_weights)):
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, resolver)


def _missing_keys(cfg: DictConfig, prefix: str = "") -> Iterator[str]:
    """Full keys of ``cfg`` whose value is ``???`` (Hydra's own ``hydra`` node aside), resolving nothing (so it can
    run inside a resolver)."""
    for key, value in cfg.items_ex(resolve=False):
        if not prefix and key == "hydra":
            continue
        if OmegaConf.is_missing(cfg, key):
            yield f"{prefix}{key}"
        elif isinstance(value, DictConfig) and not value._is_none():
            yield from _missing_keys(value, f"{prefix}{key}.")


def refuse_missing_values(cfg: DictConfig) -> None:
    """``ValueError`` naming each key of ``cfg`` (Hydra's own ``hydra`` node aside) still ``???`` (a mandatory value
    nobody gave), and for an argument of a plugin's signature config the plugin; nothing when all are set."""
    missing = list(_missing_keys(cfg))
    if not missing:
        return
    made = {(plugin.group, plugin.name): plugin for plugin in discover()[2]}

    def plugin_of(key: str) -> str:
        group, _, argument = key.partition(".")
        name = OmegaConf.select(cfg, f"{group}.name", default=None, throw_on_resolution_failure=False) \
            if group in PLUGIN_ENTRY_POINTS else None
        plugin = made.get((group, name))
        if plugin is None or argument not in plugin.required:
            return ""
        return f" (an argument without a default of {group} {name!r}, {plugin.origin})"

    what = "; ".join(key + plugin_of(key) for key in missing)
    raise ValueError(f"Missing mandatory value: {what}; pass " + " ".join(f"{key}=<value>" for key in missing))
