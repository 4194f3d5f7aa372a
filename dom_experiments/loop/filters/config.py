"""Which filter a trial runs (``configs/filter/``), and building it for the trial with measured noise levels."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, Literal

from control_plugins.common.calibration import CalibrationData
from dom_experiments.loop.features import FeatureReader
from dom_experiments.loop.filters.base import FeatureFilter
from dom_experiments.loop.filters.ema import EmaFilter
from dom_experiments.loop.filters.kalman import ConstantVelocityKalman
from dom_experiments.loop.filters.noise_levels import arm_motion, static_jitter
from dom_experiments.loop.filters.passthrough import PassThrough
from dom_tasks.common.checks import is_real, require, require_integer

FilterName = Literal["none", "ema", "kalman"]
FILTERS: tuple[FilterName, ...] = ("none", "ema", "kalman")
OPTIONS = {"none": (), "ema": ("weight",), "kalman": ("jitter_readings",)}
"""The keys each filter's config may set besides ``name``."""


@dataclass(frozen=True)
class FilterConfig:
    """The ``filter`` group of an experiment config, validated.

    Attributes:
        name: one of :data:`FILTERS`: ``"none"`` (the default: features pass unchanged), ``"ema"``
            (:class:`~dom_experiments.loop.filters.EmaFilter`), ``"kalman"``
            (:class:`~dom_experiments.loop.filters.ConstantVelocityKalman`).
        weight: ``ema``: the weight of each new reading, in (0, 1].
        jitter_readings: ``kalman``: readings of the start scene that measure the perception's jitter (>= 2).
    """

    name: FilterName = "none"
    weight: float = 0.25
    jitter_readings: int = 16

    def __post_init__(self):
        require("filter", self.name, self.name in FILTERS, f"one of {FILTERS}")
        require("filter.weight", self.weight, is_real(self.weight) and 0 < self.weight <= 1, "in (0, 1]")
        require_integer("filter.jitter_readings", self.jitter_readings, 2)

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any] | None) -> FilterConfig:
        """From the experiment's ``filter`` mapping (``None``: no filter, what a config from before the filter stage
        means). A key the named filter does not take is refused, naming those it does."""
        if cfg is None:
            return cls()
        name = cfg.get("name")
        require("filter.name", name, name in FILTERS, f"one of {FILTERS}")
        unknown = sorted(set(cfg) - {"name", *OPTIONS[name]})
        if unknown:
            raise ValueError(f"filter {name!r} takes {', '.join(OPTIONS[name]) or 'no options'}, not {unknown}")
        return cls(**{key: value for key, value in cfg.items() if key in {f.name for f in fields(cls)}})

    @property
    def needs_motions(self) -> bool:
        """Whether the filter's noise levels need the calibration's random motions (the trial runs them for it when
        the controller does not calibrate)."""
        return self.name == "kalman"


def trial_filter(config: FilterConfig, reader: FeatureReader, obs: Any, info: Mapping[str, Any],
                 calibration: CalibrationData | None, dt: float, hold_steps: int = 1, seed: int = 0) -> FeatureFilter:
    """The filter of one trial, built at its start (``reader``'s ROI selected on the start observation ``obs``,
    ``info``; ``dt`` the control period, s).

    ``kalman`` measures its noise levels here (:mod:`~dom_experiments.loop.filters.noise_levels`): the reading noise
    from ``config.jitter_readings`` readings of the start scene (:func:`static_jitter`, ``seed`` orders the camera
    clouds), the acceleration and the initial speed uncertainty from the ``calibration`` motions, each held
    ``hold_steps`` periods, less the share of that reading noise (:func:`arm_motion`).
    """
    if config.name == "none":
        return PassThrough()
    if config.name == "ema":
        return EmaFilter(config.weight)
    if calibration is None:
        raise ValueError("filter=kalman sizes its process noise from the calibration motions: pass them")
    jitter = static_jitter(reader, obs, info, config.jitter_readings, seed=seed)
    motion = arm_motion(calibration, dt, hold_steps, reading_std=jitter)
    return ConstantVelocityKalman(dt, measurement_std=jitter, accel_std=motion.accel_std,
                                  initial_speed_std=motion.speed_std)
