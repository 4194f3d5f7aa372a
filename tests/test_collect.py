"""Data collection (dom_tasks/collection): a tiny Task A collection, checked against the env and the FEM mesh."""

import json
import re

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial import cKDTree

import dom_tasks.envs  # noqa: F401  (registers the tasks)
from control_plugins.gdoom.motion_data import MotionSequences
from dom_experiments.collection import (
    CollectionConfig,
    RandomWaypoints,
    SetSpec,
    SmoothSinusoids,
    collect,
    datasets,
)
from dom_experiments.collection.episodes import record_episode
from dom_experiments.loop.clouds import (
    clean_cloud,
    inlier_mask,
    pixel_rankings,
    prepare_cloud,
    ranked_pixel_clouds,
    resampled_clouds,
    voxel_thin,
)
from dom_tasks.common.plain import plain
from perception.common.dataset import CloudDataset, file_hash

TASK = "DOM-SlitOpen-v1"
CAMERA = dict(obs_mode="pointcloud", sim_backend="physx_cpu", render_backend="sapien_cpu")
REACH = 0.15
SPEED = 0.03
TINY = CollectionConfig(
    env_id=TASK, env_kwargs=CAMERA, num_points=256, seed=3, subsets=2,
    sets=(SetSpec("train", episodes=2, steps=3, motion={"kind": "waypoints", "reach": REACH, "max_hold": 3}),
          SetSpec("eval", episodes=1, steps=5, motion={"kind": "smooth"}, sequences=True)),
)


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    out = tmp_path_factory.mktemp("collect")
    report = collect(TINY, out, progress=False)
    assert {name: r["status"] for name, r in report.items()} == {"train": "complete", "eval": "complete"}
    return out


@pytest.fixture(scope="module")
def task():
    env = gym.make(TASK, target_scale=0.0, **CAMERA)
    yield env
    env.close()


def test_datasets_load_in_the_perception_format_with_their_config(collected, task):
    mesh = task.unwrapped.mesh
    train, evaluation = CloudDataset.load(collected / "train.npz"), CloudDataset.load(collected / "eval.npz")
    assert train.clouds.shape == (6, 256, 3) and evaluation.clouds.shape == (5, 256, 3)
    assert train.material_points.shape == (6, mesh.num_nodes, 3)
    assert train.sequence is None
    np.testing.assert_array_equal(train.episodes(), [0, 0, 0, 1, 1, 1])  # from the layout: episode after episode
    assert train.subsets.shape == (6, 2, 256, 3) and evaluation.subsets.shape == (5, 2, 256, 3)
    assert all(not np.array_equal(np.sort(a, axis=0), np.sort(b, axis=0))  # three different samplings a frame
               for cloud, (one, two) in zip(train.clouds, train.subsets, strict=True)
               for a, b in ((cloud, one), (cloud, two), (one, two)))
    np.testing.assert_array_equal(evaluation.sequence, np.zeros(5))
    np.testing.assert_array_equal(evaluation.episodes(), evaluation.sequence)
    with pytest.raises(ValueError, match="no collection layout"):
        CloudDataset(clouds=train.clouds, material_points=train.material_points).episodes()
    assert [s.indices(5) for s in evaluation.sequences()] == [(0, 5, 1)]
    np.testing.assert_array_equal(evaluation.rest_material_points, mesh.vertices)
    assert evaluation.config["generating_config"]["set"]["motion"] == {"kind": "smooth"}
    assert evaluation.config["generating_config"]["env_kwargs"]["target_scale"] == 0.0
    assert len(file_hash(collected / "train.npz")) == 64
    assert not list(collected.glob("*.partial"))


def surface_samples(positions: np.ndarray, triangles: np.ndarray, divisions: int = 8) -> np.ndarray:
    """Points on every triangle of the surface (barycentric grid, ``divisions`` per edge), m."""
    steps = [(i, j) for i in range(divisions + 1) for j in range(divisions + 1 - i)]
    weights = np.array([(i, j, divisions - i - j) for i, j in steps], dtype=np.float64) / divisions
    corners = positions[triangles]  # (F, 3 corners, 3)
    return np.einsum("wc,fcx->fwx", weights, corners).reshape(-1, 3)


