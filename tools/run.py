"""Run an experiment composed from configs/ (Hydra): ``python tools/run.py task=... perception=... controller=...``.

Each run gets a new directory under runs/; ``resume=<run dir>`` finishes an interrupted run (finished trials
are kept). Prints the summary table and where the figures are.
"""

from __future__ import annotations

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

import control_plugins
import perception
from dom_experiments import run_experiment
from dom_experiments.config import CONFIG_DIR, EXPERIMENT, register_resolvers

register_resolvers()


@hydra.main(config_path=str(CONFIG_DIR), config_name=EXPERIMENT, version_base="1.3")
def main(cfg: DictConfig) -> None:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    print(OmegaConf.to_yaml(cfg, resolve=True))
    print(f"perception plugins: {', '.join(perception.available())}")
    print(f"controller plugins: {', '.join(control_plugins.available())}")
    experiment = OmegaConf.to_container(cfg, resolve=True)
    experiment.pop("resume")
    summary = run_experiment(experiment, run_dir)
    print((run_dir / "summary.md").read_text())
    for trial in summary["trials"]:
        print(f"seed {trial['seed']}: " + (", ".join(trial["figures"]) if "figures" in trial else "crashed"))
    print(f"run directory: {run_dir}")


if __name__ == "__main__":
    main()
