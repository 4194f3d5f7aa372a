"""The Warp ray-cast camera: against analytic geometry (a box under a pinhole camera, thin and long occluders), and
against the rendered ManiSkill top camera of the same state (pixels, Chamfer, Key-Grid keypoints)."""

from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

import dom_tasks.envs  # noqa: F401  (registers the tasks)
import perception
from dom_experiments.config import group_config
from dom_experiments.loop.clouds import prepare_cloud, resampled_clouds
from dom_tasks.agents import flat_qpos, tcp_poses
from dom_tasks.scene.camera import CAMERA_UID, capture_object_cloud, top_camera_config
from dom_tasks.scene.occluders import BOX, CYLINDER, Occluders, arm_occluders, static_box_occluders
from dom_tasks.scene.raycast_camera import PinholeCamera, RaycastCamera, RaycastOptions, time_raycast
from dom_tasks.softbody import SoftBodySim, voxel_sponge
from dom_tasks.tasks.scripted import joint_line_action
from dom_tasks.tasks.square_grab import BLOCK_HALF_SIZE

BOX_SIZE = (0.1, 0.06, 0.02)
"""m: the analytic scene's box (x, y, z), its base at z = 0 before the per-env shift."""
CAMERA_HEIGHT = 0.3
"""m: the analytic camera looks straight down from (0, 0, 0.3)."""
EXACT = RaycastOptions(whole_millimetres=False)


def down_camera(width=64, height=48, fx=50.0, fy=46.0, cx=31.3, cy=24.6) -> PinholeCamera:
    """A camera at (0, 0, CAMERA_HEIGHT) looking down -z, image x along world x and image rows along -y, with
    unequal focal lengths and an off-centre principal point (so a swapped axis would show)."""
    cam2world = np.eye(4)
    cam2world[:3, :3] = np.diag([1.0, -1.0, -1.0])
    cam2world[2, 3] = CAMERA_HEIGHT
    return PinholeCamera(width, height, np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]]), cam2world, 0.01, 2.0)


