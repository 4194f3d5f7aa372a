"""The null baseline: command zero joint velocity (what the sponge does when nobody acts)."""

from __future__ import annotations

import numpy as np

from control_plugins.common.controller import NUM_JOINTS, Controller, ControlObservation
from control_plugins.registry import register


@register("hold")
class HoldController(Controller):
    """``q_dot = 0`` every step. A reference for drift and for the cost of doing nothing."""

    def compute(self, obs: ControlObservation) -> np.ndarray:
        return np.zeros(NUM_JOINTS)
