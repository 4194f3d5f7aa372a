"""What the RealSense path is set to, and what it gives: :class:`CameraOptions` and :class:`CameraFrame`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from dom_tasks.common.checks import is_positive, require, require_integer

DECIMATION_MAGNITUDES = (1, 2, 3, 4, 5, 6, 7, 8)
"""librealsense's decimation factors (1: off)."""
HOLE_FILLING_MODES = (-1, 0, 1, 2)
"""-1 off; librealsense's hole filling: 0 fill from the left, 1 farthest from around, 2 nearest from around."""


@dataclass(frozen=True)
class CameraOptions:
    """The camera's streams, post-processing, crop and segmentation; each invalid value raises a ValueError naming it.

    Attributes:
        width, height: px, the depth and colour streams (the D435 takes 640 x 480 at 30 fps; dom's sim camera is
            320 x 240).
        fps: frames per second.
        serial: the camera's serial number, or "" for the first one found.
        align: whether depth is aligned to colour (``rs.align``): needed on a camera, whose colour imager is
            not its depth imager; a software device whose streams share intrinsics and pose can leave it off
            (librealsense's alignment drops a few pixels at depth edges even then: 5 % of the Task A sponge's).
        depth_units: m per depth count (z16): the D435's default 0.001; 0.0001 for the dry run's frames.
        decimation: the decimation filter's magnitude (:data:`DECIMATION_MAGNITUDES`; after alignment to colour).
        spatial, temporal: whether librealsense's spatial and temporal (edge-preserving) filters run.
        hole_filling: one of :data:`HOLE_FILLING_MODES` (-1: off).
        crop_low, crop_high: m (3,), the workspace box in the cell frame: points outside it are dropped.
        sponge_hsv_low, sponge_hsv_high: the sponge's colour, an HSV box (OpenCV's ranges: H 0-179, S and V
            0-255); a point is the sponge's when its colour is in it and it is inside the crop box. The default
            takes dom's yellow sponge (hue 23) and not its brown table (hue 14).
    """

    width: int = 320
    height: int = 240
    fps: int = 30
    serial: str = ""
    align: bool = True
    depth_units: float = 0.001
    decimation: int = 1
    spatial: bool = True
    temporal: bool = True
    hole_filling: int = -1
    crop_low: tuple[float, ...] = (-0.3, -0.2, 0.005)
    crop_high: tuple[float, ...] = (0.3, 0.2, 0.3)
    sponge_hsv_low: tuple[int, ...] = (18, 80, 80)
    sponge_hsv_high: tuple[int, ...] = (40, 255, 255)

    def __post_init__(self):
        for name in ("width", "height", "fps"):
            require_integer(name, getattr(self, name), 1, "CameraOptions")
        require("depth_units", self.depth_units, is_positive(self.depth_units), "a positive number of m",
                "CameraOptions")
        require("decimation", self.decimation, self.decimation in DECIMATION_MAGNITUDES,
                f"one of {DECIMATION_MAGNITUDES}", "CameraOptions")
        require("hole_filling", self.hole_filling, self.hole_filling in HOLE_FILLING_MODES,
                f"one of {HOLE_FILLING_MODES} (-1: off)", "CameraOptions")
        low, high = np.asarray(self.crop_low, float), np.asarray(self.crop_high, float)
        require("crop_low, crop_high", (self.crop_low, self.crop_high),
                low.shape == high.shape == (3,) and bool((low < high).all()), "two (3,) m with low < high",
                "CameraOptions")
        hsv_low, hsv_high = np.asarray(self.sponge_hsv_low), np.asarray(self.sponge_hsv_high)
        require("sponge_hsv_low, sponge_hsv_high", (self.sponge_hsv_low, self.sponge_hsv_high),
                hsv_low.shape == hsv_high.shape == (3,) and bool((hsv_low <= hsv_high).all()),
                "two (3,) HSV triples with low <= high", "CameraOptions")

    @property
    def output_size(self) -> tuple[int, int]:
        """(width, height) px of the processed depth image, the one the pixel indices number."""
        return -(-self.width // self.decimation), -(-self.height // self.decimation)

    @property
    def output_pixels(self) -> int:
        """Pixels of the processed depth image (what fixed-pixel rankings rank)."""
        width, height = self.output_size
        return width * height


class CameraFrame(NamedTuple):
    """One processed frame, in the form the sim camera gives the sponge's cloud.

    Attributes:
        points: ``(M, 3)`` float32, m, the sponge's points in the cell frame, in row-major pixel order.
        pixels: ``(M,)`` int64, the row-major index of the processed depth image's pixel that saw each point.
        rgb: ``(H, W, 3)`` uint8, the colour frame (at the streams' size).
        cloud: ``(P, 3)`` float32, m, every valid point of the frame in the cell frame (before crop and
            segmentation; 0 where a pixel has no depth), ``P`` the processed image's pixels.
    """

    points: np.ndarray
    pixels: np.ndarray
    rgb: np.ndarray
    cloud: np.ndarray
