"""Run an experiment composed from configs/ (Hydra): ``python tools/run.py task=... perception=... controller=...``.

Each run gets a new directory under runs/; ``resume=<run dir>`` finishes an interrupted run (finished trials
are kept). A resume of a missing directory, or of one holding another experiment, is refused before anything
is written (the differing keys named). ``hydra.run.dir`` may name a new or empty directory only (or a run's, with
``resume=``); a directory in use by another launch is refused naming it (:mod:`dom_experiments.storage.run_directory`).
A launch that fails before its first trial leaves the file system as it found it. Prints the summary table and
where the figures are.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

import control_plugins
import perception
from dom_experiments import run_experiment
from dom_experiments.config import CONFIG_DIR, EXPERIMENT, compose_experiment, register_resolvers
from dom_experiments.loop.runner import check_resume
from dom_experiments.storage.run_directory import launch

register_resolvers()
log = logging.getLogger("tools.run")


@hydra.main(config_path=str(CONFIG_DIR), config_name=EXPERIMENT, version_base="1.3")
def main(cfg: DictConfig) -> None:
    """Run the composed experiment into its run directory; everything said goes to the console and ``run.log``."""
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    with launch(run_dir):
        log.info("experiment:\n" + OmegaConf.to_yaml(cfg, resolve=True))
        log.info(f"perception plugins: {', '.join(perception.available())}; "
                 f"controller plugins: {', '.join(control_plugins.available())}")
        experiment = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
        experiment.pop("resume")
        torch.set_num_threads(experiment["threads"])
        summary = run_experiment(experiment, run_dir)
    log.info("summary:\n" + (run_dir / "summary.md").read_text())
    for trial in summary["trials"]:
        log.info(f"seed {trial['seed']}: " + (", ".join(trial["figures"]) if "figures" in trial else "crashed"))
    log.info(f"run directory: {run_dir}")


def refuse_bad_resume(overrides: list[str]) -> None:
    """Exit with a message, before Hydra writes into the directory, if ``resume=`` names no run directory
    or one holding a different experiment."""
    experiment = compose_experiment(overrides)
    resume = experiment.pop("resume")
    torch.set_num_threads(experiment["threads"])
    if resume:
        try:
            check_resume(experiment, Path(resume))
        except (FileNotFoundError, ValueError) as err:
            sys.exit(f"tools/run.py: {err}")


if __name__ == "__main__":
    if any(arg.startswith("resume=") for arg in sys.argv[1:]):
        refuse_bad_resume(sys.argv[1:])
    main()
