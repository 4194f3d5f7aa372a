"""Calibration: random joint motions near the start configuration and the samples they give.

The paper places its RBFNN centres by k-means over 100 random-motion samples near the start (sec. III-B,
IV-A); dom also fits the initial Jacobian weights to the same motions' finite differences. The routine here
drives any plant given as a callable, so a simulator or a test plant plugs in with a thin adapter::

    data = collect_calibration(step_fn, q0, p0, dt=0.1)   # step_fn(q_dot) -> (q, p) after one period
    controller.calibrate(data)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from control_plugins.common.controller import NUM_JOINTS
from dom_tasks.common.checks import is_finite, is_positive, require, require_integer

StepFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class CalibrationData:
    """``S`` finite-difference samples of a plant ``p = f(q)``.

    Sample ``s`` starts at state ``(q[s], p[s])``; applying a motion moved the joints by ``dq[s]`` and the
    features by ``dp[s]`` (both measured, not commanded).

    Attributes:
        q: joint positions ``(S, 12)``, rad.
        p: features ``(S, 3n)``, metres.
        dq: joint displacements ``(S, 12)``, rad.
        dp: feature displacements ``(S, 3n)``, metres.
    """

    q: np.ndarray
    p: np.ndarray
    dq: np.ndarray
    dp: np.ndarray

    def __post_init__(self) -> None:
        for name in ("q", "p", "dq", "dp"):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.ndim != 2 or not np.isfinite(value).all():
                raise ValueError(f"{name} must be a finite 2-D array, got shape {value.shape}")
            object.__setattr__(self, name, value)
        num = self.q.shape[0]
        if num == 0 or self.q.shape != (num, NUM_JOINTS) or self.dq.shape != self.q.shape:
            raise ValueError(f"q and dq must be (S, {NUM_JOINTS}) with S >= 1, got {self.q.shape}, {self.dq.shape}")
        if self.p.shape[0] != num or self.p.shape[1] % 3 or self.p.shape[1] == 0 or self.dp.shape != self.p.shape:
            raise ValueError(f"p and dp must be (S, 3n) with S = {num}, got {self.p.shape}, {self.dp.shape}")

    @property
    def num_features(self) -> int:
        """``3n``."""
        return self.p.shape[1]

    @property
    def midpoints(self) -> np.ndarray:
        """Network inputs ``x = [q; p]`` at the middle of each motion ``(S, 12 + 3n)``: the point where the
        finite difference ``dp / dq`` is a second-order estimate of the Jacobian."""
        return np.hstack([self.q + 0.5 * self.dq, self.p + 0.5 * self.dp])


def collect_calibration(
    step_fn: StepFn,
    q0: np.ndarray,
    p0: np.ndarray,
    dt: float,
    num_samples: int = 100,
    speed: float = 0.03,
    return_rate: float = 0.2,
    hold_steps: int = 1,
    seed: int = 0,
) -> CalibrationData:
    """Random joint motions near ``q0``, ``hold_steps`` control periods each, as :class:`CalibrationData`.

    Each motion holds ``q_dot = u + return_rate (q0 - q)`` with ``u`` uniform in ``[-speed, speed]`` per
    joint, then scaled so that no joint exceeds ``speed`` (rad/s). The pull toward ``q0`` keeps the random
    walk near the start.

    Args:
        step_fn: applies ``q_dot (12,)`` rad/s for one period ``dt`` and returns the measured ``(q, p)``.
        q0, p0: the state before the first motion, ``(12,)`` rad and ``(3n,)`` metres.
        dt: the control period of ``step_fn``, s.
        num_samples: motions to record (the paper: 100).
        speed: joint speed limit, rad/s.
        return_rate: pull toward ``q0``, 1/s.
        hold_steps: control periods each random velocity is held (longer motions, larger ``dq``).
        seed: seed of the random motions.
    """
    for name, value in (("num_samples", num_samples), ("hold_steps", hold_steps)):
        require_integer(name, value, 1)
    for name, value in (("dt", dt), ("speed", speed)):
        require(name, value, is_positive(value), "a positive finite number")
    require("return_rate", return_rate, is_finite(return_rate) and return_rate >= 0, "a finite number >= 0")
    rng = np.random.default_rng(seed)
    q_start = np.asarray(q0, dtype=np.float64)
    q, p = q_start, np.asarray(p0, dtype=np.float64)
    qs, ps, dqs, dps = [], [], [], []
    for _ in range(num_samples):
        q_dot = rng.uniform(-speed, speed, NUM_JOINTS) + return_rate * (q_start - q)
        q_dot *= min(1.0, speed / np.abs(q_dot).max())
        for _ in range(hold_steps):
            q_next, p_next = (np.asarray(v, dtype=np.float64) for v in step_fn(q_dot))
        qs.append(q)
        ps.append(p)
        dqs.append(q_next - q)
        dps.append(p_next - p)
        q, p = q_next, p_next
    return CalibrationData(q=np.array(qs), p=np.array(ps), dq=np.array(dqs), dp=np.array(dps))
