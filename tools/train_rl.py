"""Train an RL baseline on a task: ``python tools/train_rl.py task=slit_open algo=ppo|sac total_timesteps=N``.

Configured by ``configs/train_rl.yaml`` (Hydra). Each run gets a new directory under runs/train_rl/ with
checkpoints, ``best/`` and ``final/`` policies, TensorBoard logs and ``learning_curve.png`` (see
:mod:`dom_experiments.rl_training.training`); ``resume=<run dir>`` continues from its latest checkpoint. Prints
the training speed in environment steps per second (all envs together, evaluation time included).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from control_plugins.rl.checkpoint import load_metadata
from dom_experiments.config import CONFIG_DIR, register_resolvers
from dom_experiments.config.plugin_schema import refuse_unknown_keys
from dom_experiments.rl_training.schema import TrainRLToolSchema
from dom_experiments.rl_training.training import latest_checkpoint, train_policy
from dom_experiments.storage.run_directory import launch

register_resolvers()
log = logging.getLogger("tools.train_rl")


@hydra.main(config_path=str(CONFIG_DIR), config_name="train_rl", version_base="1.3")
def main(cfg: DictConfig) -> None:
    """Train into the run directory; what it does goes to the console and ``train_rl.log``."""
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    with launch(run_dir):
        config = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
        refuse_unknown_keys(config, TrainRLToolSchema, "tools/train_rl.py's config")
        config.pop("resume")
        torch.set_num_threads(config.pop("torch_threads"))
        log.info("training:\n" + OmegaConf.to_yaml(config))
        latest = latest_checkpoint(run_dir)
        start_steps = 0 if latest is None else int(latest.name.removeprefix("step_"))
        start = time.perf_counter()
        final = train_policy(config, run_dir)
    elapsed = time.perf_counter() - start
    steps = load_metadata(final).num_timesteps - start_steps
    log.info(f"trained {steps} environment steps in {elapsed:.1f} s: {steps / elapsed:.1f} steps/s "
             f"({config['n_envs']} env(s), {config['algo']}, evaluation and start-up included)")
    log.info(f"policy: {final}; best: {run_dir / 'best'}; learning curve: {run_dir / 'learning_curve.png'}")
    log.info(f"evaluate: python tools/run.py task={config['task']['name']} controller=rl "
             f"controller.checkpoint={final}")


if __name__ == "__main__":
    main()
