"""The joint command of an optimisation-based controller: damped least squares inside a joint-speed box.

    q_dot = argmin ||v_ref - J q_dot||^2 + lambda ||q_dot||^2     s.t.  |q_dot_j| <= limit  for every joint j

is a convex QP; written as ``min ||A q_dot - b||^2`` with ``A = [J; sqrt(lambda) I]`` and ``b = [v_ref; 0]`` it is
a bounded-variable least-squares problem, which :func:`scipy.optimize.lsq_linear` solves with the
Stark-Parker active-set method (``method="bvls"``). The active-set method stops at the exact optimum (up
to rounding) in finitely many steps, where an ADMM solver such as OSQP stops at a tolerance (1e-3 by
default), and 12 variables need no sparse machinery.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import lsq_linear


def box_damped_least_squares(jacobian: np.ndarray, v_ref: np.ndarray, damping: float, limit: float) -> np.ndarray:
    """``q_dot (12,)`` rad/s: the QP of the module docstring.

    Args:
        jacobian: ``J (3n, 12)``, m/rad.
        v_ref: desired feature velocity ``(3n,)``, m/s.
        damping: ``lambda >= 0``, (m/rad)^2 (with ``lambda = 0`` and a rank-deficient ``J`` the optimum is not
            unique; the solver returns one of them).
        limit: joint speed limit, rad/s (> 0).
    """
    jacobian, v_ref = np.asarray(jacobian, dtype=np.float64), np.asarray(v_ref, dtype=np.float64)
    if jacobian.ndim != 2 or v_ref.shape != (jacobian.shape[0],):
        raise ValueError(f"need J (3n, joints) and v_ref (3n,), got {jacobian.shape} and {v_ref.shape}")
    if not (np.isfinite(jacobian).all() and np.isfinite(v_ref).all()):
        raise ValueError("J and v_ref must be finite")
    if not (damping >= 0 and limit > 0):
        raise ValueError(f"need damping >= 0 and limit > 0 rad/s, got {damping}, {limit}")
    joints = jacobian.shape[1]
    a = np.vstack([jacobian, np.sqrt(damping) * np.eye(joints)])
    b = np.concatenate([v_ref, np.zeros(joints)])
    result = lsq_linear(a, b, bounds=(-limit, limit), method="bvls", tol=1e-12)
    if not result.success:
        raise RuntimeError(f"bounded least squares failed: {result.message}")
    return np.clip(result.x, -limit, limit)
