"""Shared base of controllers that act through an RBFNN Jacobian fitted at calibration, or, as an oracle bound of
their law, through the exact Jacobian (``jacobian="exact"``)."""

from __future__ import annotations

import abc
import copy
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from control_plugins.common.calibration import CalibrationData
from control_plugins.common.controller import Controller, ControlObservation
from control_plugins.common.rbf_jacobian import RBFJacobian

JACOBIANS = ("rbf", "exact")
"""What an :class:`EstimatorController` acts through: its RBFNN estimate, or the exact Jacobian the runner gives."""


class StepJacobian(NamedTuple):
    """The Jacobian a step acts through, ``(3n, 12)`` m/rad, and the estimator's ``theta(x)`` ``(m,)`` it was read
    at (None with the exact Jacobian: no estimator)."""

    jacobian: np.ndarray
    theta: np.ndarray | None


class EstimatorController(Controller, abc.ABC):
    """Fits an :class:`RBFJacobian` in :meth:`calibrate`; restores its initial weights at every episode start.

    ``reset(info)`` needs ``info["stage"]``: stage 0 starts an episode (weights back to ``W(0)``, counters
    cleared), a later stage keeps what the estimator learned.

    Args:
        speed_limit: joint speed limit, rad/s (the paper: 0.03).
        damping: damping of the pseudo-inverse, m/rad (see :func:`control_plugins.common.command.damped_pinv`).
        num_centres, width, width_scale, ridge, seed: the estimator fit, see :meth:`RBFJacobian.fit`. The
            default ``width = 1`` (units of ``x``: rad and m) is wide on purpose: calibration only visits a
            few hundredths of a radian around the start, and narrower units (the median-distance rule,
            ``width=None``) fall to zero where the task goes, taking ``J_hat`` with them.
        jacobian: one of :data:`JACOBIANS`: ``"rbf"`` (the method: the estimator, calibrated and adapted) or
            ``"exact"`` (the FEM's ``d p / d q`` at each step, :attr:`ControlObservation.jacobian
            <control_plugins.common.controller.ControlObservation.jacobian>`, in place of ``J_hat``: no
            calibration, nothing learnt; the bound of the law with a perfect estimate, simulation only).
    """

    needs_calibration = True

    def __init__(
        self,
        speed_limit: float = 0.03,
        damping: float = 1e-3,
        num_centres: int = 10,
        width: float | None = 1.0,
        width_scale: float = 1.0,
        ridge: float = 1e-3,
        seed: int = 0,
        jacobian: str = "rbf",
    ):
        if not (speed_limit > 0 and damping > 0):
            raise ValueError(f"speed_limit and damping must be > 0, got {speed_limit}, {damping}")
        if jacobian not in JACOBIANS:
            raise ValueError(f"jacobian must be one of {JACOBIANS}, got {jacobian!r}")
        self.jacobian = jacobian
        self.needs_calibration = jacobian == "rbf"
        self.needs_exact_jacobian = jacobian == "exact"
        self.speed_limit = float(speed_limit)
        self.damping = float(damping)
        self._fit_options = dict(num_centres=num_centres, width=width, width_scale=width_scale, ridge=ridge, seed=seed)
        self.initial_estimator: RBFJacobian | None = None
        self.estimator: RBFJacobian | None = None

    def calibrate(self, data: CalibrationData) -> None:
        """Fit centres, width and ``W(0)`` to the calibration motions."""
        self.initial_estimator = RBFJacobian.fit(data, **self._fit_options)
        self.estimator = copy.deepcopy(self.initial_estimator)

    def set_estimator(self, estimator: RBFJacobian) -> None:
        """Use a given estimator as ``W(0)`` instead of fitting one (e.g. a deliberately wrong one in tests)."""
        self.initial_estimator = copy.deepcopy(estimator)
        self.estimator = copy.deepcopy(estimator)

    def reset(self, info: Mapping[str, Any]) -> None:
        if "stage" not in info:
            raise ValueError(f"{type(self).__name__}.reset needs info['stage'], got keys {sorted(info)}")
        if int(info["stage"]) == 0:
            if self.needs_calibration:
                if self.initial_estimator is None:
                    raise RuntimeError(f"{type(self).__name__} needs calibrate(data) before the first reset")
                self.estimator = copy.deepcopy(self.initial_estimator)
            self.start_episode()
        else:
            self.start_stage()

    def start_episode(self) -> None:  # noqa: B027  (optional hook)
        """Hook: a new episode starts (the estimator is already back at ``W(0)``)."""

    def start_stage(self) -> None:  # noqa: B027  (optional hook)
        """Hook: a later stage starts (bounds restart by themselves: they follow ``obs.t``)."""

    def estimator_features(self, obs: ControlObservation) -> np.ndarray:
        """``theta(x) (m,)`` at ``x = [q; p]``, after checking that the controller is calibrated for this ``n``."""
        if self.estimator is None:
            raise RuntimeError(f"{type(self).__name__} needs calibrate(data) before act()")
        if obs.p.shape[0] != self.estimator.num_features:
            raise ValueError(f"{type(self).__name__} was calibrated for {self.estimator.num_features} features, "
                             f"got p of length {obs.p.shape[0]}")
        return self.estimator.features(np.concatenate([obs.q, obs.p]))

    def step_jacobian(self, obs: ControlObservation) -> StepJacobian:
        """The Jacobian this step acts through: ``J_hat`` at ``theta(x)`` (``"rbf"``), or ``obs.jacobian``
        (``"exact"``; RuntimeError if the runner gave none)."""
        if self.needs_exact_jacobian:
            if obs.jacobian is None:
                raise RuntimeError(f"{type(self).__name__} with jacobian='exact' needs obs.jacobian, the FEM's "
                                   "d p / d q (the trial runner gives it in simulation; a real robot has none)")
            return StepJacobian(obs.jacobian, None)
        theta = self.estimator_features(obs)
        return StepJacobian(self.estimator.jacobian(theta), theta)

    def jacobian_estimate(self, obs: ControlObservation) -> np.ndarray | None:
        """``J_hat`` at ``obs`` as it stands (None with the exact Jacobian, or before calibration)."""
        if self.needs_exact_jacobian or self.estimator is None:
            return None
        return self.estimator.jacobian(self.estimator_features(obs))
