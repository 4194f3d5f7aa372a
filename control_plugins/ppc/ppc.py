"""The paper's controller: prescribed-performance control with an adaptive RBFNN Jacobian (sec. III-B, III-C).

Each step, with ``e = p - p*`` and the bounds of the current stage time ``t``:

    xi, z, eta   from eq. 12-13, 17, 19 (``e`` clipped to ``|xi| <= 1 - eps`` first, and counted)
    q_dot = sat(-J_hat^+ [(K1 + eta) e + Kz z])                                      (eq. 18)
    W    += dt (Gamma theta(x) z q_dot^T - gamma W)                                  (eq. 21)

``J_hat^+`` is damped (singular ``J_hat`` stays finite) and ``sat`` scales ``q_dot`` so that no joint
exceeds the speed limit. ``ppc_composite`` adds a prediction-error step on the weights (see
:meth:`control_plugins.common.rbf_jacobian.RBFJacobian.prediction_update`).

Per-step diagnostics for the runner's log are in :attr:`PPCController.last_info`, totals since the
episode start in :attr:`PPCController.stats`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from control_plugins.common.command import damped_pinv, saturate_speed
from control_plugins.common.controller import ControlObservation
from control_plugins.common.estimator_controller import EstimatorController
from control_plugins.ppc.performance import AxisBounds
from control_plugins.ppc.transformed_error import clip_into_bounds, eta_gain, transient_variable
from control_plugins.registry import register

STAT_KEYS = ("steps", "bound_violations", "violation_steps", "clipped", "saturated_steps")


@register("ppc")
class PPCController(EstimatorController):
    """Prescribed-performance control, eq. 18, with the adaptive RBFNN Jacobian of eq. 10 and 21.

    Args:
        bounds: a Table I preset (``"task_a"``, ``"task_b"``, ``"task_c"``) or per-axis
            ``{"x": (mu0, mu_inf, alpha), "y": ..., "z": ...}`` (m, m, 1/s).
        delta: the paper's bound scale ``delta_i`` (scalar or per axis).
        k1: ``K1``, 1/s (scalar: ``K1 = k1 I``; the paper: 2).
        kz: ``Kz``, m^2/s (scalar; the paper: 1).
        k_eta: ``K_eta`` of eq. 19, 1/s^2 (the paper: 0.5).
        clip_eps: ``|xi|`` is limited to ``1 - clip_eps``.
        adapt_gain: ``Gamma`` scaling the learning term of eq. 21. The paper writes no gain (``Gamma = 1``);
            on the analytic test plant at 10 Hz ``Gamma = 1`` makes the weights drift until the bounds break
            (the z-term saturates the command and chatters, and ``z q_dot^T`` keeps one sign), hence 1e-3.
        leak: sigma-modification ``gamma`` of eq. 21, 1/s (the paper gives no value).
        prediction_step: step of the composite prediction-error term per control step (0 = off).
        min_motion: joint motion, rad, below which the prediction-error step fades out.
        **estimator_options: see :class:`EstimatorController`.
    """

    def __init__(
        self,
        bounds: str | Mapping[str, Sequence[float]] = "task_a",
        delta: float | Sequence[float] = 1.0,
        k1: float = 2.0,
        kz: float = 1.0,
        k_eta: float = 0.5,
        clip_eps: float = 0.02,
        adapt_gain: float = 1e-3,
        leak: float = 1e-3,
        prediction_step: float = 0.0,
        min_motion: float = 1e-4,
        **estimator_options,
    ):
        super().__init__(**estimator_options)
        if not (k1 > 0 and kz > 0 and k_eta > 0):
            raise ValueError(f"k1, kz, k_eta must be > 0, got {k1}, {kz}, {k_eta}")
        if not (0 < clip_eps < 1 and adapt_gain >= 0 and leak >= 0 and 0 <= prediction_step < 2 and min_motion > 0):
            raise ValueError(
                f"need 0 < clip_eps < 1, adapt_gain >= 0, leak >= 0, 0 <= prediction_step < 2, min_motion > 0; got "
                f"{clip_eps}, {adapt_gain}, {leak}, {prediction_step}, {min_motion}"
            )
        self.bounds = AxisBounds.from_spec(bounds, delta)
        self.k1, self.kz, self.k_eta = float(k1), float(kz), float(k_eta)
        self.clip_eps = float(clip_eps)
        self.adapt_gain, self.leak = float(adapt_gain), float(leak)
        self.prediction_step, self.min_motion = float(prediction_step), float(min_motion)
        self.last_info: dict[str, Any] = {}
        self.stats: dict[str, int] = dict.fromkeys(STAT_KEYS, 0)
        self._previous: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def start_episode(self) -> None:
        self.stats = dict.fromkeys(STAT_KEYS, 0)
        self._previous = None

    def start_stage(self) -> None:
        self._previous = None

    def compute(self, obs: ControlObservation) -> np.ndarray:
        theta = self.estimator_features(obs)
        if self.prediction_step > 0 and self._previous is not None:
            prev_theta, prev_q, prev_p = self._previous
            self.estimator.prediction_update(prev_theta, obs.q - prev_q, obs.p - prev_p, self.prediction_step,
                                             self.min_motion)
        bounds = self.bounds.at(obs.t, obs.p.shape[0])
        clipped = clip_into_bounds(obs.error, bounds, self.clip_eps)
        z = transient_variable(clipped.error, bounds)
        eta = eta_gain(bounds, self.k_eta)
        feature_velocity = (self.k1 + eta) * obs.error + self.kz * z
        jacobian = self.estimator.jacobian(theta)
        q_dot, saturated = saturate_speed(-damped_pinv(jacobian, self.damping) @ feature_velocity, self.speed_limit)
        self.estimator.adapt(theta, q_dot, z, obs.dt, self.adapt_gain, self.leak)
        if not np.isfinite(self.estimator.weights).all():
            raise RuntimeError("RBFNN weights became non-finite; lower adapt_gain or prediction_step")
        self._previous = (theta, obs.q, obs.p)
        self._record(clipped.violated, clipped.clipped, saturated, z, eta, bounds.upper)
        return q_dot

    def _record(self, violated, clipped, saturated, z, eta, upper) -> None:
        violations = int(violated.sum())
        self.stats["steps"] += 1
        self.stats["bound_violations"] += violations
        self.stats["violation_steps"] += int(violations > 0)
        self.stats["clipped"] += int(clipped.sum())
        self.stats["saturated_steps"] += int(saturated)
        self.last_info = {
            "bound_violation": violations,
            "clipped": int(clipped.sum()),
            "saturated": saturated,
            "z": z,
            "eta": eta,
            "bound": upper,
            "weight_norm": float(np.linalg.norm(self.estimator.weights)),
        }


@register("ppc_composite")
class CompositePPCController(PPCController):
    """:class:`PPCController` with the prediction-error term on (``prediction_step`` default 0.5)."""

    def __init__(self, prediction_step: float = 0.5, **options):
        if not prediction_step > 0:
            raise ValueError(f"ppc_composite needs prediction_step > 0, got {prediction_step}")
        super().__init__(prediction_step=prediction_step, **options)
