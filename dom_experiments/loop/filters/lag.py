"""A filter's lag: how far behind a feature that starts moving at constant speed its estimate falls, in seconds."""

from __future__ import annotations

import copy

import numpy as np

from dom_experiments.loop.filters.base import FeatureFilter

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
    if size < 1 or not (dt > 0 and rest_s >= 0 and ramp_s > 0):
        raise ValueError(f"ramp_lag needs size >= 1, dt > 0, rest_s >= 0, ramp_s > 0; got {size}, {dt}, {rest_s}, "
                         f"{ramp_s}")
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
