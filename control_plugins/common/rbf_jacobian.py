"""The adaptive RBFNN deformation-Jacobian estimator (paper eq. 7-10, 21).

The network input is ``x = [q; p]`` in R^(12 + 3n) (rad, metres). With ``m`` Gaussian units

    theta_k(x) = exp(-||x - c_k||^2 / sigma_k^2)                                    (eq. 8)
    J_hat(x)[a, j] = sum_k theta_k(x) W[k, a, j]                                    (eq. 10)

so ``W[:, a, j]`` is the paper's ``W_ij`` column for feature component ``a`` (keypoint ``a // 3``, axis
``a % 3``) and joint ``j``: ``j_hat_ij = W_ij^T theta(x)`` stacks the three components of keypoint ``i``.

Choices the paper leaves open, made here (and configurable):

* centres: k-means (k-means++ seeding) over the calibration states (the paper: 100 random-motion samples
  near the start);
* widths: one shared ``sigma = width_scale * median distance between centres`` unless given;
* initial weights ``W(0)``: the paper leaves them implicit. We fit them by ridge-regularised least squares
  to the calibration motions, ``min_W sum_s ||dp_s - J_hat(x_s) dq_s||^2 + lambda ||W||^2``, with ``x_s``
  the midpoint of motion ``s`` and ``lambda = ridge * trace(Phi^T Phi) / (12 m)`` relative to the data;
* the adaptive law (eq. 21) ``W_dot = Gamma theta(x) z q_dot^T - gamma W`` is integrated by explicit Euler
  at the control rate; ``Gamma`` (the paper: 1) scales the learning term, ``gamma`` is the
  sigma-modification leak;
* optional composite term: a normalised gradient step on the prediction error ``J_hat dq - dp`` of the
  last measured motion (see :meth:`RBFJacobian.prediction_update`), off in the paper's ``ppc``; ``gmlc``
  takes the same step over a sliding window of motions (:meth:`RBFJacobian.window_prediction_step`).
"""

from __future__ import annotations

import numpy as np
from scipy.cluster.vq import kmeans2
from scipy.spatial.distance import pdist

from control_plugins.common.calibration import CalibrationData
from control_plugins.common.controller import NUM_JOINTS


