"""A trained policy as a committed artifact: its checkpoint with everything needed to trust and rerun it.

:func:`export_policy` copies one checkpoint of a training run (``best/``, ``final/`` or ``checkpoints/step_N``)
into a new directory (e.g. ``models/rl/<task>/``)::

    policy/              the checkpoint (policy.json, policy.pt, normalization.npz; no replay buffer): what
                         ``tools/run.py controller=rl controller.checkpoint=<dir>/policy`` reads
    train_rl.yaml        the run's resolved config
    learning_curve.png   success and true error against environment steps and wall time
    training.json        the sessions (command, commit, start, end), the policy's steps, the run's environment
                         steps and wall time, and every seed a training or evaluation episode used (so that held-out
                         seeds can be checked: :func:`trained_seeds`)
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np

from control_plugins.rl import checkpoint as rl_checkpoint
from dom_experiments.rl_training.curves import read_curves, session_dirs
from dom_experiments.storage.files import read_json, write_json

RECORD = "training.json"


def export_policy(run_dir: str | Path, destination: str | Path, checkpoint: str = "best") -> Path:
    """Copy ``run_dir/checkpoint`` and the run's record into ``destination`` (refused if it exists: remove it
    first to replace a policy); returns ``destination``. The files are written into ``<destination>.partial``,
    renamed to ``destination`` once complete (an interrupted export leaves the ``.partial`` one, refused next
    time, never a destination that looks whole)."""
    run_dir, destination = Path(run_dir), Path(destination)
    source = rl_checkpoint.check_directory(run_dir / checkpoint)
    if destination.exists():
        raise FileExistsError(f"{destination} exists: remove it first to replace the policy there")
    metadata = rl_checkpoint.load_metadata(source)
    curves = read_curves(run_dir)
    seeds = np.unique(np.concatenate([curves.train_seeds, curves.eval_seeds.ravel()]))
    record: dict[str, Any] = {
        "run": str(run_dir), "checkpoint": checkpoint, "policy_steps": metadata.num_timesteps,
        "environment_steps": int(curves.train_steps[-1]) if len(curves.train_steps) else 0,
        "wall_time_s": round(float(curves.train_wall_s[-1]), 1) if len(curves.train_steps) else 0.0,
        "sessions": [read_json(path / "session.json") for path, _ in session_dirs(run_dir)
                     if (path / "session.json").exists()],
        "seeds": [int(seed) for seed in seeds if seed >= 0], "unrecorded_seed_episodes": int((seeds < 0).sum())}
    staging = destination.with_name(destination.name + ".partial")
    if staging.exists():
        raise FileExistsError(f"{staging} exists: an export into it was interrupted; remove it, then export again")
    (staging / "policy").mkdir(parents=True)
    for name in rl_checkpoint.FILES:
        shutil.copy2(source / name, staging / "policy" / name)
    for name in ("train_rl.yaml", "learning_curve.png"):
        if (run_dir / name).exists():
            shutil.copy2(run_dir / name, staging / name)
    write_json(staging / RECORD, record)
    staging.rename(destination)
    return destination


def trained_seeds(exported: str | Path) -> set[int]:
    """The seeds an exported policy's training and evaluation episodes used (``training.json``)."""
    return set(read_json(Path(exported) / RECORD, required=("seeds",))["seeds"])
