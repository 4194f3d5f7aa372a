"""Wall time of the closed loop, stage by stage: :func:`timed_trial` runs
:func:`~dom_experiments.trial.run_trial` unchanged, with timers wrapped around its stages.

A loop step runs from one ``reader.features`` call to the next (features, filter, controller, env step);
the steps without a controller ``act`` (the calibration's) are left out. The stages of a step (:data:`STAGES`):

* ``physx``, ``fem``, ``render``: the env step (``env.step_timings``): PhysX, the FEM solve, and the rest of the
  task's step (the sponge's render mesh, the camera render, the observations);
* ``cloud``: the sponge's points taken from the camera cloud (``SpongeTaskEnv.sponge_cloud``);
* ``voxel``, ``outliers``, ``fps``: :func:`~dom_experiments.collection.clouds.prepare_cloud`'s voxel thinning,
  radius outlier removal and farthest-point sampling;
* ``network``: the perception plugin's call;
* ``control``: the feature filter and the controller's ``act``;
* ``rest``: the step's wall time less all those (gym wrappers, logging, conversions).

Besides, ``step`` is the step's wall time and ``step_cpu`` the process's CPU time in it (all threads): on a machine
shared with other jobs, wall time well above the CPU time is time the process waited for a core.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from typing import Any

import numpy as np

import dom_experiments.collection.clouds as clouds
import dom_experiments.trial as trial
from dom_experiments.features import FeatureReader

STAGES = ("physx", "fem", "render", "cloud", "voxel", "outliers", "fps", "network", "control", "rest")


class StageClock:
    """Collects wall seconds per stage and loop step.

    ``steps`` holds one ``{stage: s}`` dict per loop step (every stage of :data:`STAGES` plus ``"step"`` and
    ``"step_cpu"``); ``totals`` the wall seconds of whole phases (``"calibration"``, ``"trial"``).
    """

    def __init__(self):
        self.steps: list[dict[str, float]] = []
        self.totals: dict[str, float] = {}
        self._current: dict[str, float] | None = None
        self._start = self._start_cpu = 0.0
        self._acted = False

    def new_step(self) -> None:
        """End the current step (kept if the controller acted in it) and start the next one now."""
        self.finish()
        self._current, self._acted = dict.fromkeys(STAGES, 0.0), False
        self._start, self._start_cpu = time.perf_counter(), time.process_time()

    def acted(self) -> None:
        """Mark the current step as a loop step: the controller acted in it."""
        self._acted = True

    def add(self, stage: str, seconds: float) -> None:
        """Count ``seconds`` to ``stage`` of the current step (nothing before the first step)."""
        if self._current is not None:
            self._current[stage] += seconds

    def finish(self) -> None:
        """End the current step, if any: keep it if it is a loop step, with its ``rest`` and ``step``."""
        if self._current is not None and self._acted:
            wall, cpu = time.perf_counter() - self._start, time.process_time() - self._start_cpu
            self._current["rest"] = wall - sum(self._current.values())
            self.steps.append({**self._current, "step": wall, "step_cpu": cpu})
        self._current = None

    def timed(self, stage: str, function: Callable) -> Callable:
        """``function`` with its wall time counted to ``stage``."""
        @functools.wraps(function)
        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                self.add(stage, time.perf_counter() - start)
        return wrapper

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


def timed_trial(env, reader: FeatureReader, controller, config: trial.TrialConfig) -> tuple[dict, StageClock]:
    """:func:`~dom_experiments.trial.run_trial` of ``config`` with its stages timed; returns its log arrays and
    the :class:`StageClock`. Everything wrapped is restored afterwards, also when the trial raises."""
    clock = StageClock()
    with ExitStack() as stack:
        _instrument(stack, clock, env, reader, controller)
        start = time.perf_counter()
        log = trial.run_trial(env, reader, controller, config, progress=False)
        clock.totals["trial"] = time.perf_counter() - start
        clock.finish()
    return log, clock


def _instrument(stack: ExitStack, clock: StageClock, env, reader: FeatureReader, controller) -> None:
    task = env.unwrapped
    features = reader.features

    def step_started(obs, info):
        clock.new_step()
        return features(obs, info)

    def env_step(action):
        result = env_step.original(action)
        timings = task.step_timings
        clock.add("physx", timings["physx"])
        clock.add("fem", timings["fem"])
        clock.add("render", timings["total"] - timings["physx"] - timings["fem"])
        return result
    env_step.original = env.step

    def calibrate(*args, **kwargs):
        start = time.perf_counter()
        try:
            return calibrate.original(*args, **kwargs)
        finally:
            clock.totals["calibration"] = time.perf_counter() - start
    calibrate.original = trial.calibrate

    def act(observation):
        clock.acted()
        return timed_act(observation)
    timed_act = clock.timed("control", controller.act)

    def trial_filter(*args, **kwargs):
        feature_filter = trial_filter.original(*args, **kwargs)
        for name in ("reset", "update"):
            stack.enter_context(_patched(feature_filter, name, clock.timed("control", getattr(feature_filter, name))))
        return feature_filter
    trial_filter.original = trial.trial_filter

    for owner, name, wrapper in (
            (reader, "features", step_started), (env, "step", env_step),
            (task, "sponge_cloud", clock.timed("cloud", task.sponge_cloud)),
            (clouds, "voxel_thin", clock.timed("voxel", clouds.voxel_thin)),
            (clouds, "inlier_mask", clock.timed("outliers", clouds.inlier_mask)),
            (clouds, "farthest_point_sample", clock.timed("fps", clouds.farthest_point_sample)),
            (reader, "extractor", _TimedExtractor(reader.extractor, clock)),
            (controller, "act", act),
            (trial, "calibrate", calibrate), (trial, "trial_filter", trial_filter)):
        stack.enter_context(_patched(owner, name, wrapper))


class _TimedExtractor:
    """A perception plugin whose calls count to ``network``; everything else goes to the plugin."""

    def __init__(self, extractor, clock: StageClock):
        self._extractor, self._call = extractor, clock.timed("network", extractor.__call__)

    def __call__(self, *args, **kwargs):
        return self._call(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._extractor, name)


@contextmanager
def _patched(owner, name: str, value) -> Iterator[None]:
    """``owner.name`` set to ``value`` inside the block; afterwards as it was (an instance attribute that
    only shadowed its class's is removed again)."""
    own = name in vars(owner)
    original = getattr(owner, name)
    setattr(owner, name, value)
    try:
        yield
    finally:
        if own:
            setattr(owner, name, original)
        else:
            delattr(owner, name)
