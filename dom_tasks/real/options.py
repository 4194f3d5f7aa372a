"""The real env's options (:class:`RealEnvOptions`), and how a config mapping becomes them, refusing unknown keys."""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from dom_tasks.real.arms import ArmsOptions
from dom_tasks.real.camera_options import CameraOptions
from dom_tasks.real.limits import ArmLimits
from dom_tasks.real.streamer import StreamOptions


@dataclass(frozen=True)
class RealEnvOptions:
    """The real (or dry-run) env; the config group ``env=real`` (``configs/env/real.yaml``) holds them as ``real``.

    Attributes:
        dry_run: drive the simulator behind the stand-in (:mod:`dom_tasks.real.standin`) and a software RealSense
            instead of the arms and the camera (no hardware; nothing else changes).
        arms: :class:`~dom_tasks.real.arms.ArmsOptions` (hosts, limits, stream, start check).
        camera: :class:`~dom_tasks.real.camera_options.CameraOptions`.
        calibration_file: the camera calibration (:class:`~dom_tasks.real.calibration.CameraCalibration` JSON);
            the dry run makes its own from the sim camera when "".
        targets_file: the stages' target clouds recorded from a demonstration (``.npz``: ``cloud_<stage>`` (M, 3)
            m and ``pixels_<stage>`` (M,)); the dry run records them from the sim's targets.
        log_dir: where each episode's bridge log (every command and reading) is written ("" for nowhere).
    """

    dry_run: bool = False
    arms: ArmsOptions = field(default_factory=ArmsOptions)
    camera: CameraOptions = field(default_factory=CameraOptions)
    calibration_file: str = ""
    targets_file: str = ""
    log_dir: str = ""

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any] | None) -> RealEnvOptions:
        """The options of a (nested) config mapping; ValueError naming an unknown key and the keys allowed, or a
        bad value (each option class checks its own)."""
        return _build(cls, mapping or {}, "real")


NESTED = {"arms": ArmsOptions, "camera": CameraOptions, "limits": ArmLimits, "stream": StreamOptions}
"""The option classes nested in :class:`RealEnvOptions`, by key."""


def _build(cls: type, mapping: Mapping[str, Any], where: str):
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(mapping) - names)
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}; {cls.__name__} takes {sorted(names)}")
    hints = typing.get_type_hints(cls)
    values = {}
    for key, value in mapping.items():
        if key in NESTED and NESTED[key] is hints[key]:
            values[key] = _build(NESTED[key], value or {}, f"{where}.{key}")
        elif isinstance(value, list | tuple):
            values[key] = tuple(value)
        else:
            values[key] = value
    return cls(**values)


def option_defaults(cls: type = RealEnvOptions) -> dict[str, Any]:
    """The defaults of an option class as a plain nested mapping (what ``configs/env/real.yaml`` spells out)."""
    default = cls()

    def plain(value):
        if dataclasses.is_dataclass(value):
            return option_defaults(type(value))
        return list(value) if isinstance(value, tuple) else value

    return {f.name: plain(getattr(default, f.name)) for f in dataclasses.fields(cls)}