def test_every_cloud_point_lies_on_the_deformed_fem_surface(collected, task):
    """Each point is within 2.5 mm of the FEM surface of its own frame (camera depth is quantised to 1 mm;
    the triangle sampling adds < 1 mm), and the sampled points spread over the whole top of the sponge."""
    mesh = task.unwrapped.mesh
    for name in ("train", "eval"):
        data = CloudDataset.load(collected / f"{name}.npz")
        for samplings, nodes in zip(np.concatenate([data.clouds[:, None], data.subsets], 1), data.material_points,
                                    strict=True):
            surface = cKDTree(surface_samples(nodes, mesh.surface))
            for cloud in samplings:
                assert surface.query(cloud)[0].max() < 2.5e-3
                top = nodes[mesh.surface_node_ids]
                extent = np.ptp(cloud[:, :2], axis=0) / np.ptp(top[:, :2], axis=0)
                assert extent.min() > 0.9


def test_material_points_q_and_features_match_a_replay_on_the_env(collected, task):
    """Replaying the recorded commands on a fresh env reproduces the recorded ground truth."""
    data = CloudDataset.load(collected / "train.npz")
    motions = MotionSequences.load(collected / "train_motions.npz")
    ids, roi = np.array(data.config["material_point_ids"]), np.array(data.config["roi"])
    np.testing.assert_array_equal(ids, task.unwrapped.material_ids)
    for episode in range(motions.num_episodes):
        _, info = task.reset(seed=episode)
        np.testing.assert_allclose(motions.q[episode, 0], info["q"][0].numpy(), atol=1e-6)
        for step, q_dot in enumerate(motions.q_dot[episode]):
            _, _, _, _, info = task.step(q_dot)
            frame = 3 * episode + step
            np.testing.assert_allclose(data.material_points[frame, ids], info["material_points"][0].numpy(), atol=1e-5)
            np.testing.assert_allclose(motions.q[episode, step + 1], info["q"][0].numpy(), atol=1e-5)
            np.testing.assert_allclose(motions.p[episode, step + 1], info["features"][0].numpy(), atol=1e-5)
            np.testing.assert_allclose(motions.p[episode, step + 1], data.material_points[frame, ids[roi]].ravel(),
                                       atol=1e-6)
            assert int(info["clipped_actions"][0]) == 0


def test_motion_data_loads_and_stays_within_the_speed_limit_near_the_start(collected):
    motions = MotionSequences.load(collected / "train_motions.npz")
    assert motions.q.shape == (2, 4, 12) and motions.q_dot.shape == (2, 3, 12) and motions.p.shape == (2, 4, 18)
    assert motions.dt == pytest.approx(0.1)
    assert np.abs(motions.q_dot).max() <= SPEED + 1e-9
    assert np.abs(motions.q - motions.q[:, :1]).max() <= REACH
    executed = np.diff(motions.q, axis=1) / motions.dt  # the arms follow the commands
    np.testing.assert_allclose(executed, motions.q_dot, atol=0.2 * SPEED)
    meta = json.loads((collected / "train_motions.json").read_text())
    assert meta["fem_restarts"] == 0 and meta["generating_config"]["set"]["name"] == "train"


