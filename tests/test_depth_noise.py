"""The D435-class depth-noise model (:mod:`dom_tasks.scene.depth_noise`): its axial noise, flying pixels, holes and
quantisation on synthetic depth images, its seeding, and both cameras with it (the Warp ray cast through the
batched env, the rendered camera through the ManiSkill env) and without it."""

import gymnasium as gym
import numpy as np
import pytest
import torch

import dom_tasks.envs  # noqa: F401  (registers the tasks)
from dom_tasks.batched import BatchedSpongeEnv
from dom_tasks.scene.camera import CAMERA_UID, capture_object_cloud, top_camera_config
from dom_tasks.scene.depth_noise import DepthNoiseOptions, add_depth_noise, depth_noise_rng
from dom_tasks.scene.raycast_camera import PinholeCamera, RaycastCamera
from dom_tasks.softbody import voxel_sponge
from dom_tasks.tasks.options import SpongeTaskOptions

FOCAL = 300.0
"""px, the synthetic images' focal length."""
QUIET = dict(hole_fraction=0.0, edge_hole_fraction=0.0, flying_probability=0.0)
"""Options that leave only the axial noise and the quantisation."""


def noisy(depth, seed=0, **options):
    return add_depth_noise(depth, FOCAL, DepthNoiseOptions(**options), depth_noise_rng(seed, 0))


