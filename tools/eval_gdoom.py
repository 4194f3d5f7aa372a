"""One-step prediction error of a ``gdoom`` model against the constant-velocity guess, on motion files and runs.

    .venv/bin/python tools/eval_gdoom.py models/gdoom/slit_open.pt --motions data/slit_open/eval_motions.npz \
        --runs runs/<date>/<time>_slit_open_oracle_gdoom_<token>

``--motions``: :class:`control_plugins.gdoom.motion_data.MotionSequences` files (``tools/collect.py``). ``--runs``: run
directories of ``tools/run.py``; each trial's ``log.npz`` (``q``, ``q_dot``, ``p`` per control step) is one
episode, so the error is measured on the closed-loop motion the controller itself produced. Prints, per source,
the RMS per-keypoint error (mm) of the next displacement
(:func:`control_plugins.gdoom.training.one_step_errors`) and the RMS displacement per step.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from control_plugins.gdoom.dynamics import KeypointGraphDynamics
from control_plugins.gdoom.motion_data import MotionSequences
from control_plugins.gdoom.training import one_step_errors


def run_episodes(run_dir: Path, dt: float) -> list[MotionSequences]:
    """Each trial log of ``run_dir`` as a one-episode :class:`MotionSequences` (the last command has no successor
    state and is dropped)."""
    logs = sorted(run_dir.glob("trial_*/log.npz"))
    if not logs:
        raise SystemExit(f"{run_dir} holds no trial_*/log.npz")
    episodes = []
    for path in logs:
        with np.load(path) as log:
            episodes.append(MotionSequences(q=log["q"][None], q_dot=log["q_dot"][None, :-1], p=log["p"][None], dt=dt))
    return episodes


def pooled_errors(model: KeypointGraphDynamics, episodes: list[MotionSequences]) -> dict[str, float]:
    """:func:`one_step_errors` over all ``episodes`` (of any lengths), pooled by transition count, plus the RMS
    per-keypoint displacement per step ``"displacement"``, m."""
    sums, count = {"model": 0.0, "constant_velocity": 0.0, "displacement": 0.0}, 0
    for data in episodes:
        transitions = data.num_episodes * (data.q_dot.shape[1] - 1)
        errors = one_step_errors(model, data)
        displacement = np.diff(data.p[:, 1:], axis=1).reshape(-1, 3)
        errors["displacement"] = float(np.sqrt(np.mean(np.sum(displacement**2, axis=-1))))
        for key in sums:
            sums[key] += transitions * errors[key] ** 2
        count += transitions
    return {key: float(np.sqrt(value / count)) for key, value in sums.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="checkpoint of tools/train_gdoom.py")
    parser.add_argument("--motions", nargs="*", default=[], help="MotionSequences .npz files")
    parser.add_argument("--runs", nargs="*", default=[], help="run directories of tools/run.py")
    args = parser.parse_args()
    model = KeypointGraphDynamics.load(args.model)
    sources = [(path, [MotionSequences.load(path)]) for path in args.motions]
    sources += [(path, run_episodes(Path(path), model.config.dt)) for path in args.runs]
    if not sources:
        raise SystemExit("give --motions and/or --runs")
    print(f"{'model mm':>9}{'const. vel. mm':>16}{'|dp| mm':>9}   source (one-step RMS per keypoint)")
    for path, episodes in sources:
        errors = pooled_errors(model, episodes)
        print(f"{errors['model'] * 1e3:>9.4f}{errors['constant_velocity'] * 1e3:>16.4f}"
              f"{errors['displacement'] * 1e3:>9.4f}   {path}")


if __name__ == "__main__":
    main()
