"""How well a perception's features pin down the material they stand for, measured on the calibration motions.

The controller drives the *perceived* features ``p`` to their targets; the task scores the *material* ROI points
``m``. Around the start both are linear in the joint motion, ``dp = J_p dq`` and ``dm = J_m dq``; a remaining
feature error ``e_p`` then leaves a material error ``J_m J_p^+ e_p``. :func:`observability` fits both Jacobians
to the same random motions and reports the singular values of ``J_m J_p^+`` (metres of material error per
metre of feature error, largest first) and how much of each motion is not explained by the linear fit (the
keypoint jitter, for a learned extractor). For the oracle ``p = m``: every singular value is 1 and the residual
is the plant's own nonlinearity.

    data = calibrate(env, MaterialAlongside(reader), samples, hold_steps)   # p and m side by side
    report = observability(data, num_features=reader_features)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from control_plugins.common.calibration import CalibrationData
from dom_experiments.loop.features import FeatureReader


@dataclass(frozen=True)
class Observability:
    """Fit of ``dp = J_p dq`` and ``dm = J_m dq`` over ``S`` motions.

    Attributes:
        feature_step_mm, material_step_mm: RMS per coordinate of the measured motions ``dp``, ``dm``, mm.
        feature_residual_mm, material_residual_mm: RMS per coordinate of what the linear fits leave, mm.
        amplification: singular values of ``J_m J_p^+`` ``(3n,)``, largest first, m per m.
        isotropic_gain: material error norm per unit feature error norm for an error spread evenly over the
            feature directions the joints can move (``||J_m J_p^+||_F / sqrt(rank J_p)``; 1 for the oracle).
    """

    feature_step_mm: float
    material_step_mm: float
    feature_residual_mm: float
    material_residual_mm: float
    amplification: np.ndarray
    isotropic_gain: float


def observability(data: CalibrationData, num_features: int) -> Observability:
    """Fit both Jacobians to ``data``, whose ``p``/``dp`` hold the features ``(S, num_features)`` followed by
    the material points ``(S, 3n)`` (:class:`MaterialAlongside`); needs ``S >= 12`` motions."""
    if not 0 < num_features < data.num_features:
        raise ValueError(f"num_features must split the {data.num_features} columns in two, got {num_features}")
    if len(data.dq) < data.dq.shape[1]:
        raise ValueError(f"{len(data.dq)} motions cannot determine a Jacobian of {data.dq.shape[1]} joints")
    fit, *_ = np.linalg.lstsq(data.dq, data.dp, rcond=None)  # (12, features + material)
    residual = data.dp - data.dq @ fit
    jac_p, jac_m = fit[:, :num_features].T, fit[:, num_features:].T

    def rms_mm(values: np.ndarray) -> float:
        return 1e3 * float(np.sqrt(np.mean(values**2)))

    gain = jac_m @ np.linalg.pinv(jac_p)
    return Observability(
        feature_step_mm=rms_mm(data.dp[:, :num_features]), material_step_mm=rms_mm(data.dp[:, num_features:]),
        feature_residual_mm=rms_mm(residual[:, :num_features]),
        material_residual_mm=rms_mm(residual[:, num_features:]),
        amplification=np.linalg.svd(gain, compute_uv=False),
        isotropic_gain=float(np.linalg.norm(gain) / np.sqrt(np.linalg.matrix_rank(jac_p))),
    )


class MaterialAlongside:
    """A :class:`FeatureReader` whose features are followed by the ground-truth ROI material points, for
    :func:`~dom_experiments.loop.calibration.calibrate` to record both (evaluation only: no controller sees it)."""

    def __init__(self, reader: FeatureReader):
        self.reader = reader

    def features(self, obs: Any, info: Mapping[str, Any]) -> np.ndarray:
        """``(3n + 3n_roi,)`` m: the reader's features, then ``info["features"]`` (the material ROI points)."""
        return np.concatenate([self.reader.features(obs, info), np.asarray(info["features"][0], dtype=np.float64)])
