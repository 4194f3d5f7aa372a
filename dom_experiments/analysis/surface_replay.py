"""A finished trial's ground-truth ROI error, split at the target surface along its whole path.

:func:`replay_surface_split` replays a trial's logged commands (its ``log.npz``) on a state-only env of the
same task and seed, and at every logged step splits the ROI error into the distance to the target surface
(what the shape shows a camera) and the distance along it (material slid over a smooth surface: invisible to
geometry; :mod:`dom_tasks.tasks.surface_error`). A replay that does not reproduce the logged ground-truth
error is refused: it would not be this trial.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from tqdm import tqdm

import dom_tasks.envs  # noqa: F401  (registers the tasks)
from dom_experiments.analysis.path_consistency import LoggedPath
from dom_experiments.loop.failures import FemFailure, fem_failure
from dom_experiments.storage.files import read_json


@dataclass(frozen=True)
class SurfaceSeries:
    """Norms over the ROI at each logged step, each ``(T,)``.

    Attributes:
        t: stage time of the step, s (the log's ``t``).
        normal: the ROI points' distances to the target surface, m.
        along: their distances along it to their targets, m.
        total: the ROI error norm, m (the log's ``true_error_norm``, replayed).
    """

    t: np.ndarray
    normal: np.ndarray
    along: np.ndarray
    total: np.ndarray

    def at(self, step: int) -> dict[str, float]:
        """Step ``step``'s ``t`` (s) and norms (cm)."""
        return {"t": float(self.t[step]), "total_cm": 100 * float(self.total[step]),
                "normal_cm": 100 * float(self.normal[step]), "along_cm": 100 * float(self.along[step])}


def replay_surface_split(env, log: Mapping[str, np.ndarray], seed: int, tolerance: float = 1e-3) -> SurfaceSeries:
    """Replay ``log`` (a trial's ``log.npz``: ``t``, ``q``, ``q_dot``, ``stage``, ``true_error_norm``) on ``env``
    (the trial's task, made with ``obs_mode="state"`` and ``stage_switch="perceived"``) from ``seed``.

    Each step is split against the stage the log gives it. Raises ``ValueError`` where the replayed ROI error
    differs from the logged one by more than ``tolerance`` m (rows where the stage switched excepted: the log
    scored those against the stage before), and :class:`FemFailure` if a solve fails."""
    task = env.unwrapped
    if task.task_options.stage_switch != "perceived":
        raise ValueError("replay_surface_split follows the logged stages: make the env with stage_switch='perceived'")
    env.reset(seed=seed)
    logged = np.asarray(log["true_error_norm"], dtype=np.float64)
    stages = np.asarray(log["stage"])
    rows = []
    for step, q_dot in enumerate(LoggedPath(log).commands(task)):
        split = task.surface_split()
        rows.append(split.norms())
        switched = step > 0 and stages[step] != stages[step - 1]  # the log scored that row against the old stage
        if not switched and abs(rows[-1][2] - logged[step]) > tolerance:
            raise ValueError(f"the replay's ROI error {rows[-1][2]:.4f} m differs from the logged {logged[step]:.4f} m "
                             f"at step {step}: not this trial's task, seed or config")
        _, _, _, _, info = env.step(q_dot)
        failure = fem_failure(info)
        if failure is not None:
            raise FemFailure(f"FEM failure while replaying step {step}: {failure}")
    normal, along, total = np.array(rows).T
    return SurfaceSeries(t=np.asarray(log["t"], dtype=np.float64), normal=normal, along=along, total=total)


@dataclass(frozen=True)
class TrialSurface:
    """One trial's replayed split: its seed, its ground-truth ``success`` and ``series``; or, for a trial that was
    not replayed (its FEM failed, it crashed, it has no log), ``series=None`` and why in ``not_replayed``."""

    seed: int
    success: bool
    series: SurfaceSeries | None
    not_replayed: str = ""

    def summary(self) -> dict[str, Any]:
        """The split at the lowest ground-truth error and at the last step (t in s, norms in cm), or why the trial
        was not replayed."""
        if self.series is None:
            return {"seed": self.seed, "success": self.success, "not_replayed": self.not_replayed}
        return {"seed": self.seed, "success": self.success,
                "lowest": self.series.at(int(self.series.total.argmin())), "end": self.series.at(-1)}


def replay_run(run_dir: Path, progress: bool = True) -> list[TrialSurface]:
    """:func:`replay_surface_split` for every finished trial of a run (a ``tools/run.py`` directory or a study
    cell: ``experiment.yaml`` beside ``trial_*/metrics.json``), in one state-only env of the run's task. Trials
    whose FEM failed or that crashed are listed, not replayed (their log, if any, ends at the failure)."""
    config = Path(run_dir) / "experiment.yaml"
    if not config.exists():
        raise FileNotFoundError(f"{run_dir} holds no experiment.yaml: not a run directory")
    task_cfg = yaml.safe_load(config.read_text())["task"]
    trials = sorted(p.parent for p in Path(run_dir).glob("trial_*/metrics.json"))
    if not trials:
        raise FileNotFoundError(f"{run_dir} holds no finished trial (trial_*/metrics.json)")
    env = gym.make(task_cfg["env_id"], **{**task_cfg["env_kwargs"], "obs_mode": "state"}, stage_switch="perceived")
    try:
        results = []
        for trial in tqdm(trials, desc=f"replaying {Path(run_dir).name}", unit="trial", disable=not progress):
            metrics = read_json(trial / "metrics.json")
            seed, success = int(metrics["seed"]), bool(metrics["success"])
            outcome = metrics.get("outcome", "")
            if outcome in ("failed", "crashed") or not (trial / "log.npz").exists():
                reason = metrics.get("failure", "") if outcome == "failed" else "no log"
                results.append(TrialSurface(seed, success, None, f"{outcome or 'unscored'}: {reason}".strip(": ")))
                continue
            with np.load(trial / "log.npz") as log:
                series = replay_surface_split(env, dict(log), seed)
            results.append(TrialSurface(seed, success, series))
        return results
    finally:
        env.close()