class RBFJacobian:
    """``J_hat(x) (3n, 12)`` from ``m`` Gaussian units.

    Args:
        centres: ``(m, 12 + 3n)`` unit centres in input space (rad, metres).
        width: Gaussian width ``sigma`` (> 0), same units as the input.
        weights: ``(m, 3n, 12)`` output weights, m/rad.
    """

    def __init__(self, centres: np.ndarray, width: float, weights: np.ndarray):
        self.centres = np.asarray(centres, dtype=np.float64)
        self.weights = np.array(weights, dtype=np.float64)
        m, dim = self.centres.shape
        num_features = dim - NUM_JOINTS
        if num_features <= 0 or num_features % 3 or self.weights.shape != (m, num_features, NUM_JOINTS):
            raise ValueError(f"centres {self.centres.shape} and weights {self.weights.shape} do not describe a "
                             f"(3n, {NUM_JOINTS}) Jacobian over x = [q; p]")
        if not (np.isfinite(width) and width > 0):
            raise ValueError(f"width must be finite and > 0, got {width}")
        self.width = float(width)
        self.num_features = num_features

    @classmethod
    def fit(
        cls,
        data: CalibrationData,
        num_centres: int = 10,
        width: float | None = None,
        width_scale: float = 1.0,
        ridge: float = 1e-3,
        seed: int = 0,
    ) -> RBFJacobian:
        """Centres by k-means over ``data``'s states, width by the median-distance rule, ``W(0)`` by ridge
        least squares on ``data``'s motions (see the module docstring)."""
        states = np.hstack([data.q, data.p])
        if not 1 <= num_centres <= states.shape[0]:
            raise ValueError(f"num_centres must be in [1, {states.shape[0]}] (the samples), got {num_centres}")
        if not ridge > 0:
            raise ValueError(f"ridge must be > 0 (the fit is underdetermined without it), got {ridge}")
        centres, _ = kmeans2(states, num_centres, minit="++", seed=seed)
        if width is None:
            spread = np.median(pdist(centres)) if num_centres > 1 else np.linalg.norm(states.std(axis=0))
            width = width_scale * spread
        net = cls(centres, width, np.zeros((num_centres, data.num_features, NUM_JOINTS)))
        net.weights = net._least_squares_weights(data, ridge)
        return net

    def features(self, x: np.ndarray) -> np.ndarray:
        """Eq. 8: ``theta(x) (m,)`` for an input ``x = [q; p]`` ``(12 + 3n,)``."""
        return np.exp(-np.sum((self.centres - x) ** 2, axis=1) / self.width**2)

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """Eq. 10: ``J_hat = sum_k theta_k W_k`` ``(3n, 12)``, m/rad, for features ``theta (m,)``."""
        return np.tensordot(theta, self.weights, axes=1)

    def adapt(self, theta: np.ndarray, q_dot: np.ndarray, z: np.ndarray, dt: float, gain: float, leak: float):
        """Eq. 21 over one period ``dt`` s: ``W += dt (gain theta z q_dot^T - leak W)``.

        Args:
            theta: ``(m,)`` features at the current input.
            q_dot: ``(12,)`` applied joint velocity, rad/s.
            z: ``(3n,)`` transient variable, 1/m.
            gain: learning gain ``Gamma`` (the paper: 1).
            leak: sigma-modification ``gamma``, 1/s.
        """
        self.weights *= 1.0 - dt * leak
        self.weights += (dt * gain) * theta[:, None, None] * np.multiply.outer(z, q_dot)[None]

    def prediction_update(self, theta: np.ndarray, dq: np.ndarray, dp: np.ndarray, step: float, min_motion: float):
        """Composite term: a normalised gradient step on ``1/2 ||J_hat dq - dp||^2`` for the measured motion
        ``(dq (12,) rad, dp (3n,) m)`` that started where the features were ``theta``.

        ``W -= step theta (J_hat dq - dp) dq^T / (|theta|^2 (|dq|^2 + min_motion^2))``: with ``step`` in
        (0, 2) the prediction error of this motion shrinks by the factor ``1 - step`` (for ``|dq| >>
        min_motion``); motions much smaller than ``min_motion`` rad barely move the weights. This is
        :meth:`window_prediction_step` over a window of one motion.
        """
        self.window_prediction_step(theta[None], dq[None], dp[None], step, min_motion)

    def window_prediction_step(
        self, thetas: np.ndarray, dq: np.ndarray, dp: np.ndarray, step: float, min_motion: float = 0.0
    ) -> float:
        """A normalised gradient step on the mean prediction loss of a window of ``N`` measured motions,

            L(W) = 1/(2N) sum_s ||J_hat(theta_s) dq_s - dp_s||^2,
            W   -= step / T grad L,      T = 1/N sum_s |theta_s|^2 (|dq_s|^2 + min_motion^2).

        ``T`` bounds the largest curvature of ``L`` (the trace of its Hessian), so any ``step`` in (0, 2)
        lowers ``L``; the step does not depend on the units or scale of the motions. A window without
        motion (``T = 0``) leaves ``W`` as it is.

        Args:
            thetas: ``(N, m)`` features where each motion started.
            dq: ``(N, 12)`` joint motions (rad, or any consistent scaling of them).
            dp: ``(N, 3n)`` feature motions (m, scaled like ``dq``).
            step: normalised step, in (0, 2).
            min_motion: regulariser of ``T`` in the units of ``dq`` (>= 0).

        Returns:
            ``L`` before the step.
        """
        if not 0 < step < 2 or min_motion < 0:
            raise ValueError(f"need 0 < step < 2 and min_motion >= 0, got {step}, {min_motion}")
        residuals = np.einsum("sk,kaj,sj->sa", thetas, self.weights, dq) - dp  # (N, 3n)
        loss = 0.5 * float(np.mean(np.sum(residuals**2, axis=1)))
        curvature = float(np.mean(np.sum(thetas**2, axis=1) * (np.sum(dq**2, axis=1) + min_motion**2)))
        if curvature > 0:
            gradient = np.einsum("sk,sa,sj->kaj", thetas, residuals, dq) / len(thetas)
            self.weights -= (step / curvature) * gradient
        return loss

    def _least_squares_weights(self, data: CalibrationData, ridge: float) -> np.ndarray:
        m = self.centres.shape[0]
        theta = np.array([self.features(x) for x in data.midpoints])  # (S, m)
        regressors = (theta[:, :, None] * data.dq[:, None, :]).reshape(len(theta), m * NUM_JOINTS)
        gram = regressors.T @ regressors
        lam = ridge * np.trace(gram) / gram.shape[0]
        solution = np.linalg.solve(gram + lam * np.eye(gram.shape[0]), regressors.T @ data.dp)  # (12m, 3n)
        return solution.reshape(m, NUM_JOINTS, data.num_features).transpose(0, 2, 1)
