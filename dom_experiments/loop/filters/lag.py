"""A filter's lag: how far behind a feature that starts moving at constant speed its estimate falls, in seconds."""

from __future__ import annotations

import copy

import numpy as np

from dom_experiments.loop.filters.base import FeatureFilter
from dom_tasks.common.checks import is_finite, is_positive, require, require_integer

REST_S = 10.0
"""s: the filter first sees the feature at rest this long (a Kalman filter's covariance settles)."""
RAMP_S = 10.0
"""s: then the feature moves at constant speed this long."""


def ramp_lag(feature_filter: FeatureFilter, size: int, dt: float, rest_s: float = REST_S,
             ramp_s: float = RAMP_S) -> float:
    """The largest lag, s, of ``feature_filter`` on a ramp that starts from rest: the worst a filter falls behind
    when the arms start to move.

    A copy of the filter (with its noise levels; the filter itself is untouched) is reset on ``size`` features at
    rest, fed them unchanged for ``rest_s``, then a noise-free ramp at speed ``v`` on every coordinate for
    ``ramp_s``, one reading per control period ``dt`` s. The lag of a coordinate at a step is how far its estimate
    is behind, divided by ``v``; the result is the largest over steps and coordinates. The filters are linear, so
    it does not depend on ``v``: at the arms' speed (``v`` ~ 1 cm/s per coordinate) it is ``v`` times this many
    metres. :class:`~dom_experiments.loop.filters.PassThrough`: 0; :class:`~dom_experiments.loop.filters.EmaFilter`: its
    steady-state lag ``(1 - w) / w`` periods, approached from below; a constant-velocity
    :class:`~dom_experiments.loop.filters.ConstantVelocityKalman`: the peak of its transient, while its velocity
    estimate catches up (its steady-state lag on a ramp is 0).
    """
    require_integer("size", size, 1, "ramp_lag")
    for name, value in (("dt", dt), ("ramp_s", ramp_s)):
        require(name, value, is_positive(value), "a positive finite number (s)", "ramp_lag")
    require("rest_s", rest_s, is_finite(rest_s) and rest_s >= 0, "a finite number >= 0 (s)", "ramp_lag")
    probe = copy.deepcopy(feature_filter)
    speed = 0.01  # m/s; any value gives the same lag in seconds
    probe.reset(np.zeros(size))
    for _ in range(int(round(rest_s / dt))):
        probe.update(np.zeros(size))
    worst = 0.0
    for step in range(1, int(round(ramp_s / dt)) + 1):
        position = speed * step * dt
        behind = position - probe.update(np.full(size, position))
        worst = max(worst, float(behind.max()) / speed)
    return worst