def test_an_interrupted_collection_resumes_to_the_same_files_and_removes_only_its_own(collected, tmp_path):
    """Resumed after one episode, the collection gives the uninterrupted one's files. On the way: ``eval.partial``
    holds no episode but the config of a run that failed before its first (``num_points=0`` once got that far):
    it does not block, its config is rewritten; ``train.partial`` holds a file of the user's: after the merge it
    stays, and the folder with it, and the report says so; dom's own files there are gone."""
    failed = {**plain(TINY.generating_config(TINY.sets[1])), "num_points": 0}
    (tmp_path / "eval.partial").mkdir()
    (tmp_path / "eval.partial" / "config.json").write_text(json.dumps(failed))
    (tmp_path / "train.partial").mkdir()
    (tmp_path / "train.partial" / "notes.txt").write_text("mine")
    first = collect(TINY, tmp_path, episode_budget=1, progress=False)
    assert first["train"]["status"] == "partial" and first["train"]["episodes_done"] == 1
    assert first["eval"]["status"] == "partial" and first["eval"]["episodes_done"] == 0
    assert first["eval"]["notes"] == [f"{tmp_path / 'eval.partial'} held no episode, of another config "
                                      "(num_points: 0 there, 256 here): its config.json was rewritten"]
    assert json.loads((tmp_path / "eval.partial" / "config.json").read_text())["num_points"] == 256
    assert not (tmp_path / "train.npz").exists() and len(list((tmp_path / "train.partial").glob("episode_*"))) == 1
    second = collect(TINY, tmp_path, progress=False)
    assert second["train"]["new_episodes"] == 1 and second["eval"]["new_episodes"] == 1
    assert not (tmp_path / "eval.partial").exists() and second["eval"]["notes"] == []
    assert sorted(path.name for path in (tmp_path / "train.partial").iterdir()) == ["notes.txt"]
    assert (tmp_path / "train.partial" / "notes.txt").read_text() == "mine"
    assert second["train"]["notes"] == [f"{tmp_path / 'train.partial'} kept: it holds ['notes.txt'], not dom's "
                                        "(dom's config.json and episodes there were removed)"]
    for name in ("train.npz", "eval.npz", "train_motions.npz", "eval_motions.npz"):
        with np.load(collected / name) as expected, np.load(tmp_path / name) as resumed:
            assert sorted(expected.files) == sorted(resumed.files)
            for key in expected.files:
                np.testing.assert_array_equal(resumed[key], expected[key], err_msg=f"{name}:{key}")


def test_a_finished_dataset_is_skipped_and_never_overwritten(collected):
    before = file_hash(collected / "train.npz")
    assert {r["status"] for r in collect(TINY, collected, progress=False).values()} == {"existing"}
    other = CollectionConfig(env_id=TASK, env_kwargs=CAMERA, num_points=256, seed=4, sets=TINY.sets)
    with pytest.raises(FileExistsError, match="never overwritten"):
        collect(other, collected, progress=False)
    assert file_hash(collected / "train.npz") == before


@pytest.fixture
def no_env(monkeypatch):
    """``gym.make`` in the collection raises: what a test does must not build an env."""
    def make(*args, **kwargs):
        raise AssertionError("an env was built")
    monkeypatch.setattr(datasets.gym, "make", make)


def test_a_partial_set_of_another_config_is_refused_before_the_env_is_built(tmp_path, no_env):
    other = {**plain(TINY.generating_config(TINY.sets[0])), "num_points": 512}
    partial = tmp_path / "train.partial"
    partial.mkdir()
    (partial / "config.json").write_text(json.dumps(other))
    (partial / "episode_00000.npz").write_bytes(b"an episode")
    refused = re.escape(str(partial)) + (r" holds 1 episode\(s\) of another config \(num_points: 512 there, 256 "
                                         r"here\): rerun with that config to finish it, or collect into another "
                                         r"directory")
    with pytest.raises(ValueError, match=refused):
        collect(TINY, tmp_path, progress=False)
    assert sorted(path.name for path in tmp_path.rglob("*")) == ["config.json", "episode_00000.npz", "train.partial"]
    assert json.loads((partial / "config.json").read_text()) == other


GOOD_SET = dict(name="train", episodes=1, steps=1, motion={"kind": "smooth"})


