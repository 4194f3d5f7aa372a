"""The feature-filter interface: a stage between perception and controller, one reading of ``m = 3n`` features at a
time."""

from __future__ import annotations

import abc

import numpy as np


class FeatureFilter(abc.ABC):
    """Filters the features ``p (m,)`` m the perception gives each control step into what the controller sees.

    :meth:`reset` starts an episode at its first reading ``p0`` and returns the first estimate; :meth:`update` takes
    each later reading and returns the estimate after it. A stage switch changes the targets, not the sponge:
    :meth:`stage_switched` lets a filter say what it expects to change (the default: nothing, the features go on).
    Inputs are checked here: a finite ``(m,)`` vector, the same ``m`` as at :meth:`reset`.
    """

    size: int | None = None
    """``m``, set by :meth:`reset`."""

    def reset(self, p0: np.ndarray) -> np.ndarray:
        """Start at the first reading ``p0 (m,)`` m; returns the first estimate ``(m,)`` m (``p0`` itself)."""
        p0 = self._checked(p0, reset=True)
        self.size = p0.shape[0]
        self._start(p0)
        return p0.copy()

    def update(self, p: np.ndarray) -> np.ndarray:
        """The estimate ``(m,)`` m after the reading ``p (m,)`` m (one control period after the previous one)."""
        if self.size is None:
            raise RuntimeError(f"{type(self).__name__}: reset(p0) must start the episode before update()")
        return self._step(self._checked(p))

    def stage_switched(self) -> None:
        """Hook: the task's stage changed (its targets jumped; the features did not)."""
        return None

    @abc.abstractmethod
    def _start(self, p0: np.ndarray) -> None:
        """Initialise the state from a checked first reading ``(m,)`` float64."""

    @abc.abstractmethod
    def _step(self, p: np.ndarray) -> np.ndarray:
        """The new estimate ``(m,)`` float64 from a checked reading ``(m,)`` float64."""

    def _checked(self, p: np.ndarray, reset: bool = False) -> np.ndarray:
        p = np.asarray(p, dtype=np.float64)
        name = type(self).__name__
        if p.ndim != 1 or p.shape[0] == 0 or (not reset and p.shape[0] != self.size):
            want = "(m,) with m >= 1" if reset else f"({self.size},)"
            raise ValueError(f"{name}: features must have shape {want}, got {p.shape}")
        if not np.isfinite(p).all():
            raise ValueError(f"{name}: features contain NaN or inf")
        return p
