"""Collect a task's perception datasets and G-DOOM motion data: ``python tools/collect.py task=slit_open``.

Configured by ``configs/collect.yaml`` (Hydra; ``task=slit_open|square_grab|letter_shape``, ``sets.train.*``,
``sets.eval.*``, ``num_points``, ...). Writes ``train``/``eval`` datasets (``perception.common.dataset`` format) and
their ``*_motions.npz`` (``MotionSequences``) into ``out_dir`` (default ``data/<task>/``); see
:mod:`dom_experiments.collection.datasets`. Rerunning an interrupted collection resumes it. Prints, per set, the wall
time per new frame (the collection's cost on this machine). Every option is checked before the env is built or
a file written (:class:`~dom_experiments.collection.CollectionConfig`): a bad one is refused naming it, its value
and what is allowed.
"""

from __future__ import annotations

import json

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from dom_experiments.collection import CollectionConfig, SetSpec, collect
from dom_experiments.collection.schema import CollectToolSchema
from dom_experiments.config import CONFIG_DIR, register_resolvers
from dom_experiments.config.plugin_schema import refuse_unknown_keys
from dom_experiments.storage.run_directory import launch
from dom_tasks.common.checks import is_integer, require

register_resolvers()


@hydra.main(config_path=str(CONFIG_DIR), config_name="collect", version_base="1.3")
def main(cfg: DictConfig) -> None:
    """Collect into the output directory (claimed and locked by dom's guard: configs/collect.yaml)."""
    with launch(HydraConfig.get().runtime.output_dir):
        collect_sets(cfg)


def collect_sets(cfg: DictConfig) -> None:
    """Check every option, then collect ``cfg``'s sets into ``cfg.out_dir`` (resuming what is there)."""
    refuse_unknown_keys(OmegaConf.to_container(cfg), CollectToolSchema, "tools/collect.py's config")
    sets = tuple(SetSpec(name=name, **OmegaConf.to_container(spec)) for name, spec in cfg.sets.items())
    config = CollectionConfig(env_id=cfg.task.env_id, sets=sets, env_kwargs=OmegaConf.to_container(cfg.task.env_kwargs),
                              seed=cfg.seed, num_points=cfg.num_points, max_restarts=cfg.max_restarts,
                              subsets=cfg.subsets, sampling=cfg.sampling, **OmegaConf.to_container(cfg.cloud))
    require("threads", cfg.threads, is_integer(cfg.threads) and cfg.threads >= 1, "a positive integer")
    torch.set_num_threads(cfg.threads)
    report = collect(config, cfg.out_dir, episode_budget=cfg.episode_budget, progress=cfg.progress)
    print(f"{cfg.task.name} -> {cfg.out_dir}")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