@pytest.mark.parametrize("changes, match", [
    (dict(num_points=0), r"num_points must be a positive integer, got 0"),
    (dict(num_points=2.5), r"num_points must be a positive integer, got 2.5"),
    (dict(voxel=0.0), r"voxel must be a positive finite number \(m\), got 0.0"),
    (dict(voxel=float("nan")), r"voxel must be a positive finite number \(m\), got nan"),
    (dict(radius=-0.005), r"radius must be a positive finite number \(m\), got -0.005"),
    (dict(min_neighbours=0), r"min_neighbours must be a positive integer, got 0"),
    (dict(subsets=-1), r"subsets must be an integer >= 0, got -1"),
    (dict(sampling="voxels"), r"sampling must be one of \('farthest_point', 'fixed_pixels'\), got 'voxels'"),
    (dict(max_restarts=-1), r"max_restarts must be an integer >= 0, got -1"),
    (dict(seed=-1), r"seed must be an integer >= 0, got -1"),
    (dict(seed=True), r"seed must be an integer >= 0, got True"),
    (dict(env_id="DOM-Nothing-v1"), r"env_id must be one of \[.*'DOM-SlitOpen-v1'.*\], got 'DOM-Nothing-v1'"),
    (dict(env_kwargs={"joint_speed_clip": "fast"}), r"joint_speed_clip must be a finite number, got 'fast'"),
    (dict(env_kwargs={"speed": 1.0}), r"env_kwargs: unknown option\(s\) \['speed'\]"),
    (dict(sets=()), r"sets must be a non-empty tuple of SetSpec, got \(\)"),
    (dict(sets=(SetSpec(**GOOD_SET), SetSpec(**GOOD_SET))), r"sets: the name 'train' is used twice"),
    (dict(set={"episodes": 0}), r"set 'train': episodes must be a positive integer, got 0"),
    (dict(set={"steps": 1.5}), r"set 'train': steps must be a positive integer, got 1.5"),
    (dict(set={"sequences": "yes"}), r"set 'train': sequences must be true or false, got 'yes'"),
    (dict(set={"name": "../train"}), r"set '../train': name must be a plain name .*, got '../train'"),
    (dict(set={"motion": {"kind": "jerk"}}), r"set 'train': motion: kind must be one of \['smooth', 'waypoints'\], "
                                             r"got 'jerk'"),
    (dict(set={"motion": {"kind": "smooth", "hz": 1}}), r"set 'train': motion: unknown option\(s\) \['hz'\] of "
                                                        r"kind 'smooth'; its options: \['components', 'max_hz', "
                                                        r"'min_hz'\]"),
    (dict(set={"motion": {"kind": "waypoints", "reach": -0.1}}), r"set 'train': motion: reach must be a positive "
                                                                 r"finite number \(rad\), got -0.1"),
    (dict(set={"motion": {"kind": "waypoints", "max_hold": 1}}), r"motion: max_hold must be an integer >= 2, got 1"),
    (dict(set={"motion": {"kind": "waypoints", "time_constant": 0}}), r"motion: time_constant must be a positive "
                                                                      r"finite number \(s\), got 0"),
    (dict(set={"motion": {"kind": "smooth", "components": 0}}), r"motion: components must be a positive integer, "
                                                                r"got 0"),
    (dict(set={"motion": {"kind": "smooth", "min_hz": 0.2}}), r"motion: max_hz must be a finite number >= min_hz "
                                                              r"\(0.2 Hz\), got 0.15"),
    (dict(set={"motion": {"kind": "smooth", "min_hz": 0.0}}), r"motion: min_hz must be a positive finite number "
                                                              r"\(Hz\), got 0.0"),
    (dict(episode_budget=0), r"episode_budget must be a positive integer or None \(all\), got 0"),
])
def test_bad_collection_options_are_refused_before_an_env_is_built_or_a_file_written(tmp_path, no_env, changes,
                                                                                      match):
    """Each option of ``tools/collect.py``, refused naming its key, its value and what is allowed, before the env is
    built and before anything is written (``num_points=0`` was refused by the first cloud, after both: its
    ``train.partial/`` then blocked the corrected rerun)."""
    changes = dict(changes)
    budget = changes.pop("episode_budget", None)
    spec = {**GOOD_SET, **changes.pop("set", {})}
    out = tmp_path / "out"
    with pytest.raises(ValueError, match=match):
        config = CollectionConfig(**{**dict(env_id=TASK, env_kwargs=CAMERA, sets=(SetSpec(**spec),)), **changes})
        collect(config, out, episode_budget=budget, progress=False)
    assert not out.exists()


