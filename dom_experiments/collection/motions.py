"""Joint-velocity patterns for data collection: random waypoints near the start, and smooth sinusoids.

A motion is a callable ``motion(step, q) -> q_dot``: ``step`` counts control periods from the episode start,
``q (12,)`` is the measured joint position (rad) and ``q_dot (12,)`` the command (rad/s). Every command stays
within ``speed`` rad/s per joint. :func:`make_motion` builds one from a config dict ``{"kind": ..., **options}``;
:func:`check_motion` checks such a config without an env (every invalid kind, option name or value raises a
ValueError naming it, its value and what is allowed).

* :class:`RandomWaypoints` (training data): a new random waypoint in the box ``q0 +- reach`` every 2 to
  ``max_hold`` steps, approached with a saturated proportional law. The waypoints pull the arms back toward
  the start; each step covers at most ``dt / time_constant`` of the way to the waypoint, so for
  ``dt <= time_constant`` the joints never leave the box (up to the arms' tracking error).
* :class:`SmoothSinusoids` (evaluation sequences): per joint, a sum of ``components`` sinusoids of low
  frequency in ``[min_hz, max_hz]`` with random phases and weights summing to 1, times ``speed``: smooth,
  band-limited deformations (not white noise); the joint positions stay within ``speed / (2 pi min_hz)`` x 2 of
  the start.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from dom_tasks.common.checks import is_integer, is_positive, is_real, require, require_integer

Motion = Callable[[int, np.ndarray], np.ndarray]


class RandomWaypoints:
    """Random waypoints in ``q0 +- reach`` (rad), each held 2 to ``max_hold`` steps (uniform), approached by
    ``q_dot = clip((w - q) / time_constant, -speed, speed)``.

    Args:
        rng: the episode's random generator.
        q0: start joint positions (12,), rad.
        dt: control period, s.
        speed: joint speed limit, rad/s.
        reach: half-width of the waypoint box per joint, rad.
        max_hold: most steps a waypoint is kept (>= 2).
        time_constant: s, of the approach to a waypoint.
    """

    def __init__(self, rng: np.random.Generator, q0: np.ndarray, dt: float, speed: float, reach: float = 0.15,
                 max_hold: int = 20, time_constant: float = 1.0):
        require("reach", reach, is_positive(reach), "a positive finite number (rad)")
        require_integer("max_hold", max_hold, 2)
        require("time_constant", time_constant, is_positive(time_constant), "a positive finite number (s)")
        require("speed", speed, is_positive(speed), "a positive finite number (rad/s)")
        self.rng, self.q0, self.speed, self.reach = rng, np.asarray(q0, dtype=np.float64), speed, reach
        self.max_hold, self.time_constant = max_hold, time_constant
        self.waypoint, self.hold = self.q0, 0

    def __call__(self, step: int, q: np.ndarray) -> np.ndarray:
        if self.hold == 0:
            self.waypoint = self.q0 + self.rng.uniform(-self.reach, self.reach, self.q0.shape)
            self.hold = int(self.rng.integers(2, self.max_hold + 1))
        self.hold -= 1
        return np.clip((self.waypoint - np.asarray(q, dtype=np.float64)) / self.time_constant, -self.speed, self.speed)


class SmoothSinusoids:
    """``q_dot_j(t) = speed sum_k a_jk sin(2 pi f_jk t + phi_jk)`` with ``t = step dt``, ``sum_k a_jk = 1``,
    ``f_jk`` uniform in ``[min_hz, max_hz]``, ``phi_jk`` uniform in ``[0, 2 pi)``. Open loop (ignores ``q``).

    Args:
        rng: the episode's random generator.
        q0: start joint positions (12,), rad (only its shape is used).
        dt: control period, s.
        speed: joint speed limit, rad/s.
        components: sinusoids per joint.
        min_hz, max_hz: frequency band, Hz.
    """

    def __init__(self, rng: np.random.Generator, q0: np.ndarray, dt: float, speed: float, components: int = 2,
                 min_hz: float = 0.03, max_hz: float = 0.15):
        require("components", components, is_integer(components) and components >= 1, "a positive integer")
        require("min_hz", min_hz, is_positive(min_hz), "a positive finite number (Hz)")
        require("max_hz", max_hz, is_real(max_hz) and math.isfinite(max_hz) and max_hz >= min_hz,
                 f"a finite number >= min_hz ({min_hz} Hz)")
        require("speed", speed, is_positive(speed), "a positive finite number (rad/s)")
        require("dt", dt, is_positive(dt), "a positive finite number (s)")
        shape = (len(q0), components)
        weights = rng.uniform(0.0, 1.0, shape)
        self.amplitude = speed * weights / weights.sum(axis=1, keepdims=True)
        self.omega = 2 * np.pi * rng.uniform(min_hz, max_hz, shape)
        self.phase = rng.uniform(0.0, 2 * np.pi, shape)
        self.dt = dt

    def __call__(self, step: int, q: np.ndarray) -> np.ndarray:
        return (self.amplitude * np.sin(self.omega * step * self.dt + self.phase)).sum(axis=1)


MOTIONS = {"waypoints": RandomWaypoints, "smooth": SmoothSinusoids}
ENV_ARGUMENTS = ("rng", "q0", "dt", "speed")
"""The arguments of every motion that come from the episode and the env, not from its config."""


def make_motion(config: Mapping[str, Any], rng: np.random.Generator, q0: np.ndarray, dt: float,
                speed: float) -> Motion:
    """The motion ``config["kind"]`` (a key of :data:`MOTIONS`) with the config's other entries as options;
    ValueError naming the kind, option or value that is not allowed."""
    motion, options = _motion_class(config)
    return motion(rng, q0, dt, speed, **options)


def check_motion(config: Mapping[str, Any]) -> None:
    """ValueError, as :func:`make_motion` raises it, if ``config`` is not a valid motion config (checked by
    building the motion for a 12-joint arm at 10 Hz and 1 rad/s, values every option check allows)."""
    make_motion(config, np.random.default_rng(0), np.zeros(12), dt=0.1, speed=1.0)


def _motion_class(config: Mapping[str, Any]) -> tuple[type, dict[str, Any]]:
    """The class of ``config["kind"]`` and the config's other entries, checked to be options of that class."""
    if not isinstance(config, Mapping):
        raise ValueError(f"a motion must be a mapping {{kind: ..., **options}}, got {config!r}")
    options = dict(config)
    kind = options.pop("kind", None)
    if kind not in MOTIONS:
        raise ValueError(f"kind must be one of {sorted(MOTIONS)}, got {kind!r}")
    allowed = [name for name in inspect.signature(MOTIONS[kind]).parameters if name not in ENV_ARGUMENTS]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ValueError(f"unknown option(s) {unknown} of kind {kind!r}; its options: {sorted(allowed)}")
    return MOTIONS[kind], options