def step_image(near=0.2, far=0.3, shape=(60, 80)):
    """A depth step: the left half at ``near`` m, the right half at ``far`` m."""
    depth = np.full(shape, far)
    depth[:, : shape[1] // 2] = near
    return depth


@pytest.mark.parametrize("scale", [1.0, 2.0])
def test_the_axial_noise_grows_with_depth_squared_as_intels_model_and_with_the_scale(scale):
    options = DepthNoiseOptions(scale=scale, depth_unit=1e-5, **QUIET)  # 10 um: the z16 counts reach 0.65 m
    for depth in (0.3, 0.6):
        frame = noisy(np.full((200, 200), depth), scale=scale, depth_unit=1e-5, **QUIET)
        expected = scale * depth**2 * 0.08 / (FOCAL * 0.05)
        assert options.sigma(depth, FOCAL) == pytest.approx(expected)
        assert np.std(frame.depth - depth) == pytest.approx(expected, rel=0.1)
        assert abs(np.mean(frame.depth - depth)) < 0.05 * expected
        assert not frame.flying.any() and not frame.holes.any()


def test_flying_pixels_occur_only_next_to_depth_edges_and_lie_between_the_two_sides():
    depth = step_image()
    frame = noisy(depth, subpixel=1e-6, hole_fraction=0.0, edge_hole_fraction=0.0, flying_probability=0.5)
    edge_columns = np.zeros(depth.shape, bool)
    edge_columns[:, 39:41] = True  # the two columns either side of the step
    assert frame.flying.any() and not (frame.flying & ~edge_columns).any()
    assert 0.35 < frame.flying[edge_columns].mean() < 0.65
    flown = frame.depth[frame.flying]
    assert ((flown >= 0.2) & (flown <= 0.3)).all() and len(np.unique(flown)) > 10
    np.testing.assert_array_equal(frame.depth[~frame.flying], depth[~frame.flying])  # the rest: quantised only
    gentle = np.add.outer(np.zeros(60), 0.2 + 0.005 * np.arange(80))  # 5 mm a pixel: under the 10 mm threshold
    assert not noisy(gentle, flying_probability=1.0).flying.any()


def test_the_hole_fractions_match_their_parameters_and_the_scale():
    flat = np.full((300, 300), 0.25)
    for scale in (1.0, 0.5):
        frame = noisy(flat, scale=scale, hole_fraction=0.1)
        assert frame.holes.mean() == pytest.approx(0.1 * scale, rel=0.05)
        assert (frame.z16[frame.holes] == 0).all() and (frame.z16[~frame.holes] > 0).all()
    step = step_image(shape=(400, 80))
    frame = noisy(step, hole_fraction=0.0, edge_hole_fraction=0.3)
    assert frame.holes[:, 39:41].mean() == pytest.approx(0.3, rel=0.1)
    assert not frame.holes[:, :39].any() and not frame.holes[:, 41:].any()
    assert not (frame.holes & frame.flying).any()


def test_depths_are_z16_counts_of_the_depth_unit():
    depth = np.array([[0.25046, 0.0, 0.2]])
    for unit, counts in ((0.001, [250, 0, 200]), (0.0001, [2505, 0, 2000])):
        frame = noisy(depth, scale=0.0, depth_unit=unit)
        assert frame.z16.dtype == np.uint16
        np.testing.assert_array_equal(frame.z16, [counts])
        np.testing.assert_array_equal(frame.depth, np.array([counts]) * unit)
    assert noisy(np.full((1, 1), 70.0), scale=0.0).z16[0, 0] == 0  # past the z16 range: no depth
    frame = noisy(np.full((50, 50), 0.4))  # noise on: still whole counts of 1 mm
    np.testing.assert_allclose(frame.depth * 1000, np.rint(frame.depth * 1000), atol=1e-9)


def test_the_same_seed_gives_the_same_frame_and_another_seed_another():
    depth = step_image()
    first, again, other = noisy(depth, seed=7), noisy(depth, seed=7), noisy(depth, seed=8)
    for name in ("z16", "flying", "holes"):
        np.testing.assert_array_equal(getattr(first, name), getattr(again, name))
    assert not np.array_equal(first.z16, other.z16)
    assert not np.array_equal(first.z16, add_depth_noise(depth, FOCAL, DepthNoiseOptions(),
                                                         depth_noise_rng(7, 1)).z16)  # another step
    assert not np.array_equal(first.z16, add_depth_noise(depth, FOCAL, DepthNoiseOptions(),
                                                         depth_noise_rng(7, 0, stage=0)).z16)  # a target frame


def test_points_move_along_their_rays_to_the_noisy_depth():
    depth = step_image()
    frame = noisy(depth)
    points = np.random.default_rng(0).normal(size=(*depth.shape, 3)) * depth[..., None]
    moved = frame.moved(points, depth)
    kept = frame.z16 > 0
    np.testing.assert_allclose(np.cross(moved[kept], points[kept]), 0.0, atol=1e-12)  # on the same rays
    np.testing.assert_allclose(moved[kept], points[kept] * (frame.depth / depth)[kept][:, None])
    assert (moved[~kept] == 0).all()


def test_bad_options_and_images_are_refused_naming_what_is_allowed():
    with pytest.raises(ValueError, match=r"DepthNoiseOptions: scale must be a finite number >= 0, got -1"):
        DepthNoiseOptions(scale=-1)
    with pytest.raises(ValueError, match=r"hole_fraction must be a probability in \[0, 1\], got 1.5"):
        DepthNoiseOptions(hole_fraction=1.5)
    with pytest.raises(ValueError, match="depth_unit must be a finite number > 0"):
        DepthNoiseOptions(depth_unit=0)
    with pytest.raises(ValueError, match=r"SpongeTaskOptions: depth_noise must be None, DepthNoiseOptions or a "
                                         r"mapping of its keys \['scale'"):
        SpongeTaskOptions(depth_noise={"level": 1})
    with pytest.raises(ValueError, match="SpongeTaskOptions: DepthNoiseOptions: subpixel must be"):
        SpongeTaskOptions(depth_noise={"subpixel": -0.1})
    assert SpongeTaskOptions(depth_noise={"scale": 0.5}).depth_noise == DepthNoiseOptions(scale=0.5)
    assert SpongeTaskOptions().depth_noise is None
    with pytest.raises(ValueError, match=r"depth must be a finite \(H, W\) image of depths >= 0 m"):
        noisy(np.full(5, 0.2))
    with pytest.raises(ValueError, match="focal_px must be a finite focal length > 0 px"):
        add_depth_noise(np.full((2, 2), 0.2), 0.0, DepthNoiseOptions(), depth_noise_rng(0, 0))


def test_the_ray_cast_sees_the_table_and_noises_its_whole_depth_image():
    mesh = voxel_sponge((0.12, 0.08, 0.03), pitch=0.02)
    config = top_camera_config((0.0, 0.0, 0.0), 0.3, 160, 120)
    camera = RaycastCamera(mesh, PinholeCamera.from_config(config), num_envs=2)
    frame = camera.cast(np.stack([mesh.vertices, mesh.vertices + [0.01, 0.0, 0.0]]))
    hit = frame.hit.view(2, 120, 160)
    np.testing.assert_array_equal(frame.scene_depth[hit], frame.depth[hit])
    np.testing.assert_allclose(frame.scene_depth[~hit], 0.3, atol=1.001e-3)  # the table plane z = 0, 0.3 m below
    options = DepthNoiseOptions(scale=2.0)
    rngs = [depth_noise_rng(5, 0), depth_noise_rng(6, 0)]
    noised = camera.add_noise(frame, options, rngs)
    again = camera.add_noise(frame, options, [depth_noise_rng(5, 0), depth_noise_rng(6, 0)])
    for name in ("depth", "points", "hit", "scene_depth"):
        assert torch.equal(getattr(noised, name), getattr(again, name))
    assert (noised.hit <= frame.hit).all() and noised.hit.sum() < frame.hit.sum()
    assert not torch.equal(noised.points[noised.hit], frame.points[noised.hit])
    origin = torch.as_tensor(camera.camera.cam2world[:3, 3], dtype=torch.float32)
    before, after = frame.points[noised.hit] - origin, noised.points[noised.hit] - origin
    np.testing.assert_allclose(torch.linalg.cross(before, after) / before.norm(dim=1)[:, None] ** 2, 0, atol=1e-5)
    kept = noised.scene_depth > 0
    assert (noised.scene_depth - frame.scene_depth)[kept].abs().max() > 0.01  # edge pixels flown (3 cm edges)
    assert (noised.points[~noised.hit] == 0).all() and (noised.depth[~hit] == 0).all()


def test_the_batched_env_noises_its_ray_cast_clouds_only_when_chosen():
    options = dict(obs_mode="pointcloud", mesh_pitch=0.02, camera_width=160, camera_height=120)
    clean = BatchedSpongeEnv("DOM-SlitOpen-v1", num_envs=2, **options)
    noise = BatchedSpongeEnv("DOM-SlitOpen-v1", num_envs=2, depth_noise={"scale": 1.0}, **options)
    obs, _ = clean.reset(seed=[3, 4])
    noisy_obs, _ = noise.reset(seed=[3, 4])
    cast = clean.camera.cast(clean.sim.positions_warp, observed_occluders(clean))
    assert torch.equal(obs["points"], cast.points) and torch.equal(obs["hit"], cast.hit)  # off: the plain cast
    assert torch.equal(noisy_obs["state"], obs["state"])  # the noise changes only the camera
    assert noisy_obs["hit"].sum() < obs["hit"].sum()
    assert not torch.equal(noisy_obs["points"], obs["points"])
    again, _ = noise.reset(seed=[3, 4])
    assert torch.equal(again["points"], noisy_obs["points"]) and torch.equal(again["hit"], noisy_obs["hit"])
    stepped, *_ = noise.step(torch.zeros(2, 12))  # the sponge still, the noise another frame's
    assert not torch.equal(stepped["points"], noisy_obs["points"])


def observed_occluders(env):
    from dom_tasks.batched.camera import task_occluders

    poses = env.arms.tcp_poses().cpu()
    return task_occluders(env.task_spec, env.geometry, poses, env.arms.q.cpu())


def test_the_maniskill_env_noises_its_rendered_clouds_and_targets_only_when_chosen():
    options = dict(obs_mode="pointcloud", sim_backend="physx_cpu", render_backend="sapien_cpu", mesh_pitch=0.02,
                   camera_width=160, camera_height=120)
    env = gym.make("DOM-SlitOpen-v1", depth_noise={"scale": 1.0}, **options)
    try:
        task = env.unwrapped
        obs, info = env.reset(seed=2)
        cloud, pixels = task.sponge_cloud(obs), task.sponge_pixels(obs)
        rendered = capture_object_cloud(task.scene.sensors[CAMERA_UID], task.sponge_render.segmentation_id)
        assert len(cloud) < len(rendered.points) and set(pixels) < set(rendered.pixels)  # holes
        at = np.searchsorted(rendered.pixels, pixels)
        offsets = cloud - rendered.points[at]
        assert 0 < np.abs(offsets).max() and np.median(np.linalg.norm(offsets, axis=1)) < 0.003
        eye = task.scene.sensors[CAMERA_UID].get_params()["cam2world_gl"][0, :3, 3].numpy()
        rays = np.cross(cloud - eye, rendered.points[at] - eye) / np.linalg.norm(cloud - eye, axis=1)[:, None] ** 2
        assert np.abs(rays).max() < 1e-5  # moved along their rays
        target = info["target_clouds"][0]
        again, info_again = env.reset(seed=2)
        np.testing.assert_array_equal(task.sponge_cloud(again), cloud)
        np.testing.assert_array_equal(info_again["target_clouds"][0], target)
        other, _ = env.reset(seed=3)
        assert not np.array_equal(task.sponge_pixels(other), pixels)
    finally:
        env.close()
    env = gym.make("DOM-SlitOpen-v1", **options)
    try:
        task = env.unwrapped
        obs, info = env.reset(seed=2)
        rendered = capture_object_cloud(task.scene.sensors[CAMERA_UID], task.sponge_render.segmentation_id)
        np.testing.assert_array_equal(task.sponge_cloud(obs), rendered.points)  # off: the camera's own cloud
        np.testing.assert_array_equal(task.sponge_pixels(obs), rendered.pixels)
        clean_target = info["target_clouds"][0]  # the same target (the noise draws from a stream of its own) ...
        assert len(target) < len(clean_target)  # ... noised in the noisy env
        assert np.abs(target.mean(axis=0) - clean_target.mean(axis=0)).max() < 0.002
    finally:
        env.close()


def test_the_config_group_turns_it_on_at_a_level():
    from dom_experiments.config import compose_experiment

    assert "depth_noise" not in compose_experiment([])["task"]["env_kwargs"]
    assert "depth_noise" not in compose_experiment(["depth_noise=none"])["task"]["env_kwargs"]
    chosen = compose_experiment(["depth_noise=d435", "task.env_kwargs.depth_noise.scale=0.5"])["task"]["env_kwargs"]
    assert SpongeTaskOptions.from_keywords({"depth_noise": chosen["depth_noise"]}).depth_noise == \
        DepthNoiseOptions(scale=0.5)
