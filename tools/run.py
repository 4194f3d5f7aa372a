"""Run an experiment composed from configs/ (Hydra): ``python tools/run.py task=... controller=...``.

Until the closed loop exists, this prints the composed config and the registered plugins, builds the
chosen plugins, and steps the task's env with its camera, saving frames into the run directory.
"""

from __future__ import annotations

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

import control_plugins
import perception
from dom_tasks.camera_check import step_with_camera
from dom_tasks.config import CONFIG_DIR, EXPERIMENT, register_resolvers

register_resolvers()


@hydra.main(config_path=str(CONFIG_DIR), config_name=EXPERIMENT, version_base="1.3")
def main(cfg: DictConfig) -> None:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    print(OmegaConf.to_yaml(cfg))
    print(f"perception plugins: {', '.join(perception.available())}")
    print(f"controller plugins: {', '.join(control_plugins.available())}")
    extractor = perception.make(OmegaConf.to_container(cfg.perception))
    controller = control_plugins.make(OmegaConf.to_container(cfg.controller))
    print(f"built: perception={type(extractor).__name__}, controller={type(controller).__name__}")
    summary = step_with_camera(cfg.task.env_id, cfg.task.env_kwargs, cfg.steps, cfg.seed, run_dir)
    print(
        f"{summary['env_id']}: {summary['steps']} steps, {summary['mean_step_ms']:.1f} ms/step, "
        f"camera '{summary['camera']}' {summary['frame_shape']}, mean RGB {summary['frame_mean_rgb']:.1f}"
    )
    print("frames: " + ", ".join(summary["frames"]))
    print(f"run directory: {run_dir}")


if __name__ == "__main__":
    main()
