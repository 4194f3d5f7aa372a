"""Transformed errors, the transient variable and the time-varying gain of PPC (paper eq. 12-15, 17, 19).

All functions are elementwise over the ``3n`` feature components; errors and bounds in metres, rates in
m/s. ``bounds`` is a :class:`control_plugins.ppc.performance.Bounds` (``lower = phi_a < 0 < upper = phi_b``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from control_plugins.ppc.performance import Bounds
from dom_tasks.common.checks import is_real, require


def transformed_error(e: np.ndarray, bounds: Bounds) -> np.ndarray:
    """Eq. 12-13: ``xi = S(e) e / phi_b + (1 - S(e)) e / phi_a`` with ``S(e) = [e > 0]``; ``xi >= 0``.

    ``xi < 1`` exactly when ``e`` is inside its bounds.
    """
    return np.where(e > 0, e / bounds.upper, e / bounds.lower)


def transformed_error_rate(e: np.ndarray, e_dot: np.ndarray, bounds: Bounds) -> np.ndarray:
    """Eq. 14-15 selected by ``S(e)``: ``xi_dot = e_dot / phi - e phi_dot / phi^2`` (1/s), with
    ``phi = phi_b`` where ``e > 0`` and ``phi_a`` elsewhere."""
    phi = np.where(e > 0, bounds.upper, bounds.lower)
    phi_dot = np.where(e > 0, bounds.upper_rate, bounds.lower_rate)
    return e_dot / phi - e * phi_dot / phi**2


@dataclass(frozen=True)
class ClippedError:
    """An error pulled strictly inside its bounds, with what was done to it (each ``(3n,)``).

    Attributes:
        error: ``e`` with ``|xi|`` limited to ``1 - eps``, metres.
        clipped: components whose ``xi`` exceeded ``1 - eps`` (were changed).
        violated: components outside their bounds (``xi >= 1``), a subset of ``clipped``.
    """

    error: np.ndarray
    clipped: np.ndarray
    violated: np.ndarray


def clip_into_bounds(e: np.ndarray, bounds: Bounds, eps: float) -> ClippedError:
    """Limit ``|xi|`` to ``1 - eps`` so that :func:`transient_variable` stays finite; report what changed.

    Clipping is a safety net, never a silent one: callers count ``violated`` and ``clipped``.
    """
    require("eps", eps, is_real(eps) and 0 < eps < 1, "in (0, 1)")
    xi = transformed_error(e, bounds)
    limit = 1.0 - eps
    error = np.clip(e, limit * bounds.lower, limit * bounds.upper)
    return ClippedError(error=error, clipped=xi > limit, violated=xi >= 1.0)


def transient_variable(e: np.ndarray, bounds: Bounds) -> np.ndarray:
    """Eq. 17: ``z = xi^2 / ((1 - xi^2) e)``, 1/m, in the form ``z = e / (phi^2 - e^2)`` that is exact at
    ``e = 0`` (``phi = phi_b`` where ``e > 0``, ``phi_a`` elsewhere; the two forms agree for ``e != 0``).

    Raises ``ValueError`` if an error lies on or outside its bound: pass :func:`clip_into_bounds` output.
    """
    phi = np.where(e > 0, bounds.upper, bounds.lower)
    gap = phi**2 - e**2
    if not (gap > 0).all():
        raise ValueError(f"errors on or outside their bounds at components {np.flatnonzero(gap <= 0)}; clip first")
    return e / gap


def eta_gain(bounds: Bounds, k_eta: float) -> np.ndarray:
    """Eq. 19: ``eta_i = sqrt((phi_a_dot / phi_a)^2 + (phi_b_dot / phi_b)^2 + K_eta)``, 1/s."""
    require("K_eta", k_eta, is_real(k_eta) and k_eta > 0, "> 0")
    return np.sqrt((bounds.lower_rate / bounds.lower) ** 2 + (bounds.upper_rate / bounds.upper) ** 2 + k_eta)
