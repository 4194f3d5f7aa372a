"""Prescribed-performance functions and error bounds (paper eq. 11, Table I).

Each feature component ``e_i`` (metres) must stay inside ``phi_ai(t) < e_i < phi_bi(t)`` with

    mu_i(t) = (mu_i0 - mu_iinf) exp(-alpha_i t) + mu_iinf,      phi_ai = -delta_i mu_i,   phi_bi = delta_i mu_i.

The paper gives one ``(mu0, mu_inf, alpha)`` triple per Cartesian axis, shared by all keypoints (Table I);
:data:`TABLE_I` holds the three tasks' triples, and :class:`AxisBounds` expands a triple set to the ``3n``
feature components ``[x1, y1, z1, x2, ...]`` (:class:`ComponentBounds`, where a controller may change one
component's ``mu0``). ``t`` is the time since the current stage started, s.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

AXES = ("x", "y", "z")

# Table I of the paper: (mu0 m, mu_inf m, alpha 1/s) per axis, for each task.
TABLE_I: dict[str, dict[str, tuple[float, float, float]]] = {
    "task_a": {"x": (0.1, 0.01, 0.2), "y": (0.1, 0.01, 0.2), "z": (0.1, 0.01, 0.2)},
    "task_b": {"x": (0.1, 0.015, 0.05), "y": (0.15, 0.015, 0.05), "z": (0.15, 0.015, 0.02)},
    "task_c": {"x": (0.15, 0.015, 0.02), "y": (0.15, 0.015, 0.02), "z": (0.05, 0.01, 0.02)},
}


def performance(t: float, mu0: np.ndarray, mu_inf: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Eq. 11: ``mu(t) = (mu0 - mu_inf) exp(-alpha t) + mu_inf``, metres, elementwise."""
    return (mu0 - mu_inf) * np.exp(-alpha * t) + mu_inf


def performance_rate(t: float, mu0: np.ndarray, mu_inf: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Time derivative of eq. 11: ``mu_dot(t) = -alpha (mu0 - mu_inf) exp(-alpha t)``, m/s."""
    return -alpha * (mu0 - mu_inf) * np.exp(-alpha * t)


@dataclass(frozen=True)
class Bounds:
    """The bounds of every feature component at one instant, each ``(3n,)``.

    Attributes:
        lower: ``phi_a = -delta mu`` (negative), metres.
        upper: ``phi_b = delta mu`` (positive), metres.
        lower_rate: ``d phi_a / dt``, m/s.
        upper_rate: ``d phi_b / dt``, m/s.
    """

    lower: np.ndarray
    upper: np.ndarray
    lower_rate: np.ndarray
    upper_rate: np.ndarray


@dataclass(frozen=True)
class ComponentBounds:
    """The eq. 11 parameters of each of the ``3n`` feature components, each ``(3n,)`` (units as in
    :class:`AxisBounds`)."""

    mu0: np.ndarray
    mu_inf: np.ndarray
    alpha: np.ndarray
    delta: np.ndarray

    def at(self, t: float) -> Bounds:
        """The bounds at stage time ``t`` s: ``phi_b = delta mu(t) = -phi_a`` and their rates."""
        mu = self.delta * performance(t, self.mu0, self.mu_inf, self.alpha)
        mu_dot = self.delta * performance_rate(t, self.mu0, self.mu_inf, self.alpha)
        return Bounds(lower=-mu, upper=mu, lower_rate=-mu_dot, upper_rate=mu_dot)

    def covering(self, t: float, magnitude: np.ndarray, components: np.ndarray) -> ComponentBounds:
        """These bounds with ``mu0`` of ``components`` (a boolean ``(3n,)`` mask) raised so that
        ``delta mu(t) = magnitude`` there (metres, ``(3n,)``; ``magnitude > delta mu_inf``); the rest unchanged."""
        mu0 = self.mu0.copy()
        needed = magnitude[components] / self.delta[components]
        mu_inf, alpha = self.mu_inf[components], self.alpha[components]
        mu0[components] = mu_inf + (needed - mu_inf) * np.exp(alpha * t)
        return ComponentBounds(mu0=mu0, mu_inf=self.mu_inf, alpha=self.alpha, delta=self.delta)


@dataclass(frozen=True)
class AxisBounds:
    """Per-axis performance parameters, each ``(3,)`` in x, y, z order.

    Attributes:
        mu0: maximum allowed error at the stage start, metres (> mu_inf).
        mu_inf: allowed steady-state error, metres (> 0).
        alpha: convergence rate, 1/s (> 0).
        delta: bound scale ``delta_i`` of the paper (> 0); the paper's experiments use 1.
    """

    mu0: np.ndarray
    mu_inf: np.ndarray
    alpha: np.ndarray
    delta: np.ndarray

    def __post_init__(self) -> None:
        for name in ("mu0", "mu_inf", "alpha", "delta"):
            value = np.broadcast_to(np.asarray(getattr(self, name), dtype=np.float64), (3,)).copy()
            if not (np.isfinite(value).all() and (value > 0).all()):
                raise ValueError(f"{name} must be finite and > 0 per axis, got {value}")
            object.__setattr__(self, name, value)
        if not (self.mu0 > self.mu_inf).all():
            raise ValueError(f"mu0 must exceed mu_inf on every axis, got mu0={self.mu0}, mu_inf={self.mu_inf}")

    @classmethod
    def from_spec(cls, spec: str | Mapping[str, Sequence[float]], delta: float | Sequence[float] = 1.0) -> AxisBounds:
        """Bounds from a Table I column name (``"task_a"``, ``"task_b"``, ``"task_c"``) or a mapping
        ``{"x": (mu0, mu_inf, alpha), "y": ..., "z": ...}``."""
        if isinstance(spec, str):
            if spec not in TABLE_I:
                raise ValueError(f"unknown bounds preset {spec!r}; Table I presets: {', '.join(TABLE_I)}")
            spec = TABLE_I[spec]
        if set(spec) != set(AXES):
            raise ValueError(f"bounds need exactly the axes {AXES}, got {sorted(spec)}")
        triples = np.array([list(spec[axis]) for axis in AXES], dtype=np.float64)
        if triples.shape != (3, 3):
            raise ValueError(f"each axis needs (mu0, mu_inf, alpha), got {[spec[a] for a in AXES]}")
        return cls(mu0=triples[:, 0], mu_inf=triples[:, 1], alpha=triples[:, 2], delta=np.asarray(delta))

    def components(self, num_features: int) -> ComponentBounds:
        """The parameters of ``num_features = 3n`` components (axis = index mod 3)."""
        if num_features % 3:
            raise ValueError(f"num_features must be a multiple of 3, got {num_features}")
        reps = num_features // 3
        mu0, mu_inf, alpha, delta = (np.tile(v, reps) for v in (self.mu0, self.mu_inf, self.alpha, self.delta))
        return ComponentBounds(mu0=mu0, mu_inf=mu_inf, alpha=alpha, delta=delta)

    def at(self, t: float, num_features: int) -> Bounds:
        """The bounds of ``num_features = 3n`` components (axis = index mod 3) at stage time ``t`` s."""
        return self.components(num_features).at(t)
