"""``filter=kalman``: a constant-velocity Kalman filter per feature coordinate."""

from __future__ import annotations

import numpy as np

from dom_experiments.loop.filters.base import FeatureFilter


class ConstantVelocityKalman(FeatureFilter):
    """A constant-velocity Kalman filter for each of the ``m = 3n`` feature coordinates, independently.

    State of a coordinate: ``x = [position (m), velocity (m/s)]``. The discrete white-noise acceleration model
    (Bar-Shalom, Li, Kirubarajan, *Estimation with Applications to Tracking and Navigation*, sec. 6.3.2), one step
    per control period ``dt``::

        x_(k+1) = F x_k + G a_k,   F = [[1, dt], [0, 1]],   G = [dt^2 / 2, dt],   a_k ~ N(0, accel_std^2)
        z_k     = [1, 0] x_k + w_k,                                                w_k ~ N(0, measurement_std^2)

    so the process noise is ``Q = accel_std^2 G G^T``: the velocity may change by ``accel_std dt`` (one standard
    deviation) per period. A ramp (constant velocity) is tracked without steady-state lag; white reading noise is
    reduced by a factor set by the tracking index ``accel_std dt^2 / measurement_std`` (smaller: more smoothing,
    slower response to a change of speed). The noise levels are given, not chosen here:
    :func:`~dom_experiments.loop.filters.trial_filter` measures them for a trial.

    :meth:`reset` starts at rest on the first reading: ``x = [p0, 0]``, ``P = diag(measurement_std^2,
    initial_speed_std^2)``. At a stage switch the targets jump, so the controller's command, hence the features'
    velocity, may change at once, while the features themselves do not move: :meth:`stage_switched` keeps the
    position, the velocity and their covariances but raises the velocity's variance back to at least
    ``initial_speed_std^2``, so that the new motion is picked up from the next readings.

    Args:
        dt: control period, s (> 0).
        measurement_std: the reading noise ``(m,)`` m, or one value for all coordinates (> 0).
        accel_std: the acceleration's standard deviation ``(m,)`` m/s^2, or one value (>= 0).
        initial_speed_std: the velocity's standard deviation at :meth:`reset` ``(m,)`` m/s, or one value (>= 0).
    """

    def __init__(self, dt: float, measurement_std, accel_std, initial_speed_std):
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"kalman: dt must be > 0 s, got {dt!r}")
        self.dt = float(dt)
        self.measurement_std = self._levels("measurement_std", measurement_std, positive=True)
        self.accel_std = self._levels("accel_std", accel_std)
        self.initial_speed_std = self._levels("initial_speed_std", initial_speed_std)
        self.position: np.ndarray | None = None
        self.velocity: np.ndarray | None = None
        self.covariance: np.ndarray | None = None
        """``(m, 2, 2)``: the state covariance of each coordinate, m^2, m^2/s, m^2/s^2."""

    @staticmethod
    def _levels(name: str, value, positive: bool = False) -> np.ndarray:
        levels = np.atleast_1d(np.asarray(value, dtype=np.float64))
        if levels.ndim != 1 or not np.isfinite(levels).all() or (levels <= 0 if positive else levels < 0).any():
            raise ValueError(f"kalman: {name} must be finite and {'> 0' if positive else '>= 0'} (a value or (m,)), "
                             f"got {value!r}")
        return levels

    def _start(self, p0: np.ndarray) -> None:
        for name in ("measurement_std", "accel_std", "initial_speed_std"):
            levels = getattr(self, name)
            if len(levels) not in (1, len(p0)):
                raise ValueError(f"kalman: {name} has {len(levels)} values for {len(p0)} features")
        self.position, self.velocity = p0.copy(), np.zeros_like(p0)
        self.covariance = np.zeros((len(p0), 2, 2))
        self.covariance[:, 0, 0] = self.measurement_std ** 2
        self.covariance[:, 1, 1] = self.initial_speed_std ** 2

    def _step(self, p: np.ndarray) -> np.ndarray:
        dt, P = self.dt, self.covariance
        # predict: x = F x, P = F P F^T + Q
        self.position = self.position + dt * self.velocity
        pp = P[:, 0, 0] + 2 * dt * P[:, 0, 1] + dt ** 2 * P[:, 1, 1]
        pv = P[:, 0, 1] + dt * P[:, 1, 1]
        vv = P[:, 1, 1]
        q = self.accel_std ** 2
        pp, pv, vv = pp + q * dt ** 4 / 4, pv + q * dt ** 3 / 2, vv + q * dt ** 2
        # update with the reading z = p
        innovation = p - self.position
        s = pp + self.measurement_std ** 2
        gain_p, gain_v = pp / s, pv / s
        self.position = self.position + gain_p * innovation
        self.velocity = self.velocity + gain_v * innovation
        P[:, 0, 0], P[:, 0, 1], P[:, 1, 1] = pp - gain_p * pp, pv - gain_p * pv, vv - gain_v * pv
        P[:, 1, 0] = P[:, 0, 1]
        return self.position.copy()

    def stage_switched(self) -> None:
        if self.covariance is not None:
            floor = np.broadcast_to(self.initial_speed_std ** 2, self.covariance[:, 1, 1].shape)
            self.covariance[:, 1, 1] = np.maximum(self.covariance[:, 1, 1], floor)
