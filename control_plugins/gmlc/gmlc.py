"""GMLC: a global RBF Jacobian model, adapted online, steering through a constrained optimisation.

After Yu, Lv, Zhong, Song, Li, "Global Model Learning for Large Deformation Control of Elastic Deformable
Linear Objects: An Efficient and Adaptive Approach" (IEEE T-RO; arXiv 2205.04004), the paper's first
baseline. Each control step, with ``e = p - p*``:

1. **Online adaptation** of the output weights ``W`` only (centres and width stay as trained offline),
   by gradient descent on the loss of the authors' formulation,

       L(W) = w_pred / (2N) sum_s ||v_s - J_hat(x_s) u_s||^2 / sigma_s^2  +  w_task e_lim^T (v - J_hat(x) u),

   over a sliding window (``window_time`` s, ``N`` pairs) of measured feature and joint velocities
   ``(v_s, u_s)``, each normalised by ``sigma_s = max(|v_s|, speed_floor)`` as the authors do (pairs faster
   than ``max_feature_speed`` are dropped as outliers). The task term's gradient is
   ``-theta e_lim u^T`` (the normalisation cancels in it), the same form as eq. 21 of the PPC paper with
   ``e`` for ``z``: it is applied as ``W += dt task_gain theta e_lim u^T``. The prediction term is
   minimised by ``iterations`` normalised gradient steps
   (:meth:`control_plugins.common.rbf_jacobian.RBFJacobian.window_prediction_step`): the authors' fixed SGD rate
   was tuned to their units (m/s per m/s); normalising the step by the loss's curvature keeps the same
   behaviour in ours (m/rad, and whatever scale a task's keypoints have). The curvature is regularised
   by ``min_motion``, by default the RMS normalised motion ``|dq| / |dp|`` of the calibration data: for
   motions of the calibration's size the rate is fixed, as the authors' SGD (so it fades out as the arms
   stop, where the measured motion is noise); only faster motions are normalised.
2. **Command**: ``q_dot = argmin ||v_ref - J_hat q_dot||^2 + lambda ||q_dot||^2`` s.t. ``|q_dot_j| <= limit``,
   with ``v_ref = -gain e_lim``, ``e_lim`` the error with each keypoint's 3-vector norm-limited to
   ``error_limit``, and ``lambda = lambda_gain |e_lim|`` (:func:`control_plugins.common.bounded_command.
   box_damped_least_squares`, exact). The authors bound ``|u|`` of the end-effector twist; dom's arms take
   joint velocities with a per-joint limit, hence the box. (The authors' code limits the norm of the whole
   error vector to ``error_limit`` times the number of points; dom limits each keypoint, as issue 7 asks.)

Defaults are the authors' (``gain = 1``, ``lambda_gain = 0.1``, 2 s window, 0.01 / 0.3 m/s speed floor and
outlier threshold, 5 gradient iterations per control step, ``error_limit = 0.2 / 8`` m per point, and their
task learning rate 1 as ``task_gain``; on the analytic plant 0 to 10 behave alike, 100 slows convergence,
1000 breaks it). ``prediction_step`` has no counterpart there; 1.0 was the fastest of 0.05-1.0 from a 60 %
wrong ``W(0)`` on the analytic plant (tests/test_gmlc.py).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from control_plugins.common.bounded_command import box_damped_least_squares
from control_plugins.common.calibration import CalibrationData
from control_plugins.common.controller import ControlObservation
from control_plugins.common.estimator_controller import EstimatorController
from control_plugins.registry import register


def limit_keypoint_errors(error: np.ndarray, limit: float) -> np.ndarray:
    """``e (3n,)`` m with every keypoint's 3-vector scaled down to norm ``<= limit`` m (direction kept)."""
    points = error.reshape(-1, 3)
    norms = np.linalg.norm(points, axis=1, keepdims=True)
    return (points * np.minimum(1.0, limit / np.maximum(norms, 1e-300))).reshape(-1)