class FailingFirstAttempt(gym.Wrapper):
    """Reports a non-converged FEM at the second step of the first episode attempt (a solver failure)."""

    def __init__(self, env):
        super().__init__(env)
        self.resets = 0

    def reset(self, **kwargs):
        self.resets += 1
        self.steps = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        if self.resets == 1 and self.steps == 2:
            info = {**info, "fem_converged": np.array([False])}
        return obs, reward, terminated, truncated, info


def test_an_episode_whose_fem_fails_is_restarted_and_counted(task):
    env = FailingFirstAttempt(task)
    progress = []
    record = record_episode(env, {"kind": "smooth"}, steps=3, seed=(0, 1), cloud_options={"num_points": 64},
                            on_step=progress.append)
    assert record.restarts == 1 and env.resets == 2
    assert record.clouds.shape == (3, 64, 3) and record.q_dot.shape == (3, 12)
    assert progress == [1, -1, 1, 1, 1]  # one frame recorded, then withdrawn with the failed attempt


def test_extra_subsets_leave_the_motion_unchanged(task):
    """The subsets' random starts have a stream of their own: the same seed gives the same episode with or
    without them."""
    options = {"num_points": 64}
    plain_record = record_episode(task, {"kind": "smooth"}, steps=2, seed=(0, 4), cloud_options=options)
    with_subsets = record_episode(task, {"kind": "smooth"}, steps=2, seed=(0, 4), cloud_options=options, subsets=3)
    assert plain_record.subsets.shape == (2, 0, 64, 3) and with_subsets.subsets.shape == (2, 3, 64, 3)
    for name in ("q", "q_dot", "p", "clouds", "nodes"):
        np.testing.assert_array_equal(getattr(plain_record, name), getattr(with_subsets, name))


def test_fixed_pixel_inputs_are_the_ranked_pixels_of_the_camera_cloud_and_leave_the_motion_unchanged(task):
    """``sampling="fixed_pixels"``: the frame's inputs are the first 1 + K fixed rankings' points of the camera
    cloud, as the loop's reader makes them; the episode's motion is that of farthest points."""
    options = {"num_points": 64}
    farthest = record_episode(task, {"kind": "smooth"}, steps=2, seed=(0, 4), cloud_options=options, subsets=2)
    fixed = record_episode(task, {"kind": "smooth"}, steps=2, seed=(0, 4), cloud_options=options, subsets=2,
                           sampling="fixed_pixels")
    for name in ("q", "q_dot", "p", "nodes"):
        np.testing.assert_array_equal(getattr(farthest, name), getattr(fixed, name))
    env = task.unwrapped
    obs = env.get_obs()  # the last step's scene, rendered again
    rankings = pixel_rankings(3, env.task_options.camera_pixels)
    expected = ranked_pixel_clouds(env.sponge_cloud(obs), env.sponge_pixels(obs), 64, rankings)
    np.testing.assert_array_equal(np.concatenate([fixed.clouds[-1:], fixed.subsets[-1]]), expected)
    assert not np.array_equal(fixed.clouds[-1], farthest.clouds[-1])
    with pytest.raises(ValueError, match="sampling must be one of"):
        record_episode(task, {"kind": "smooth"}, steps=1, seed=(0, 4), cloud_options=options, sampling="voxels")
    with pytest.raises(ValueError, match="sampling must be one of"):
        CollectionConfig(env_id=TASK, sets=TINY.sets, sampling="voxels")


