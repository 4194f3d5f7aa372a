"""Camera-to-cell calibration (hand-eye): a file, and the check that a marker held at known TCP poses projects
where the camera sees it.

The *cell frame* is the frame the features live in: dom's simulated world (table top at z = 0, between the two
arms' bases), so a real cell set up as the sim is reads clouds in the frame the networks were trained in.
:class:`CameraCalibration` holds the camera's pose in it (OpenCV axes: x right, y down, z forward), the
intrinsics (OpenCV, pixel centres at ``u + 0.5``) and each arm's base pose in it; it is a JSON file
(:meth:`CameraCalibration.save`, :meth:`CameraCalibration.load`). :func:`reprojection_errors` checks it
(``tools/check_camera_calibration.py``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from dom_tasks.common.atomic_files import write_atomically

FORMAT = "dom camera calibration v1"


@dataclass(frozen=True)
class CameraCalibration:
    """The camera and the arms in the cell frame.

    Attributes:
        camera_to_cell: ``(4, 4)`` m, the camera's OpenCV frame in the cell frame.
        intrinsic: ``(3, 3)`` px, ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (pixel (u, v) spans [u, u + 1)).
        width, height: px, the image the intrinsics are of.
        base_to_cell: ``(2, 4, 4)`` m, each arm's base frame (ur_rtde's) in the cell frame, left arm first.
    """

    camera_to_cell: np.ndarray
    intrinsic: np.ndarray
    width: int
    height: int
    base_to_cell: np.ndarray

    def __post_init__(self):
        for name, shape in (("camera_to_cell", (4, 4)), ("intrinsic", (3, 3)), ("base_to_cell", (2, 4, 4))):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != shape or not np.isfinite(value).all():
                raise ValueError(f"CameraCalibration: {name} must be a finite {shape} array, got shape {value.shape}")
            object.__setattr__(self, name, value)

    def to_cell(self, points: np.ndarray) -> np.ndarray:
        """``(N, 3)`` m: camera-frame points ``(N, 3)`` m in the cell frame."""
        return points @ self.camera_to_cell[:3, :3].T + self.camera_to_cell[:3, 3]

    def project(self, cell_points: np.ndarray) -> np.ndarray:
        """``(N, 2)`` px (u, v; continuous, pixel centres at ``+ 0.5``) of cell-frame points ``(N, 3)`` m."""
        inverse = np.linalg.inv(self.camera_to_cell)
        camera = np.asarray(cell_points, dtype=np.float64) @ inverse[:3, :3].T + inverse[:3, 3]
        uvw = camera @ self.intrinsic.T
        return uvw[:, :2] / uvw[:, 2:3]

    def save(self, path: str | Path) -> Path:
        """Write the calibration as JSON (atomically)."""
        record = {"format": FORMAT, "camera_to_cell": self.camera_to_cell.tolist(),
                  "intrinsic": self.intrinsic.tolist(), "width": self.width, "height": self.height,
                  "base_to_cell": self.base_to_cell.tolist()}
        return write_atomically(path, lambda f: f.write(json.dumps(record, indent=1).encode()))

    @classmethod
    def load(cls, path: str | Path) -> CameraCalibration:
        """The calibration in JSON file ``path``; ValueError naming the file and what is wrong."""
        try:
            record = json.loads(Path(path).read_text())
            if record.get("format") != FORMAT:
                raise ValueError(f"format is {record.get('format')!r}, not {FORMAT!r}")
            return cls(record["camera_to_cell"], record["intrinsic"], int(record["width"]), int(record["height"]),
                       record["base_to_cell"])
        except (OSError, KeyError, TypeError, ValueError) as err:
            raise ValueError(f"{path}: not a camera calibration ({type(err).__name__}: {err})") from err


class ReprojectionCheck(NamedTuple):
    """:func:`reprojection_errors`' result: ``errors (N,)`` px per sample, their ``mean`` and ``max``."""

    errors: np.ndarray
    mean: float
    max: float


def reprojection_errors(calibration: CameraCalibration, arms: np.ndarray, tcp_positions: np.ndarray,
                        detected: np.ndarray, marker_offset=(0.0, 0.0, 0.0)) -> ReprojectionCheck:
    """How far (px) a marker at known TCP positions projects from where the camera detected it.

    Args:
        arms: ``(N,)`` which arm held the marker (0 left, 1 right).
        tcp_positions: ``(N, 3)`` m, the TCP in that arm's base frame (ur_rtde's ``getActualTCPPose()[:3]``).
        detected: ``(N, 2)`` px, the marker's centre as detected in the colour image (u, v; continuous).
        marker_offset: m (3,), the marker's centre from the TCP, in the arm's base frame.
    """
    arms, tcp_positions, detected = np.asarray(arms, int), np.asarray(tcp_positions, float), np.asarray(detected, float)
    if tcp_positions.shape != (len(arms), 3) or detected.shape != (len(arms), 2) or not set(arms) <= {0, 1}:
        raise ValueError(f"need arms (N,) in {{0, 1}}, tcp_positions (N, 3) and detected (N, 2); got {arms.shape}, "
                         f"{tcp_positions.shape}, {detected.shape}")
    base = calibration.base_to_cell[arms]
    marker = tcp_positions + np.asarray(marker_offset, float)
    cell = np.einsum("nij,nj->ni", base[:, :3, :3], marker) + base[:, :3, 3]
    errors = np.linalg.norm(calibration.project(cell) - detected, axis=1)
    return ReprojectionCheck(errors, float(errors.mean()), float(errors.max()))