@register("gmlc")
class GMLCController(EstimatorController):
    """Yu et al.'s controller (see the module docstring) on the shared :class:`RBFJacobian`.

    Args:
        gain: ``v_ref = -gain e_lim``, 1/s (the authors: 1).
        error_limit: per-keypoint norm limit of ``e``, m (the authors: 0.2 / 8).
        lambda_gain: ``lambda = lambda_gain |e_lim|``, (m/rad)^2 per m (the authors: 0.1).
        window_time: length of the sliding window of motions, s (the authors: 2).
        prediction_step: normalised gradient step of the prediction term, per iteration, in (0, 2).
        iterations: gradient iterations per control step (the authors: 5, their 50 Hz update at 10 Hz).
        task_gain: gain of the task-error term ``W += dt task_gain theta e_lim u^T``, 1/rad^2.
        speed_floor: normalisation floor of ``|v|``, m/s (the authors: 0.01).
        max_feature_speed: motions with ``|v|`` above this are not learned from, m/s (the authors: 0.3).
        min_motion: regulariser of the normalised step, in normalised joint motion ``u / sigma`` (rad/m);
            ``None``: the RMS of ``|dq| / |dp|`` over the calibration motions.
        **estimator_options: ``speed_limit`` and the offline fit, see :class:`EstimatorController`.
    """

    def __init__(
        self,
        gain: float = 1.0,
        error_limit: float = 0.025,
        lambda_gain: float = 0.1,
        window_time: float = 2.0,
        prediction_step: float = 1.0,
        iterations: int = 5,
        task_gain: float = 1.0,
        speed_floor: float = 0.01,
        max_feature_speed: float = 0.3,
        min_motion: float | None = None,
        **estimator_options,
    ):
        super().__init__(**estimator_options)
        if not (gain > 0 and error_limit > 0 and lambda_gain >= 0 and window_time > 0):
            raise ValueError(f"need gain > 0, error_limit > 0, lambda_gain >= 0, window_time > 0; got {gain}, "
                             f"{error_limit}, {lambda_gain}, {window_time}")
        if not (0 <= prediction_step < 2 and iterations >= 0 and task_gain >= 0):
            raise ValueError(f"need 0 <= prediction_step < 2, iterations >= 0, task_gain >= 0; got "
                             f"{prediction_step}, {iterations}, {task_gain}")
        if not 0 < speed_floor < max_feature_speed:
            raise ValueError(f"need 0 < speed_floor < max_feature_speed m/s, got {speed_floor}, {max_feature_speed}")
        self.gain, self.error_limit, self.lambda_gain = float(gain), float(error_limit), float(lambda_gain)
        self.window_time = float(window_time)
        self.prediction_step, self.iterations = float(prediction_step), int(iterations)
        self.task_gain = float(task_gain)
        self.speed_floor, self.max_feature_speed = float(speed_floor), float(max_feature_speed)
        if min_motion is not None and not min_motion > 0:
            raise ValueError(f"min_motion must be > 0 rad/m or None (from the calibration), got {min_motion}")
        self._configured_min_motion = self.min_motion = None if min_motion is None else float(min_motion)
        self._window: deque[tuple[np.ndarray, np.ndarray, np.ndarray]] = deque()
        self._previous: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def calibrate(self, data: CalibrationData) -> None:
        """Fit the RBF Jacobian offline (see :class:`EstimatorController`) and, unless given, ``min_motion``."""
        super().calibrate(data)
        if self._configured_min_motion is None:
            feature_motion = np.linalg.norm(data.dp, axis=1)
            moving = feature_motion > 0
            if not moving.any():
                raise ValueError("the calibration motions moved no feature: cannot scale GMLC's learning rate")
            ratio = np.linalg.norm(data.dq, axis=1)[moving] / feature_motion[moving]
            self.min_motion = float(np.sqrt(np.mean(ratio**2)))

    def start_episode(self) -> None:
        if self.min_motion is None and not self.needs_exact_jacobian:
            raise RuntimeError("gmlc needs calibrate(data) (or an explicit min_motion) before the first episode")
        self._window.clear()
        self._previous = None

    def start_stage(self) -> None:
        self._previous = None

    def compute(self, obs: ControlObservation) -> np.ndarray:
        error = limit_keypoint_errors(obs.error, self.error_limit)
        if self.needs_exact_jacobian:  # the law alone, through the FEM's Jacobian: nothing to learn
            jacobian = self.step_jacobian(obs).jacobian
        else:
            theta = self.estimator_features(obs)
            if self._previous is not None:
                self._adapt(obs, theta, error)
            jacobian = self.estimator.jacobian(theta)
            self._previous = (theta, obs.q, obs.p)
        damping = self.lambda_gain * float(np.linalg.norm(error))
        return box_damped_least_squares(jacobian, -self.gain * error, damping, self.speed_limit)

    def _adapt(self, obs: ControlObservation, theta: np.ndarray, error: np.ndarray) -> None:
        """Learn from the motion since the last step (window term) and from the task error, like the authors
        at the current state ``theta`` with the latest measured joint velocity."""
        prev_theta, prev_q, prev_p = self._previous
        u, v = (obs.q - prev_q) / obs.dt, (obs.p - prev_p) / obs.dt
        speed = float(np.linalg.norm(v))
        if speed <= self.max_feature_speed:
            sigma = max(speed, self.speed_floor)
            self._window.append((prev_theta, u / sigma, v / sigma))
        while len(self._window) > max(1, round(self.window_time / obs.dt)):
            self._window.popleft()
        self.estimator.adapt(theta, u, error, obs.dt, self.task_gain, leak=0.0)
        if self._window and self.prediction_step > 0:
            thetas, us, vs = (np.array(column) for column in zip(*self._window, strict=True))
            for _ in range(self.iterations):
                self.estimator.window_prediction_step(thetas, us, vs, self.prediction_step, self.min_motion)
        if not np.isfinite(self.estimator.weights).all():
            raise RuntimeError("GMLC's RBF weights became non-finite; lower task_gain or prediction_step")
