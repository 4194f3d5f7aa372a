"""``filter=ema``: an exponential moving average of the features."""

from __future__ import annotations

import numpy as np

from dom_experiments.loop.filters.base import FeatureFilter
from dom_tasks.common.checks import is_real, require


class EmaFilter(FeatureFilter):
    """Exponential moving average, per coordinate: ``y_k = y_(k-1) + w (p_k - y_(k-1))``, ``y_0 = p_0``; m.

    For white reading noise of standard deviation ``sigma`` the estimate's noise has standard deviation
    ``sigma sqrt(w / (2 - w))`` (0.38 sigma at ``w = 0.25``); a ramp is followed, in steady state, ``(1 - w) / w``
    control periods late (0.3 s at ``w = 0.25``, 10 Hz): the estimate of a feature moving at ``v`` m/s is
    ``v dt (1 - w) / w`` behind it. A stage switch changes nothing (the features are continuous across it).

    Args:
        weight: ``w`` in (0, 1], the weight of each new reading (1: no filtering).
    """

    def __init__(self, weight: float = 0.25):
        require("weight", weight, is_real(weight) and 0 < weight <= 1, "in (0, 1]", owner="ema")
        self.weight = float(weight)
        self.estimate: np.ndarray | None = None

    def _start(self, p0: np.ndarray) -> None:
        self.estimate = p0.copy()

    def _step(self, p: np.ndarray) -> np.ndarray:
        self.estimate = self.estimate + self.weight * (p - self.estimate)
        return self.estimate.copy()