def test_prepare_cloud_drops_isolated_points_and_keeps_a_spread_subset():
    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(np.arange(0, 0.1, 0.001), np.arange(0, 0.05, 0.001), [0.1]), -1).reshape(-1, 3)
    outliers = np.array([[0.05, 0.025, 0.3], [0.5, 0.5, 0.1], [-0.2, 0.0, 0.0]])
    cloud = rng.permutation(np.vstack([grid, outliers])).astype(np.float32)
    assert inlier_mask(cloud).sum() == len(grid)
    thinned = voxel_thin(cloud, 0.002)
    assert len(np.unique(np.floor(thinned / 0.002), axis=0)) == len(thinned)
    assert len(thinned) >= 50 * 25
    sample = prepare_cloud(cloud, 200)
    assert sample.shape == (200, 3) and sample.dtype == np.float32
    assert len(np.unique(sample, axis=0)) == 200
    assert cKDTree(sample).query(outliers)[0].min() > 0.1  # no outlier kept
    assert cKDTree(grid).query(sample)[0].max() < 1e-6  # only camera points, none invented
    assert cKDTree(sample).query(grid)[0].max() < 0.006  # 200 points cover the 10 x 5 cm patch
    with pytest.raises(ValueError, match="fewer than"):
        prepare_cloud(cloud, 5000)
    with pytest.raises(ValueError, match="finite"):
        prepare_cloud(np.full((10, 3), np.nan), 5)


def test_resampled_clouds_are_distinct_evenly_spread_subsets_of_the_cleaned_cloud():
    rng = np.random.default_rng(1)
    cloud = np.vstack([rng.uniform([0, 0, 0], [0.1, 0.05, 0.01], (6000, 3)), [[0.5, 0.5, 0.5]]]).astype(np.float32)
    cleaned = clean_cloud(cloud, 300)
    subsets = resampled_clouds(cloud, 300, 4, np.random.default_rng(2))
    assert subsets.shape == (4, 300, 3) and subsets.dtype == np.float32
    assert cKDTree(cleaned).query(subsets.reshape(-1, 3))[0].max() == 0  # only cleaned points, outlier gone
    assert all(len(np.unique(s, axis=0)) == 300 for s in subsets)  # without replacement
    assert not np.array_equal(np.sort(subsets[0], axis=0), np.sort(subsets[1], axis=0))
    # each covers the sponge as evenly as the training clouds' farthest-point subset does; a random one does not
    coverage = [cKDTree(points).query(cleaned)[0].max() for points in subsets]
    fps_coverage = cKDTree(prepare_cloud(cloud, 300)).query(cleaned)[0].max()
    random_coverage = cKDTree(cleaned[rng.choice(len(cleaned), 300, replace=False)]).query(cleaned)[0].max()
    assert max(coverage) < 1.2 * fps_coverage < 0.8 * random_coverage
    with pytest.raises(ValueError, match="count"):
        resampled_clouds(cloud, 300, 0, rng)
    with pytest.raises(ValueError, match="fewer than"):
        resampled_clouds(cloud, 10_000, 2, rng)


def test_random_waypoints_stay_in_the_box_within_the_speed_limit():
    q0 = np.linspace(-1, 1, 12)
    motion = RandomWaypoints(np.random.default_rng(0), q0, dt=0.1, speed=SPEED, reach=0.05)
    q, qs = q0.copy(), []
    for step in range(2000):
        q_dot = motion(step, q)
        assert np.abs(q_dot).max() <= SPEED
        q = q + 0.1 * q_dot
        qs.append(q)
    offset = np.abs(np.array(qs) - q0)
    assert offset.max() <= 0.05
    assert (offset.max(axis=0) > 0.04).all()  # and it explores the box in every joint


def test_smooth_sinusoids_are_low_frequency_within_the_speed_limit():
    motion = SmoothSinusoids(np.random.default_rng(0), np.zeros(12), dt=0.1, speed=SPEED, min_hz=0.03, max_hz=0.15)
    commands = np.array([motion(step, None) for step in range(2000)])  # 200 s
    assert np.abs(commands).max() <= SPEED + 1e-12
    spectrum = np.abs(np.fft.rfft(commands, axis=0)) ** 2
    frequency = np.fft.rfftfreq(len(commands), d=0.1)
    assert spectrum[frequency <= 0.2].sum() / spectrum.sum() > 0.99
    assert np.abs(np.diff(commands, axis=0)).max() <= 2 * np.pi * 0.15 * SPEED * 0.1  # |q_ddot| dt bound
