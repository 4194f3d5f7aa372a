"""The plain baseline: proportional control through the pseudo-inverse of the calibrated Jacobian."""

from __future__ import annotations

import numpy as np

from control_plugins.common.command import damped_pinv, saturate_speed
from control_plugins.common.controller import ControlObservation
from control_plugins.common.estimator_controller import EstimatorController
from control_plugins.registry import register


@register("pinv_p")
class PseudoInversePController(EstimatorController):
    """``q_dot = sat(-J_hat^+ K e)``: no bounds, no adaptation (``J_hat`` stays at its calibrated ``W(0)``; or the
    exact Jacobian, ``jacobian="exact"``).

    What PPC is compared with: the same estimator, damping and speed limit, without the transient
    variable, the time-varying gain and the adaptive law.

    Args:
        gain: proportional gain ``K``, 1/s (scalar; default 2 = the paper's ``K1``).
        **estimator_options: see :class:`EstimatorController`.
    """

    def __init__(self, gain: float = 2.0, **estimator_options):
        super().__init__(**estimator_options)
        if not gain > 0:
            raise ValueError(f"gain must be > 0 1/s, got {gain}")
        self.gain = float(gain)

    def compute(self, obs: ControlObservation) -> np.ndarray:
        jacobian = self.step_jacobian(obs).jacobian
        q_dot, _ = saturate_speed(-damped_pinv(jacobian, self.damping) @ (self.gain * obs.error), self.speed_limit)
        return q_dot
