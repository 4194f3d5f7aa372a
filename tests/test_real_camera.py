"""The real bridge's camera path through the real pyrealsense2 (a software device fed with frames of dom's Warp
ray-cast camera: no camera here), against the sim cloud of the same scene; and the calibration file and check.

Skipped when pyrealsense2 does not import (the setup installs the extra, and libusb as root: ``tools/setup.sh``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from dom_tasks.real.calibration import CameraCalibration, reprojection_errors
from dom_tasks.real.camera_options import CameraOptions
from dom_tasks.real.extra import real_extra_missing

MISSING = real_extra_missing(("pyrealsense2",))
pytestmark = pytest.mark.skipif(MISSING is not None, reason=f"the real extra is not installed: {MISSING}")

SPONGE_RGB = (242, 204, 64)  # dom's sponge render colour (0.95, 0.8, 0.25)
TABLE_RGB = (140, 107, 76)  # the table's (0.55, 0.42, 0.3)


def task_a_scene(tilted: bool):
    """The Task A sponge at rest under its top camera (or under a tilted, shifted camera with unequal focal lengths
    and an off-centre principal point): the camera, the ray cast and the frame a RealSense would give (depth to the
    sponge or the table top z = 0, the sponge's and the table's colours)."""
    from dom_tasks.scene.camera import top_camera_config
    from dom_tasks.scene.raycast_camera import PinholeCamera, RaycastCamera, RaycastOptions
    from dom_tasks.tasks.placement import place_task_sponge
    from dom_tasks.tasks.slit_open import SlitOpenEnv

    spec = SlitOpenEnv.task_spec
    mesh = place_task_sponge(spec).mesh
    lo, hi = mesh.bounds()
    camera = PinholeCamera.from_config(top_camera_config((lo + hi) / 2, spec.camera_height, 320, 240))
    if tilted:
        cam2world = camera.cam2world.copy()
        cam2world[:3, :3] = cam2world[:3, :3] @ Rotation.from_euler("xy", [6, -4], degrees=True).as_matrix()
        cam2world[:3, 3] += [0.012, -0.02, 0.03]
        camera = PinholeCamera(320, 240, np.array([[300.0, 0, 161.3], [0, 285.0, 118.6], [0, 0, 1]]), cam2world,
                               camera.near, camera.far)
    frame = RaycastCamera(mesh, camera, options=RaycastOptions(whole_millimetres=False)).cast(mesh.vertices[None])
    hit = frame.hit[0].numpy()
    u, v = np.meshgrid(np.arange(320) + 0.5, np.arange(240) + 0.5)
    rays = np.stack([(u - camera.intrinsic[0, 2]) / camera.intrinsic[0, 0],
                     (v - camera.intrinsic[1, 2]) / camera.intrinsic[1, 1], np.ones_like(u)], -1).reshape(-1, 3)
    table_depth = -camera.cam2world[2, 3] / (rays @ camera.cam2world[2, :3])  # where each ray meets z = 0
    depth = np.where(hit, frame.depth[0].numpy().reshape(-1), table_depth).reshape(240, 320)
    rgb = np.where(hit[:, None], SPONGE_RGB, TABLE_RGB).reshape(240, 320, 3).astype(np.uint8)
    calibration = CameraCalibration(camera.cam2world, camera.intrinsic, 320, 240, np.stack([np.eye(4)] * 2))
    return frame.cloud(0), np.flatnonzero(hit), depth, rgb, calibration


def process(options, calibration, depth, rgb, frames=1):
    from dom_tasks.real.realsense import FrameProcessor, SoftwareRealSense

    device = SoftwareRealSense(options, calibration)
    processor = FrameProcessor(options, calibration)
    try:
        for _ in range(frames):
            result = processor.process(device.frameset(depth, rgb))
    finally:
        device.close()
    return result


@pytest.mark.parametrize("tilted", [False, True])
def test_the_realsense_path_gives_the_sim_cloud_pixel_for_pixel(tilted):
    from dom_experiments.loop.clouds import pixel_rankings, ranked_pixel_clouds

    sim_cloud, sim_pixels, depth, rgb, calibration = task_a_scene(tilted)
    options = CameraOptions(align=False, depth_units=1e-4, spatial=False, temporal=False)
    frame = process(options, calibration, depth, rgb)
    np.testing.assert_array_equal(frame.pixels, sim_pixels)  # segmented by colour and the crop: the same pixels
    gap = np.linalg.norm(frame.points - sim_cloud, axis=1)
    assert gap.max() < 1e-4  # depth quantised to 0.1 mm: intrinsics (half-pixel convention) and extrinsics honoured
    aligned = process(CameraOptions(depth_units=1e-4, spatial=False, temporal=False), calibration, depth, rgb)
    kept = np.isin(sim_pixels, aligned.pixels)
    assert kept.mean() > 0.93 and np.isin(aligned.pixels, sim_pixels).all()  # rs.align drops some edge pixels
    np.testing.assert_allclose(aligned.points, sim_cloud[kept], atol=3e-4)  # resampled: within 0.3 mm
    assert frame.points.dtype == np.float32 and frame.pixels.dtype == np.int64
    inputs = ranked_pixel_clouds(frame.points, frame.pixels, 2048, pixel_rankings(1, options.output_pixels))
    assert inputs.shape == (1, 2048, 3)  # fixed-pixel sampling takes the bridge's cloud as the sim's


def test_the_post_processing_filters_and_decimation_keep_the_cloud_on_the_sponge():
    sim_cloud, sim_pixels, depth, rgb, calibration = task_a_scene(False)
    options = CameraOptions(depth_units=1e-4, decimation=2, spatial=True, temporal=True, hole_filling=1)
    holey = depth.copy()
    holey[100:104, 150:156] = 0  # a hole in the sponge's top: hole filling closes it
    frame = process(options, calibration, holey, rgb, frames=3)
    assert options.output_pixels == 160 * 120 and frame.pixels.max() < options.output_pixels
    assert 0.8 < len(frame.points) / (len(sim_pixels) / 4) < 1.2
    distance, _ = cKDTree(sim_cloud).query(frame.points)
    assert np.median(distance) < 1e-3 and np.percentile(distance, 95) < 3e-3
    hole = (np.arange(100, 104) // 2)[:, None] * 160 + (np.arange(150, 156) // 2)[None]
    assert np.isin(hole.ravel(), frame.pixels).all()


def test_the_calibration_file_and_its_reprojection_check(tmp_path):
    _, _, _, _, calibration = task_a_scene(True)
    base = np.stack([np.eye(4), np.eye(4)])
    base[1, :3, 3] = [0.05, 0.0, 0.0]
    calibration = CameraCalibration(calibration.camera_to_cell, calibration.intrinsic, 320, 240, base)
    path = calibration.save(tmp_path / "camera.json")
    loaded = CameraCalibration.load(path)
    np.testing.assert_array_equal(loaded.camera_to_cell, calibration.camera_to_cell)
    tcp = np.array([[0.0, 0.0, 0.08], [0.03, 0.02, 0.1], [-0.05, 0.01, 0.09]])
    arms = np.array([0, 1, 1])
    cell = tcp + base[arms, :3, 3]
    exact = calibration.project(cell)
    assert reprojection_errors(loaded, arms, tcp, exact).max < 1e-9
    check = reprojection_errors(loaded, arms, tcp, exact + [3.0, 4.0])
    np.testing.assert_allclose(check.errors, 5.0)
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="bad.json: not a camera calibration"):
        CameraCalibration.load(tmp_path / "bad.json")


def test_camera_options_name_what_is_allowed():
    with pytest.raises(ValueError, match=r"decimation must be one of \(1, 2"):
        CameraOptions(decimation=0)
    assert CameraOptions(width=640, height=480, decimation=2).output_size == (320, 240)
