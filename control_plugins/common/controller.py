"""The controller interface every control plugin implements.

A controller sees features, never the simulator: each control step it receives a
:class:`ControlObservation` and returns joint velocities ``q_dot`` of shape ``(12,)`` in rad/s (two 6-DoF
arms, left arm first), and reports what the runner logs of the step in a
:class:`~control_plugins.common.diagnostics.ControllerDiagnostics`. Shapes and values are checked here, once, for
every plugin.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from control_plugins.common.diagnostics import ControllerDiagnostics
from dom_tasks.common.checks import is_finite, is_integer, is_positive, require
from dom_tasks.common.joints import NUM_JOINTS

if TYPE_CHECKING:
    from control_plugins.common.calibration import CalibrationData



def _vector(name: str, value: Any, size: int | None = None) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.ndim != 1 or (size is not None and array.shape[0] != size):
        want = f"({size},)" if size is not None else "(3n,)"
        raise ValueError(f"{name} must have shape {want}, got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} contains NaN or inf: {array}")
    return array


@dataclass(frozen=True)
class ControlObservation:
    """What a controller sees at one control step.

    Attributes:
        t: time since the current stage started, s.
        dt: control period, s (> 0).
        q: joint positions ``(12,)``, rad.
        p: current features ``(3n,)``, metres (n keypoints, xyz each).
        p_star: target features ``(3n,)``, metres.
        stage: task stage index, 0-based: a non-negative ``int`` (numpy integers are taken as ``int``; ``bool``,
            floats and strings are refused).
        jacobian: ``(3n, 12)`` m/rad, the exact ``d p / d q`` of the features' material at this step (the FEM's:
            ``SpongeTaskEnv.feature_jacobian``), an oracle the runner gives only to a controller that sets
            ``needs_exact_jacobian``; None otherwise.
    """

    t: float
    dt: float
    q: np.ndarray
    p: np.ndarray
    p_star: np.ndarray
    stage: int = 0
    jacobian: np.ndarray | None = None

    def __post_init__(self) -> None:
        require("t", self.t, is_finite(self.t) and self.t >= 0, "finite and >= 0 s")
        require("dt", self.dt, is_positive(self.dt), "finite and > 0 s")
        stage = int(self.stage) if is_integer(self.stage) else self.stage  # a numpy integer is shown as an int
        require("stage", stage, is_integer(stage) and stage >= 0, "a non-negative int")
        object.__setattr__(self, "stage", stage)
        object.__setattr__(self, "q", _vector("q", self.q, NUM_JOINTS))
        p = _vector("p", self.p)
        if p.shape[0] == 0 or p.shape[0] % 3:
            raise ValueError(f"p must have shape (3n,) with n >= 1, got {p.shape}")
        object.__setattr__(self, "p", p)
        object.__setattr__(self, "p_star", _vector("p_star", self.p_star, p.shape[0]))
        if self.jacobian is not None:
            jacobian = np.asarray(self.jacobian, dtype=np.float64)
            if jacobian.shape != (p.shape[0], NUM_JOINTS) or not np.isfinite(jacobian).all():
                raise ValueError(f"jacobian must be a finite ({p.shape[0]}, {NUM_JOINTS}) array (d p / d q of these "
                                 f"features), got shape {jacobian.shape}")
            object.__setattr__(self, "jacobian", jacobian)

    @property
    def error(self) -> np.ndarray:
        """Feature error ``e = p - p_star`` ``(3n,)``, metres."""
        return self.p - self.p_star


class Controller(abc.ABC):
    """Base class: :meth:`act` checks the command that :meth:`compute` returns.

    A controller that estimates a Jacobian sets ``needs_calibration = True``; the runner then records
    random motions near the start (:func:`control_plugins.common.calibration.collect_calibration`) and calls
    :meth:`calibrate` once per trial, before the first :meth:`reset`. One that acts through the exact Jacobian
    (an oracle, in simulation only) sets ``needs_exact_jacobian = True``; the runner then gives it in every
    :attr:`ControlObservation.jacobian`. One that holds an estimate says what it is in :meth:`jacobian_estimate`,
    which the runner scores against the exact one.
    """

    needs_calibration: bool = False
    needs_exact_jacobian: bool = False

    def prepare(self) -> None:  # noqa: B027  (optional hook, no-op by default)
        """Load and check everything the controller reads from disk (a trained model, a checkpoint).

        Called once before any trial runs, so that a missing or unreadable file stops the experiment at the door
        rather than failing every trial; raises ``FileNotFoundError`` / ``ValueError`` naming the file and what
        is wrong with it. Calling it again does nothing. A controller that reads nothing keeps this no-op; one
        that does still loads lazily (at its first :meth:`reset` or :meth:`act`) if ``prepare`` was not called.
        """

    def calibrate(self, data: CalibrationData) -> None:  # noqa: B027  (optional hook, no-op by default)
        """Learn from calibration motions near the start; controllers without ``needs_calibration`` ignore it."""

    def reset(self, info: Mapping[str, Any]) -> None:  # noqa: B027  (optional hook, no-op by default)
        """Called at each episode start and each stage switch with the env's info mapping."""

    def act(self, obs: ControlObservation) -> np.ndarray:
        """Joint velocities ``(12,)``, rad/s, for this step."""
        if not isinstance(obs, ControlObservation):
            raise TypeError(f"act() takes a ControlObservation, got {type(obs).__name__}")
        q_dot = np.asarray(self.compute(obs), dtype=np.float64)
        if q_dot.shape != (NUM_JOINTS,):
            raise RuntimeError(f"{type(self).__name__} returned q_dot {q_dot.shape}, expected ({NUM_JOINTS},)")
        if not np.isfinite(q_dot).all():
            raise RuntimeError(f"{type(self).__name__} returned a non-finite q_dot: {q_dot}")
        return q_dot

    def jacobian_estimate(self, obs: ControlObservation) -> np.ndarray | None:
        """The controller's estimate of ``d p / d q`` ``(3n, 12)`` m/rad at ``obs`` as it stands (what its next
        command acts through; nothing is learnt by asking); None where it holds none (the default)."""
        return None

    def diagnostics(self) -> ControllerDiagnostics:
        """What the runner logs of the last :meth:`act` (its bound, violations, notice); by default nothing:
        no bound, no violation, no notice. A controller with bounds or messages overrides it."""
        return ControllerDiagnostics()

    @abc.abstractmethod
    def compute(self, obs: ControlObservation) -> np.ndarray:
        """The command ``(12,)`` in rad/s for a validated observation."""