def pixel_rays(camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel (row-major), the world x and y offsets per metre of depth of the ray through its centre."""
    u, v = np.meshgrid(np.arange(camera.width) + 0.5, np.arange(camera.height) + 0.5)
    (fx, _, cx), (_, fy, cy) = camera.intrinsic[:2]
    return ((u - cx) / fx).reshape(-1), (-(v - cy) / fy).reshape(-1)


def box_positions(mesh, shifts) -> np.ndarray:
    """(E, N, 3) node positions of the box moved by each shift (E, 3) m."""
    return mesh.vertices[None].astype(np.float64) + np.asarray(shifts, dtype=np.float64)[:, None]


def top_face_pixels(camera: PinholeCamera, shift) -> np.ndarray:
    """(H * W,) bool: the pixels whose centre ray meets the shifted box's top face (closed form)."""
    ray_x, ray_y = pixel_rays(camera)
    depth = CAMERA_HEIGHT - (shift[2] + BOX_SIZE[2])
    x, y = ray_x * depth, ray_y * depth
    return (np.abs(x - shift[0]) < BOX_SIZE[0] / 2) & (np.abs(y - shift[1]) < BOX_SIZE[1] / 2)


def test_a_box_under_the_camera_gives_exact_depths_points_and_projected_area():
    mesh = voxel_sponge(BOX_SIZE, pitch=0.02)
    camera = down_camera()
    shifts = np.array([[0.0, 0.0, 0.10], [0.012, -0.007, 0.05], [1.0, 0.0, 0.0]])  # the last one out of view
    frame = RaycastCamera(mesh, camera, num_envs=3, options=EXACT).cast(box_positions(mesh, shifts))
    ray_x, ray_y = pixel_rays(camera)
    for env, shift in enumerate(shifts):
        expected = top_face_pixels(camera, shift)
        hit = frame.hit[env].numpy()
        np.testing.assert_array_equal(hit, expected)
        top = shift[2] + BOX_SIZE[2]
        depth = frame.depth[env].numpy().reshape(-1)
        np.testing.assert_allclose(depth[hit], CAMERA_HEIGHT - top, atol=1e-6)
        assert (depth[~hit] == 0).all()
        cloud = frame.cloud(env)
        exact = np.stack([ray_x[hit] * (CAMERA_HEIGHT - top), ray_y[hit] * (CAMERA_HEIGHT - top),
                          np.full(hit.sum(), top)], axis=1)
        np.testing.assert_allclose(cloud, exact, atol=1e-6)
    assert len(frame.cloud(2)) == 0
    for env in (0, 1):  # the face's projection: a rectangle of these sides in px; its pixel centres differ by
        depth = CAMERA_HEIGHT - shifts[env, 2] - BOX_SIZE[2]  # less than one row and one column from its area
        sides = BOX_SIZE[0] * 50.0 / depth, BOX_SIZE[1] * 46.0 / depth
        assert abs(frame.hit[env].sum().item() - sides[0] * sides[1]) <= sides[0] + sides[1] + 1


def test_positions_are_truncated_to_millimetres_in_the_camera_frame_as_maniskill_stores_them():
    mesh = voxel_sponge(BOX_SIZE, pitch=0.02)
    camera, positions = down_camera(), box_positions(mesh, [[0.0031, -0.0047, 0.1123]])
    exact = RaycastCamera(mesh, camera, options=EXACT).cast(positions)
    truncated = RaycastCamera(mesh, camera).cast(positions)
    np.testing.assert_array_equal(truncated.hit, exact.hit)
    rotation, origin = camera.cam2world[:3, :3], camera.cam2world[:3, 3]
    exact_mm, truncated_mm = (1e3 * (frame.cloud(0).astype(np.float64) - origin) @ rotation
                              for frame in (exact, truncated))
    np.testing.assert_allclose(truncated_mm, np.round(truncated_mm), atol=1e-3)  # whole millimetres
    assert (np.sign(truncated_mm) * np.sign(exact_mm) >= 0).all()  # toward zero, by less than 1 mm
    shortfall = np.abs(exact_mm) - np.abs(truncated_mm)
    assert shortfall.min() > -1e-3 and shortfall.max() < 1 + 1e-3
    np.testing.assert_allclose(truncated.depth[0].numpy().reshape(-1)[truncated.hit[0].numpy()],
                               truncated_mm[:, 2] / 1e3, atol=1e-6)


def rotated_plate(center, half_extents, yaw) -> tuple[Occluders, Callable]:
    """A thin box occluder turned by ``yaw`` about z, and the test whether a world point (x, y) at its height lies
    inside it."""
    quat = Rotation.from_euler("z", yaw).as_quat()[[3, 0, 1, 2]]
    occluders = Occluders(np.array([BOX]), np.array([half_extents]), np.r_[center, quat][None, None])
    inverse = Rotation.from_euler("z", -yaw).as_matrix()[:2, :2]

    def inside(x, y):
        local = np.stack([x - center[0], y - center[1]], axis=1) @ inverse.T
        return (np.abs(local) < half_extents[:2]).all(axis=1)

    return occluders, inside


def test_occluders_hide_exactly_the_pixels_whose_ray_meets_them_first():
    mesh = voxel_sponge(BOX_SIZE, pitch=0.02)
    camera = down_camera(width=96, height=72, fx=70.0, fy=66.0, cx=47.7, cy=35.2)
    shift = np.array([0.0, 0.0, 0.05])
    positions = box_positions(mesh, [shift])
    raycast = RaycastCamera(mesh, camera, options=EXACT)
    visible = raycast.cast(positions).hit[0].numpy()
    ray_x, ray_y = pixel_rays(camera)

    plate_z = 0.15
    plate, inside = rotated_plate(np.array([0.02, 0.01, plate_z]), np.array([0.03, 0.012, 1e-6]), 0.6)
    depth = CAMERA_HEIGHT - plate_z
    hidden = inside(ray_x * depth, ray_y * depth)
    assert 0 < (visible & hidden).sum() < visible.sum()
    np.testing.assert_array_equal(raycast.cast(positions, plate).hit[0].numpy(), visible & ~hidden)

    disc_center = np.array([-0.025, -0.005, 0.12])
    disc = Occluders(np.array([CYLINDER]), np.array([[0.018, 0.018, 1e-6]]), np.r_[disc_center, 1, 0, 0, 0][None, None])
    depth = CAMERA_HEIGHT - disc_center[2]
    hidden = np.hypot(ray_x * depth - disc_center[0], ray_y * depth - disc_center[1]) < 0.018
    assert 0 < (visible & hidden).sum()
    np.testing.assert_array_equal(raycast.cast(positions, disc).hit[0].numpy(), visible & ~hidden)

    # a long cylinder along x (turned from z by 90 degrees about y): its silhouette is where the ray's line in the
    # y-z plane passes within the radius of its axis
    axis_y, axis_z, radius = 0.012, 0.14, 0.01
    quat = Rotation.from_euler("y", np.pi / 2).as_quat()[[3, 0, 1, 2]]
    bar = Occluders(np.array([CYLINDER]), np.array([[radius, radius, 1.0]]), np.r_[0, axis_y, axis_z, quat][None, None])
    direction = np.stack([ray_y, -np.ones_like(ray_y)], axis=1) / np.hypot(ray_y, 1.0)[:, None]
    to_axis = np.array([axis_y, axis_z - CAMERA_HEIGHT])
    hidden = np.abs(direction[:, 0] * to_axis[1] - direction[:, 1] * to_axis[0]) < radius
    assert 0 < (visible & hidden).sum()
    both = Occluders.concat(bar, disc)
    np.testing.assert_array_equal(raycast.cast(positions, bar).hit[0].numpy(), visible & ~hidden)
    assert raycast.cast(positions, both).hit[0].sum() < raycast.cast(positions, bar).hit[0].sum()


def test_positions_come_as_numpy_torch_or_the_fems_warp_view():
    mesh = voxel_sponge(BOX_SIZE, pitch=0.02)
    sim = SoftBodySim(mesh, num_envs=2)
    sim.set_positions(box_positions(mesh, [[0.0, 0.0, 0.1], [0.01, -0.01, 0.06]]))
    raycast = RaycastCamera(mesh, down_camera(), num_envs=2)
    expected = raycast.cast(sim.positions)
    for positions in (sim.positions_torch(), sim.positions_warp):
        frame = raycast.cast(positions)
        np.testing.assert_array_equal(frame.hit, expected.hit)
        np.testing.assert_array_equal(frame.points, expected.points)


def test_bad_input_is_refused():
    mesh = voxel_sponge(BOX_SIZE, pitch=0.02)
    raycast = RaycastCamera(mesh, down_camera(), num_envs=2)
    positions = box_positions(mesh, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="num_envs, num_nodes, 3"):
        raycast.cast(positions[:1])
    positions[1, 3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        raycast.cast(positions)
    with pytest.raises(ValueError, match="cover 1 envs"):
        raycast.cast(box_positions(mesh, np.zeros((2, 3))), static_box_occluders((0, 0, 0.2), (0.01,) * 3, 1))
    with pytest.raises(ValueError, match="BOX"):
        Occluders(np.array([5]), np.ones((1, 3)), np.zeros((1, 1, 7)))
    with pytest.raises(ValueError, match="tcp_poses"):
        arm_occluders(np.zeros((1, 7)))
    with pytest.raises(ValueError, match="wrist_angles"):
        arm_occluders(np.zeros((2, 2, 7)), np.zeros(2))


def test_from_config_is_the_top_camera_looking_down():
    config = top_camera_config((0.01, -0.02, 0.1), 0.25, 320, 240, 45.0)
    camera = PinholeCamera.from_config(config)
    focal = 120 / np.tan(np.deg2rad(22.5))
    np.testing.assert_allclose(camera.intrinsic, [[focal, 0, 160], [0, focal, 120], [0, 0, 1]])
    np.testing.assert_allclose(camera.cam2world[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-6)
    np.testing.assert_allclose(camera.cam2world[:3, 3], [0.01, -0.02, 0.35], atol=1e-6)


def test_timing_reports_each_part():
    mesh = voxel_sponge(BOX_SIZE, pitch=0.02)
    timing = time_raycast(RaycastCamera(mesh, down_camera(), num_envs=2), box_positions(mesh, np.zeros((2, 3))),
                          repeats=2)
    assert timing.num_envs == 2 and min(timing.refit_ms, timing.render_ms, timing.clouds_ms) > 0
    assert timing.per_env_step_ms == pytest.approx((timing.refit_ms + timing.render_ms + timing.clouds_ms) / 2)


# ---------------------------------------------------------------------------------------------------- rendered


def chamfer_mm(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Chamfer distance, mm: the mean of the two clouds' mean nearest-neighbour distances."""
    return 500.0 * (cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())


def task_occluders(task) -> Occluders:
    """What hides the sponge in ``task``'s scene: the arms' clamps and wrists, and Task B's block."""
    arms = arm_occluders(tcp_poses(task.agent), flat_qpos(task.agent)[:, [5, 11]])
    if not hasattr(task, "block_centre"):
        return arms
    return Occluders.concat(arms, static_box_occluders(task.block_centre(), BLOCK_HALF_SIZE, 1))


def keypoint_agreement(extractor, raycast: np.ndarray, rendered: np.ndarray, subsets: int = 6,
                       seed: int = 0) -> tuple[float, float]:
    """(offset, jitter) mm: the mean keypoint distance between the ray-cast and rendered clouds' readings (each the
    mean over ``subsets`` farthest-point subsets, prepared as the perception's clouds), and the extractor's jitter:
    the mean keypoint distance between readings of two different farthest-point subsets of the rendered cloud,
    averaged over the pairs."""
    rng = np.random.default_rng(seed)
    ray_readings = extractor(resampled_clouds(raycast, 2048, subsets, rng))
    rendered_readings = extractor(resampled_clouds(rendered, 2048, subsets, rng))
    offset = np.linalg.norm(ray_readings.mean(axis=0) - rendered_readings.mean(axis=0), axis=1).mean()
    jitter = np.mean([np.linalg.norm(rendered_readings[i] - rendered_readings[j], axis=1).mean()
                      for i in range(subsets) for j in range(i + 1, subsets)])
    return 1e3 * float(offset), 1e3 * float(jitter)


def compare_with_rendered(task, obs, raycast: RaycastCamera, extractor) -> dict:
    """The ray-cast view of the task's current state against its rendered camera: pixel sets, Chamfer, keypoints."""
    frame = raycast.cast(task.sponge_sim.positions, task_occluders(task))
    rendered, pixels, _ = capture_object_cloud(task.scene.sensors[CAMERA_UID], task.sponge_render.segmentation_id)
    segmentation = obs["pointcloud"]["segmentation"][0].reshape(-1).numpy() == task.sponge_render.segmentation_id
    np.testing.assert_array_equal(task.sponge_cloud(obs), rendered)
    np.testing.assert_array_equal(task.sponge_pixels(obs), pixels)
    np.testing.assert_array_equal(pixels, np.flatnonzero(segmentation))
    hit = frame.hit[0].numpy()
    offset, jitter = keypoint_agreement(extractor, frame.cloud(0), rendered)
    single = extractor(prepare_cloud(frame.cloud(0), 2048)) - extractor(prepare_cloud(rendered, 2048))
    return dict(iou=(hit & segmentation).sum() / (hit | segmentation).sum(), ray_only=(hit & ~segmentation).sum(),
                rendered_only=(segmentation & ~hit).sum(), chamfer_mm=chamfer_mm(frame.cloud(0), rendered),
                unoccluded_chamfer_mm=chamfer_mm(raycast.cast(task.sponge_sim.positions).cloud(0), rendered),
                offset_mm=offset, jitter_mm=jitter, single_reading_mm=1e3 * np.linalg.norm(single, axis=1).mean())


def check_task(env_id: str, task_name: str, steps: int, checks: int) -> list[dict]:
    env = gym.make(env_id, obs_mode="pointcloud", sim_backend="physx_cpu", render_backend="sapien_cpu")
    try:
        obs, _ = env.reset(seed=0)
        task = env.unwrapped
        config = task._default_sensor_configs[0]
        camera = PinholeCamera.from_config(config)
        params = task.scene.sensors[CAMERA_UID].get_params()
        np.testing.assert_allclose(camera.intrinsic, params["intrinsic_cv"][0].numpy(), rtol=1e-6)
        world2cam = np.linalg.inv(camera.cam2world)[:3]
        np.testing.assert_allclose(world2cam, params["extrinsic_cv"][0].numpy(), atol=1e-6)
        raycast = RaycastCamera(task.mesh, camera)
        fast_model = [f"task={task_name}", "perception_sizes@perception=fast", "perception.model=keygrid_fast"]
        extractor = perception.make(group_config("perception", "keygrid", fast_model))
        results = [dict(step=0, stage=0, **compare_with_rendered(task, obs, raycast, extractor))]
        for step in range(1, steps + 1):
            obs, *_ = env.step(joint_line_action(task))
            if step % (steps // checks) == 0:
                compared = compare_with_rendered(task, obs, raycast, extractor)
                results.append(dict(step=step, stage=task.stage, **compared))
    finally:
        env.close()
    for result in results:
        print(task_name, {k: round(float(v), 4) for k, v in result.items()})
        assert result["iou"] > 0.995, result  # the same pixels see the sponge
        assert result["chamfer_mm"] <= 2.0, result
        assert result["chamfer_mm"] < result["unoccluded_chamfer_mm"], result  # the clamps' occlusion counts
        assert result["offset_mm"] <= result["jitter_mm"], result
    return results


def test_the_raycast_cloud_is_the_rendered_cloud_on_task_a():
    check_task("DOM-SlitOpen-v1", "slit_open", steps=8, checks=1)


@pytest.mark.slow
@pytest.mark.parametrize(("env_id", "task_name", "steps"), [("DOM-SlitOpen-v1", "slit_open", 80),
                                                          ("DOM-SquareGrab-v1", "square_grab", 240),
                                                          ("DOM-LetterShape-v1", "letter_shape", 160)])
def test_the_raycast_cloud_is_the_rendered_cloud_on_every_task(env_id, task_name, steps):
    results = check_task(env_id, task_name, steps, checks=4)
    if task_name != "slit_open":
        assert results[-1]["stage"] == 1, "the scripted motion reaches the last stage"


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_gives_the_cpu_frame():
    mesh = voxel_sponge(BOX_SIZE, pitch=0.02)
    positions = box_positions(mesh, [[0.0, 0.0, 0.1], [0.01, 0.02, 0.05]])
    occluders = static_box_occluders((0.02, 0.0, 0.2), (0.01, 0.03, 0.002), 2)
    cpu = RaycastCamera(mesh, down_camera(), num_envs=2).cast(positions, occluders)
    cuda = RaycastCamera(mesh, down_camera(), num_envs=2, device="cuda:0").cast(torch.as_tensor(positions).cuda(),
                                                                                 occluders)
    np.testing.assert_array_equal(cuda.hit.cpu(), cpu.hit)
    np.testing.assert_allclose(cuda.points.cpu(), cpu.points, atol=1e-6)
