"""From a desired feature velocity to a safe joint command: damped pseudo-inverse and speed saturation."""

from __future__ import annotations

import numpy as np


def damped_pinv(jacobian: np.ndarray, damping: float) -> np.ndarray:
    """Damped least-squares pseudo-inverse ``(J^T J + lambda^2 I)^-1 J^T`` ``(12, 3n)`` of ``J (3n, 12)``.

    Computed from the SVD as ``V diag(s / (s^2 + lambda^2)) U^T``: equal to ``J^+`` up to a relative
    ``(lambda / s)^2`` where ``s >> lambda``, and bounded by ``1 / (2 lambda)`` in directions where ``J`` is
    singular. ``damping = lambda`` in the units of ``J`` (m/rad); must be > 0.
    """
    if not damping > 0:
        raise ValueError(f"damping must be > 0, got {damping}")
    u, s, vt = np.linalg.svd(jacobian, full_matrices=False)
    return (vt.T * (s / (s**2 + damping**2))) @ u.T


def saturate_speed(q_dot: np.ndarray, limit: float) -> tuple[np.ndarray, bool]:
    """Scale ``q_dot`` (rad/s) uniformly so that no joint exceeds ``limit`` rad/s; keeps its direction.

    Returns the command and whether it was scaled.
    """
    if not limit > 0:
        raise ValueError(f"speed limit must be > 0 rad/s, got {limit}")
    peak = np.abs(q_dot).max()
    if peak <= limit:
        return q_dot, False
    return q_dot * (limit / peak), True
