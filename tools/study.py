"""Run a study, a grid of experiments over seeds, as Ray tasks (Hydra): ``python tools/study.py study=<name>``.

``configs/study/<name>.yaml`` names the grid (tasks x controllers x perceptions x any other override lists, and
the seeds); ``study.workers``, ``study.threads_per_worker`` and ``study.ray_address`` (``auto`` joins a cluster
started with ``ray start``) say where it runs. Each study gets a new directory under runs/studies/ holding one run
directory per cell, as ``tools/run.py`` writes them, then ``table.md``, ``table.csv``, ``table.json`` and
``table.png`` (the paper's Table III beside). ``resume=<study dir>`` keeps every finished trial and runs the rest;
a resume with another grid is refused naming the keys, before anything is written.

``hydra.run.dir`` may name a new or empty directory only (or a study's, with ``resume=``); a study refused at the
door, or by Ray (its workers not starting within ``study.worker_start_timeout_s``), leaves no directory. Everything
said goes to the console and the study's ``study.log``.

``python tools/study.py aggregate=<study dir> [aggregate=<study dir> ...]`` runs nothing: it rewrites the table
and figure of finished (or partly finished) studies from their cells' files and prints the tables.

A tuning study (``study.tune``: every method's configurations, e.g. ``study=tune_keygrid``) also writes its choice
per task and method, ``tuning.json`` and ``tuning.md``; an evaluation study runs that choice with
``study.tuned=<tuning study dir>`` (e.g. ``study=table3_keygrid_tuned``). docs/study.md, "Tuning: one budget for
every method".
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import hydra
from hydra import compose, initialize_config_dir
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from dom_experiments.config import CONFIG_DIR, register_resolvers
from dom_experiments.config.plugin_schema import refuse_unknown_keys
from dom_experiments.storage.run_directory import launch
from dom_experiments.study import ExecutionOptions, StudySpec, check_same_study, run_study, write_tables
from dom_experiments.study.schema import StudyToolSchema

STUDY = "study"
register_resolvers()
log = logging.getLogger("tools.study")


@hydra.main(config_path=str(CONFIG_DIR), config_name=STUDY, version_base="1.3")
def main(cfg: DictConfig) -> None:
    """Run the composed study into its directory; everything said goes to the console and ``study.log``."""
    study_dir = Path(HydraConfig.get().runtime.output_dir)
    with launch(study_dir):
        config = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
        refuse_unknown_keys(config, StudyToolSchema, "tools/study.py's config")
        config.pop("resume")
        log.info("study:\n" + OmegaConf.to_yaml(cfg.study, resolve=True))
        spec, options = StudySpec.from_mapping(config["study"]), ExecutionOptions.from_mapping(config["study"])
        run = run_study(spec, study_dir, options)
    _, paths = write_tables(study_dir)
    for path in _readable(paths):
        log.info(f"{path.name}:\n{path.read_text()}")
    log.info(f"{run.trials} trials: {run.already_done} kept, {run.ran} run now ({run.crashed} crashed) on "
             f"{run.workers} workers in {run.wall_s:.1f} s; the trials took {sum(run.trial_wall_s):.1f} s in all")
    log.info("tables and figure: " + ", ".join(str(p) for p in paths))
    log.info(f"study directory: {study_dir}")


def refuse_bad_resume(overrides: list[str]) -> None:
    """Exit with a message, before Hydra writes into the directory, if ``resume=`` names no study directory or one
    holding another grid."""
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(STUDY, overrides=[o for o in overrides if not o.startswith(("hydra.", "-"))])
    config = OmegaConf.to_container(cfg, resolve=True)
    try:
        check_same_study(StudySpec.from_mapping(config["study"]), Path(config["resume"]))
    except (FileNotFoundError, ValueError) as err:
        sys.exit(f"tools/study.py: {err}")


def aggregate(study_dirs: list[Path]) -> None:
    """Rewrite the tables and figure of each study directory from its cells' files; print the tables."""
    for study_dir in study_dirs:
        try:
            _, paths = write_tables(study_dir)
        except (FileNotFoundError, ValueError) as err:
            sys.exit(f"tools/study.py: {err}")
        print(f"{study_dir}\n" + "\n".join(path.read_text() for path in _readable(paths)))


def _readable(paths: list[Path]) -> list[Path]:
    """The Markdown files among a study's results: its table, and a tuning study's choice."""
    return [path for path in paths if path.suffix == ".md"]


if __name__ == "__main__":
    arguments = sys.argv[1:]
    if any(arg.startswith("aggregate=") for arg in arguments):
        if not all(arg.startswith("aggregate=") for arg in arguments):
            sys.exit("tools/study.py: aggregate=<study dir> runs nothing and takes no other arguments")
        aggregate([Path(arg.partition("=")[2]) for arg in arguments])
    else:
        if any(arg.startswith("resume=") for arg in arguments):
            refuse_bad_resume(arguments)
        main()
