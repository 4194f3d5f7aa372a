"""The Kalman filter's noise levels, measured for a trial: the perception's jitter and the arms' motion.

* **Reading noise** (:func:`static_jitter`): the start scene read several times, before the arms move. Whatever
  differs between those readings is the perception's own jitter: the oracle's reading noise; for a camera
  extractor, which points of the cloud it sees (each reading gets the cloud in a fresh random order, as
  :func:`~dom_experiments.loop.features.sampling_spread` does: the measured main source of learned-keypoint jitter).
  Measured at the start rather than estimated online from the innovations: the scene is static there, so the
  spread is jitter alone, while in motion the innovations mix jitter with the model's own error, which the
  process noise is meant to cover, and the two cannot be told apart from one sequence.
* **Arm motion** (:func:`arm_motion`): the calibration's random motions near the start (each a random joint
  velocity at the speed limit, redrawn every ``hold_steps`` periods) through a Jacobian fitted to them, less the
  share of the reading noise in that fit. Their velocity changes are the most abrupt the arms make in an
  experiment (a controller's command changes more smoothly), so they size the process noise without leaving the
  filter behind any motion the arms make: the filter errs toward tracking rather than smoothing.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from control_plugins.common.calibration import CalibrationData
from dom_experiments.loop.features import FeatureReader
from dom_tasks.common.checks import is_positive, require, require_integer

MIN_JITTER_M = 1e-6
"""m: the smallest reading noise used (a perception that reads the static scene identically every time)."""


def static_jitter(reader: FeatureReader, obs: Any, info: Mapping[str, Any], readings: int = 16,
                  seed: int = 0) -> np.ndarray:
    """The perception's reading noise ``(3n,)`` m: the standard deviation over ``readings`` readings of one
    observation (ROI selected), pooled per axis over the keypoints (x, y and z each get the root-mean-square of
    their keypoints' standard deviations, from ``n (readings - 1)`` degrees of freedom), at least
    :data:`MIN_JITTER_M`. A camera extractor reads the cloud in a new random order each time (``seed`` seeds the
    orders; fixed-pixel inputs do not depend on the order, so they read a static scene alike: their noise is
    the floor); the oracle reads the material points again (its noise, if any, is drawn afresh)."""
    if readings < 2:
        raise ValueError(f"static_jitter needs readings >= 2, got {readings}")
    if reader.roi is None:
        raise RuntimeError("select_roi() must run before static_jitter()")
    if reader.extractor.input_key == "point_cloud":
        cloud, pixels, rng = reader.task.sponge_cloud(obs), reader.camera_pixels(obs), np.random.default_rng(seed)
        shuffle = reader.sampling == "farthest_point"  # fixed-pixel inputs are the same in any order
        orders = [rng.permutation(len(cloud)) if shuffle else np.arange(len(cloud)) for _ in range(readings)]
        samples = [reader.cloud_keypoints(cloud[order], pixels=None if pixels is None else pixels[order])[reader.roi]
                   .reshape(-1) for order in orders]
    else:
        samples = [reader.features(obs, info) for _ in range(readings)]
    variance = np.var(np.asarray(samples, dtype=np.float64), axis=0, ddof=1).reshape(-1, 3)
    pooled = np.sqrt(variance.mean(axis=0))  # (3,): x, y, z
    return np.maximum(np.tile(pooled, len(variance)), MIN_JITTER_M)


@dataclass(frozen=True)
class ArmMotion:
    """How fast the features move and change speed when the arms make the calibration's motions.

    Attributes:
        jacobian: ``(3n, 12)`` m/rad, features against joints, fitted to the calibration's states.
        speed_std: ``(3n,)`` m/s, the root-mean-square feature velocity of the motions, per axis.
        accel_std: ``(3n,)`` m/s^2, the standard deviation of the velocity change per control period divided by
            ``dt`` (the discrete white-noise acceleration of
            :class:`~dom_experiments.loop.filters.ConstantVelocityKalman`), per axis.
    """

    jacobian: np.ndarray
    speed_std: np.ndarray
    accel_std: np.ndarray


def arm_motion(calibration: CalibrationData, dt: float, hold_steps: int = 1, reading_std=0.0) -> ArmMotion:
    """The feature motion of ``calibration``'s random joint motions (each held ``hold_steps`` periods of ``dt`` s),
    read with noise of standard deviation ``reading_std`` (m; a value or ``(3n,)``, e.g. :func:`static_jitter`).

    The Jacobian ``J (3n, 12)`` is the least-squares fit of the feature *positions* to the joint positions over all
    the calibration's states (with an offset), not of the finite differences, whose reading noise is twice as large
    against a motion well under a millimetre. The feature velocity of each motion is ``J dq / (hold_steps dt)``
    with the measured joint displacement ``dq``; it changes once per motion, so its change per period has the
    variance of the change between motions divided by ``hold_steps``. The fit's own noise (covariance
    ``reading_std^2 (Q^T Q)^-1`` for the centred joint states ``Q``) inflates these mean squares by a known amount,
    which is subtracted; what is left is pooled per axis over the keypoints (x, y and z each get the mean over
    their keypoints: the same arms move them all, alike in the measurements). An axis whose noise correction
    leaves nothing keeps its uncorrected value: too little motion to tell from the noise, and the larger value
    errs toward tracking rather than smoothing.
    """
    require("dt", dt, is_positive(dt), "a positive finite number (s)", "arm_motion")
    require_integer("hold_steps", hold_steps, 1, "arm_motion")
    if len(calibration.q) < 3:
        raise ValueError(f"arm_motion needs at least 3 calibration motions, got {len(calibration.q)}")
    q = np.vstack([calibration.q, calibration.q[-1] + calibration.dq[-1]])
    p = np.vstack([calibration.p, calibration.p[-1] + calibration.dp[-1]])
    centred = q - q.mean(axis=0)
    jacobian = np.linalg.lstsq(np.hstack([centred, np.ones((len(q), 1))]), p, rcond=None)[0][:-1].T
    fit_covariance = np.linalg.pinv(centred.T @ centred)  # per unit reading variance, rad^-2
    variance = np.broadcast_to(np.asarray(reading_std, dtype=np.float64) ** 2, (calibration.num_features,))
    scale = hold_steps * dt
    dq, change = calibration.dq, np.diff(calibration.dq, axis=0)

    def pooled_mean_square(motions: np.ndarray) -> np.ndarray:
        """Per axis, tiled to (3n,): the mean square of J m / scale over motions m (S, 12), less the fit's noise."""
        raw = np.mean((motions @ jacobian.T / scale) ** 2, axis=0)
        noise = variance * np.mean(np.einsum("si,ij,sj->s", motions, fit_covariance, motions)) / scale ** 2
        raw_axis, corrected_axis = raw.reshape(-1, 3).mean(axis=0), (raw - noise).reshape(-1, 3).mean(axis=0)
        return np.tile(np.where(corrected_axis > 0, corrected_axis, raw_axis), len(raw) // 3)

    return ArmMotion(jacobian=jacobian, speed_std=np.sqrt(pooled_mean_square(dq)),
                     accel_std=np.sqrt(pooled_mean_square(change) / hold_steps) / dt)
