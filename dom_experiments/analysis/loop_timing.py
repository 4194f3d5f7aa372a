"""Wall time of the closed loop, stage by stage: :class:`LoopTiming`, a trial callback
(:mod:`dom_experiments.loop.callbacks`) that times :func:`~dom_experiments.loop.trial.run_trial`'s steps from their
phases (:mod:`dom_experiments.loop.phases`) and the env's own step timings.

A loop step runs from its ``on_step_start`` to its ``on_step_end`` (reading, filter, controller, env step, the
log and the trial's checks); the calibration's steps are no loop steps. The stages of a step (:data:`STAGES`):

* ``physx``, ``fem``, ``render``: the env step, as the env records it (``env.unwrapped.step_timings``): PhysX,
  the FEM solve, and the rest of the task's step (the sponge's render mesh, the camera render, the observations);
* ``cloud``: the sponge's points taken from the camera cloud (phase ``cloud``, ``SpongeTaskEnv.sponge_cloud``);
* ``voxel``, ``outliers``, ``fps``: the cloud preparation's voxel thinning, radius outlier removal and
  farthest-point sampling (:mod:`dom_experiments.loop.clouds`, phases of the same names);
* ``network``: the perception plugin's call (phase ``network``);
* ``control``: the feature filter and the controller's ``act`` (phases ``filter`` and ``controller``);
* ``jacobian``: the env's exact Jacobian (phase ``jacobian``: on the steps that score the controller's estimate,
  every ``jacobian_every``-th, or every step for a controller that acts through it);
* ``rest``: the step's wall time less all those (gym wrappers, the reading's ROI selection, logging, conversions).

Besides, ``step`` is the step's wall time and ``step_cpu`` the process's CPU time in it (all threads): on a machine
shared with other jobs, wall time well above the CPU time is time the process waited for a core.
"""

from __future__ import annotations

import time
from collections.abc import Mapping

import numpy as np

from dom_experiments.loop.callbacks import TrialCallback

STAGES = ("physx", "fem", "render", "cloud", "voxel", "outliers", "fps", "network", "control", "jacobian", "rest")

_STAGE_OF_PHASE = {"cloud": "cloud", "voxel": "voxel", "outliers": "outliers", "fps": "fps", "network": "network",
                   "filter": "control", "controller": "control", "jacobian": "jacobian"}
"""The phases timed by the clock, and the stage each counts to (``env_step`` is split by the env's timings)."""


class LoopTiming(TrialCallback):
    """Collects wall seconds per stage and loop step of one trial: pass it in ``run_trial(..., callbacks=[...])``.

    ``steps`` holds one ``{stage: s}`` dict per loop step (every stage of :data:`STAGES` plus ``"step"`` and
    ``"step_cpu"``); ``totals`` the wall seconds of whole phases: ``"trial"`` (from the trial's start to its end)
    and, if the trial calibrated, ``"calibration"``.
    """

    def __init__(self):
        self.steps: list[dict[str, float]] = []
        self.totals: dict[str, float] = {}
        self._task = None
        self._current: dict[str, float] | None = None
        self._started: dict[str, float] = {}
        self._start = self._start_cpu = self._trial_start = 0.0

    def on_trial_start(self, env, config) -> None:
        self._task = env.unwrapped
        self._trial_start = time.perf_counter()

    def on_step_start(self, step: int) -> None:
        self._current = dict.fromkeys(STAGES, 0.0)
        self._start, self._start_cpu = time.perf_counter(), time.process_time()

    def on_phase_start(self, name: str) -> None:
        self._started[name] = time.perf_counter()

    def on_phase_end(self, name: str) -> None:
        seconds = time.perf_counter() - self._started.pop(name)
        if name == "calibration":
            self.totals["calibration"] = seconds
        elif self._current is None:  # outside a loop step
            return
        elif name == "env_step":
            timings = self._task.step_timings
            self._current["physx"] += timings["physx"]
            self._current["fem"] += timings["fem"]
            self._current["render"] += timings["total"] - timings["physx"] - timings["fem"]
        elif name in _STAGE_OF_PHASE:
            self._current[_STAGE_OF_PHASE[name]] += seconds

    def on_step_end(self, step: int) -> None:
        wall, cpu = time.perf_counter() - self._start, time.process_time() - self._start_cpu
        self._current["rest"] = wall - sum(self._current.values())
        self.steps.append({**self._current, "step": wall, "step_cpu": cpu})
        self._current = None

    def on_trial_end(self, log: Mapping[str, np.ndarray]) -> None:
        self.totals["trial"] = time.perf_counter() - self._trial_start

    def split(self) -> dict[str, dict[str, float]]:
        """Per stage, ``"step"`` and ``"step_cpu"``: ``median``, ``p90`` and ``mean`` ms over the loop steps."""
        if not self.steps:
            raise ValueError("no loop step was timed")
        split = {}
        for stage in (*STAGES, "step", "step_cpu"):
            ms = 1e3 * np.array([step[stage] for step in self.steps])
            split[stage] = {"median": float(np.median(ms)), "p90": float(np.percentile(ms, 90)),
                            "mean": float(ms.mean())}
        return split
