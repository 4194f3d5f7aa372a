"""The RealSense path, through pyrealsense2: frames from a camera (:class:`RealSensePipeline`) or from arrays
(:class:`SoftwareRealSense`, pyrealsense2's ``software_device``: the dry run's and the tests' camera), then the
same processing (:class:`FrameProcessor`): depth aligned to colour (``rs.align``), the post-processing filters
(decimation, spatial, temporal, hole filling), ``rs.pointcloud``, the cell frame (the calibration), the crop to
the workspace box and the sponge's segmentation by colour and depth.

The sponge's cloud comes out as the sim camera gives it (:class:`~dom_tasks.real.camera_options.CameraFrame`):
points in row-major pixel order with the index of the pixel that saw each, so ``cloud_sampling=fixed_pixels``
ranks the processed image's pixels as it ranks the sim camera's. pyrealsense2 numbers pixel (u, v) at its
corner where dom's intrinsics put pixel centres at ``u + 0.5``: the intrinsics given to a software device are
shifted by half a pixel so that both deproject a pixel to the same ray.
"""

from __future__ import annotations

import numpy as np

from dom_tasks.real.calibration import CameraCalibration
from dom_tasks.real.camera_options import CameraFrame, CameraOptions
from dom_tasks.real.extra import import_real


def _rs():
    return import_real("pyrealsense2")


class FrameProcessor:
    """Turns a pyrealsense2 frameset (depth + colour) into a :class:`CameraFrame`.

    The filters keep state from frame to frame (the temporal filter), as on the camera: one processor per stream.
    """

    def __init__(self, options: CameraOptions, calibration: CameraCalibration):
        rs = _rs()
        self.options, self.calibration = options, calibration
        self.align = rs.align(rs.stream.color) if options.align else None
        self.filters = []
        if options.decimation > 1:
            decimation = rs.decimation_filter()
            decimation.set_option(rs.option.filter_magnitude, options.decimation)
            self.filters.append(decimation)
        if options.spatial:
            self.filters.append(rs.spatial_filter())
        if options.temporal:
            self.filters.append(rs.temporal_filter())
        if options.hole_filling >= 0:
            holes = rs.hole_filling_filter()
            holes.set_option(rs.option.holes_fill, options.hole_filling)
            self.filters.append(holes)
        self.pointcloud = rs.pointcloud()

    def process(self, frameset) -> CameraFrame:
        """The frame of a pyrealsense2 frameset holding a depth and a colour frame."""
        aligned = frameset if self.align is None else self.align.process(frameset).as_frameset()
        depth, colour = aligned.get_depth_frame(), aligned.get_color_frame()
        if not depth or not colour:
            raise RuntimeError("the frameset lacks a depth or a colour frame")
        for step in self.filters:
            depth = step.process(depth)
        depth = depth.as_depth_frame()
        width, height = depth.get_width(), depth.get_height()
        if (width, height) != self.options.output_size:
            raise RuntimeError(f"processed depth is {width} x {height} px, expected {self.options.output_size}")
        vertices = np.asarray(self.pointcloud.calculate(depth).get_vertices()).view(np.float32).reshape(-1, 3)
        rgb = np.asanyarray(colour.get_data()).copy()
        valid = vertices[:, 2] > 0
        cell = np.zeros_like(vertices)
        cell[valid] = self.calibration.to_cell(vertices[valid].astype(np.float64)).astype(np.float32)
        mask = valid & self._inside_crop(cell) & self._sponge_coloured(rgb, width, height)
        pixels = np.flatnonzero(mask)
        return CameraFrame(cell[pixels], pixels.astype(np.int64), rgb, cell)

    def _inside_crop(self, cell: np.ndarray) -> np.ndarray:
        low, high = np.asarray(self.options.crop_low), np.asarray(self.options.crop_high)
        return ((cell >= low) & (cell <= high)).all(axis=1)

    def _sponge_coloured(self, rgb: np.ndarray, width: int, height: int) -> np.ndarray:
        """``(width * height,)`` bool: the processed pixels whose colour (the colour pixel at their centre, after
        decimation) is in the sponge's HSV box."""
        import cv2

        step = self.options.decimation
        sampled = rgb[step // 2::step, step // 2::step][:height, :width]
        hsv = cv2.cvtColor(np.ascontiguousarray(sampled), cv2.COLOR_RGB2HSV).reshape(-1, 3)
        low, high = np.asarray(self.options.sponge_hsv_low), np.asarray(self.options.sponge_hsv_high)
        return ((hsv >= low) & (hsv <= high)).all(axis=1)


def rs_intrinsics(intrinsic: np.ndarray, width: int, height: int):
    """pyrealsense2 intrinsics (no distortion) of dom's ``intrinsic (3, 3)`` px: the principal point shifted by
    half a pixel (pyrealsense2 deprojects pixel u at u, dom at its centre u + 0.5)."""
    rs = _rs()
    intrinsics = rs.intrinsics()
    intrinsics.width, intrinsics.height = width, height
    intrinsics.fx, intrinsics.fy = float(intrinsic[0, 0]), float(intrinsic[1, 1])
    intrinsics.ppx, intrinsics.ppy = float(intrinsic[0, 2]) - 0.5, float(intrinsic[1, 2]) - 0.5
    intrinsics.model, intrinsics.coeffs = rs.distortion.none, [0.0] * 5
    return intrinsics


class SoftwareRealSense:
    """A simulated RealSense: pyrealsense2's ``software_device`` with a depth (z16) and a colour (rgb8) stream of
    the calibration's intrinsics, fed with arrays (:meth:`frameset`). The frames then go through the library's
    own processing, as a camera's do. Not a camera model: no noise, no IR pattern, no depth-colour offset."""

    def __init__(self, options: CameraOptions, calibration: CameraCalibration):
        rs = _rs()
        if (calibration.width, calibration.height) != (options.width, options.height):
            raise ValueError(f"the calibration is of {calibration.width} x {calibration.height} px, the streams "
                             f"{options.width} x {options.height}")
        self.options = options
        self.device = rs.software_device()
        intrinsics = rs_intrinsics(calibration.intrinsic, options.width, options.height)
        self.depth_sensor, self.colour_sensor = self.device.add_sensor("Depth"), self.device.add_sensor("Color")
        self.depth_profile = self.depth_sensor.add_video_stream(self._stream(rs.stream.depth, 0, 2, rs.format.z16,
                                                                             intrinsics))
        self.colour_profile = self.colour_sensor.add_video_stream(self._stream(rs.stream.color, 1, 3,
                                                                               rs.format.rgb8, intrinsics))
        self.depth_sensor.add_read_only_option(rs.option.depth_units, options.depth_units)
        same = rs.extrinsics()
        same.rotation, same.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]
        self.depth_profile.register_extrinsics_to(self.colour_profile, same)
        self.device.create_matcher(rs.matchers.default)
        self.syncer = rs.syncer()
        self.depth_sensor.open(self.depth_profile)
        self.colour_sensor.open(self.colour_profile)
        self.depth_sensor.start(self.syncer)
        self.colour_sensor.start(self.syncer)
        self.frame_number = 0

    def _stream(self, kind, uid: int, bpp: int, fmt, intrinsics):
        stream = _rs().video_stream()
        stream.type, stream.index, stream.uid = kind, 0, uid
        stream.width, stream.height, stream.fps, stream.bpp, stream.fmt = (
            self.options.width, self.options.height, self.options.fps, bpp, fmt)
        stream.intrinsics = intrinsics
        return stream

    def frameset(self, depth_m: np.ndarray, rgb: np.ndarray, attempts: int = 5):
        """A pyrealsense2 frameset of ``depth_m (H, W)`` m along the optical axis (0: no return; quantised to
        ``depth_units``) and ``rgb (H, W, 3)`` uint8, matched by the library's syncer."""
        shape = (self.options.height, self.options.width)
        if np.shape(depth_m) != shape or np.shape(rgb) != (*shape, 3):
            raise ValueError(f"need depth (H, W) = {shape} m and rgb {(*shape, 3)} uint8; got {np.shape(depth_m)}, "
                             f"{np.shape(rgb)}")
        counts = np.round(np.nan_to_num(np.asarray(depth_m, np.float64)) / self.options.depth_units)
        counts = np.where((counts > 0) & (counts < 65536), counts, 0).astype(np.uint16)
        rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
        for _ in range(attempts):  # the syncer holds back the first pair; the next one comes matched
            self.frame_number += 1
            self._push(self.depth_sensor, self.depth_profile, counts, 2)
            self._push(self.colour_sensor, self.colour_profile, rgb, 3)
            while True:
                frames = self.syncer.wait_for_frames(1000)
                depth = frames.get_depth_frame()
                if depth and frames.get_color_frame() and depth.get_frame_number() == self.frame_number:
                    return frames
                if not self.syncer.poll_for_frames():
                    break
        raise RuntimeError(f"the software device gave no matched depth and colour frame in {attempts} tries")

    def _push(self, sensor, profile, pixels: np.ndarray, bpp: int) -> None:
        rs = _rs()
        frame = rs.software_video_frame()
        frame.pixels, frame.bpp, frame.stride = pixels, bpp, bpp * self.options.width
        frame.timestamp = self.frame_number * 1000.0 / self.options.fps
        frame.domain, frame.frame_number = rs.timestamp_domain.system_time, self.frame_number
        frame.profile = profile.as_video_stream_profile()
        if bpp == 2:
            frame.depth_units = self.options.depth_units
        sensor.on_video_frame(frame)

    def close(self) -> None:
        for sensor in (self.depth_sensor, self.colour_sensor):
            sensor.stop()
            sensor.close()


