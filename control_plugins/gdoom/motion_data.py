"""Recorded random-motion episodes ``(q, q_dot, p)``: the training data of learned dynamics models (``gdoom``).

One ``.npz`` file holds ``E`` episodes of ``T`` control steps each::

    q      (E, T + 1, 12)  joint positions, rad, observed before each step and after the last
    q_dot  (E, T, 12)      joint velocity commanded over step t, rad/s
    p      (E, T + 1, 3n)  features (n keypoints, xyz each), m, observed like q
    dt     ()              control period, s

:func:`collect_motion_sequences` records such episodes from any plant given as callables (a task's env
through a thin adapter, or :class:`dom_experiments.analysis.analytic_plant.DualArmStripPlant` in tests)::

    data = collect_motion_sequences(reset_fn, step_fn, dt=0.1)  # reset_fn() -> (q0, p0); step_fn(q_dot) -> (q, p)
    data.save("runs/task_a_motions.npz")
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from control_plugins.common.calibration import StepFn
from control_plugins.common.controller import NUM_JOINTS
from dom_tasks.common.atomic_files import npz_path, write_atomically
from dom_tasks.common.checks import is_positive, require, require_integer
from dom_tasks.common.npz import read_arrays

ResetFn = Callable[[], tuple[np.ndarray, np.ndarray]]
KEYS = ("q", "q_dot", "p")


@dataclass(frozen=True)
class MotionSequences:
    """``E`` episodes of ``T`` control steps (shapes in the module docstring)."""

    q: np.ndarray
    q_dot: np.ndarray
    p: np.ndarray
    dt: float

    def __post_init__(self) -> None:
        for name in KEYS:
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.ndim != 3 or not np.isfinite(value).all():
                raise ValueError(f"{name} must be a finite (E, steps, dim) array, got shape {value.shape}")
            object.__setattr__(self, name, value)
        episodes, steps = self.q_dot.shape[:2]
        if episodes == 0 or steps == 0 or self.q_dot.shape[2] != NUM_JOINTS:
            raise ValueError(f"q_dot must be (E, T, {NUM_JOINTS}) with E, T >= 1, got {self.q_dot.shape}")
        if self.q.shape != (episodes, steps + 1, NUM_JOINTS):
            raise ValueError(f"q must be {(episodes, steps + 1, NUM_JOINTS)} for q_dot {self.q_dot.shape}, "
                             f"got {self.q.shape}")
        if self.p.shape[:2] != (episodes, steps + 1) or self.p.shape[2] % 3 or self.p.shape[2] == 0:
            raise ValueError(f"p must be ({episodes}, {steps + 1}, 3n), got {self.p.shape}")
        require("dt", self.dt, is_positive(self.dt), "finite and > 0 s")
        object.__setattr__(self, "dt", float(self.dt))

    @property
    def num_keypoints(self) -> int:
        """``n``."""
        return self.p.shape[2] // 3

    @property
    def num_episodes(self) -> int:
        """``E``."""
        return self.q_dot.shape[0]

    def episodes(self, index: slice | np.ndarray) -> MotionSequences:
        """The episodes selected by ``index`` (e.g. a held-out split)."""
        return MotionSequences(q=self.q[index], q_dot=self.q_dot[index], p=self.p[index], dt=self.dt)

    def save(self, path: str | Path) -> None:
        """Write the ``.npz`` file of the module docstring."""
        arrays = {"q": self.q, "q_dot": self.q_dot, "p": self.p, "dt": np.float64(self.dt)}
        write_atomically(npz_path(path), lambda file: np.savez_compressed(file, **arrays))

    @classmethod
    def load(cls, path: str | Path) -> MotionSequences:
        """Read a file written by :meth:`save`; ``ValueError`` naming it if it does not load as plain arrays
        (``allow_pickle=False``) or lacks a key."""
        archive = read_arrays(path, (*KEYS, "dt"), "a motion-sequence file written by MotionSequences.save")
        return cls(q=archive["q"], q_dot=archive["q_dot"], p=archive["p"], dt=float(archive["dt"]))


def collect_motion_sequences(
    reset_fn: ResetFn,
    step_fn: StepFn,
    dt: float,
    num_episodes: int = 40,
    steps: int = 60,
    speed: float = 0.03,
    max_hold: int = 5,
    seed: int = 0,
) -> MotionSequences:
    """Random joint motions from the start: ``num_episodes`` episodes of ``steps`` periods of ``dt`` s.

    Each episode draws a drift ``d`` uniform in ``[-speed, speed]^12``; every 1 to ``max_hold`` steps (drawn
    uniformly) a new ``u`` uniform in the same box, and holds ``q_dot = (d + u) / 2``: a random walk that
    drifts away from the start (about ``steps dt speed / 4`` rad per joint on average, as far as a
    controller goes toward a target) while the command keeps changing. No joint exceeds ``speed`` rad/s.

    Args:
        reset_fn: starts an episode and returns ``(q0 (12,) rad, p0 (3n,) m)``.
        step_fn: applies ``q_dot (12,)`` rad/s for one period and returns the measured ``(q, p)``.
    """
    for name, value in (("num_episodes", num_episodes), ("steps", steps), ("max_hold", max_hold)):
        require_integer(name, value, 1)
    for name, value in (("dt", dt), ("speed", speed)):
        require(name, value, is_positive(value), "a positive finite number")
    rng = np.random.default_rng(seed)
    qs, commands, ps = [], [], []
    for _ in range(num_episodes):
        q, p = (np.asarray(v, dtype=np.float64) for v in reset_fn())
        drift = rng.uniform(-speed, speed, NUM_JOINTS)
        episode_q, episode_p, episode_commands = [q], [p], []
        hold = 0
        for _ in range(steps):
            if hold == 0:
                q_dot = 0.5 * (drift + rng.uniform(-speed, speed, NUM_JOINTS))
                hold = int(rng.integers(1, max_hold + 1))
            q, p = (np.asarray(v, dtype=np.float64) for v in step_fn(q_dot))
            hold -= 1
            episode_q.append(q)
            episode_p.append(p)
            episode_commands.append(q_dot)
        qs.append(episode_q)
        ps.append(episode_p)
        commands.append(episode_commands)
    return MotionSequences(q=np.array(qs), q_dot=np.array(commands), p=np.array(ps), dt=dt)


def plant_motion_sequences(plant, dt: float, **options) -> MotionSequences:
    """:func:`collect_motion_sequences` on a plant ``p = plant.features(q)`` that starts at ``plant.start`` and
    integrates ``q += dt q_dot`` exactly (e.g. :class:`dom_experiments.analysis.analytic_plant.DualArmStripPlant`)."""
    state = {}

    def reset() -> tuple[np.ndarray, np.ndarray]:
        state["q"] = np.asarray(plant.start, dtype=np.float64)
        return state["q"], plant.features(state["q"])

    def step(q_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        state["q"] = state["q"] + dt * q_dot
        return state["q"], plant.features(state["q"])

    return collect_motion_sequences(reset, step, dt, **options)