class RealSensePipeline:
    """A RealSense camera through ``rs.pipeline``: depth (z16) and colour (rgb8) at the options' size and rate."""

    def __init__(self, options: CameraOptions):
        rs = _rs()
        self.options = options
        self.pipeline = rs.pipeline()
        config = rs.config()
        if options.serial:
            config.enable_device(options.serial)
        config.enable_stream(rs.stream.depth, options.width, options.height, rs.format.z16, options.fps)
        config.enable_stream(rs.stream.color, options.width, options.height, rs.format.rgb8, options.fps)
        self.profile = self.pipeline.start(config)
        units = self.profile.get_device().first_depth_sensor().get_depth_scale()
        if not np.isclose(units, options.depth_units, rtol=1e-3):
            self.pipeline.stop()
            raise ValueError(f"the camera's depth units are {units} m, the options say {options.depth_units} m: "
                             "set camera.depth_units to the camera's")

    def colour_intrinsic(self) -> np.ndarray:
        """``(3, 3)`` px, the colour stream's intrinsics in dom's convention (pixel centres at ``u + 0.5``)."""
        rs = _rs()
        stream = self.profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        return np.array([[stream.fx, 0, stream.ppx + 0.5], [0, stream.fy, stream.ppy + 0.5], [0, 0, 1.0]])

    def frameset(self, timeout_ms: int = 1000):
        """The next frameset from the camera."""
        return self.pipeline.wait_for_frames(timeout_ms)

    def close(self) -> None:
        self.pipeline.stop()
