"""The three sponge tasks: env checkers, a scripted Task A episode, targets, bad input, reproducibility."""

import dataclasses
import functools
import re

import gymnasium as gym
import mani_skill.envs.sapien_env as mani_skill_sapien_env
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import dom_tasks.envs  # noqa: F401  (registers the tasks)
from dom_tasks.agents import FlatDualArmAction
from dom_tasks.scene.aruco import detect_marker
from dom_tasks.scene.camera import CAMERA_UID, capture_object_cloud
from dom_tasks.tasks.letter_shape import LetterShapeEnv
from dom_tasks.tasks.options import STAGE_SWITCHES, SpongeTaskOptions
from dom_tasks.tasks.slit_open import MARKER_ID, SlitOpenEnv
from dom_tasks.tasks.sponge_env import SpongeTaskEnv
from dom_tasks.tasks.square_grab import SquareGrabEnv

STATE = dict(obs_mode="state", sim_backend="physx_cpu", render_backend="none")
CAMERA = dict(obs_mode="pointcloud", sim_backend="physx_cpu", render_backend="sapien_cpu")


@pytest.mark.parametrize("task", [SlitOpenEnv, SquareGrabEnv, LetterShapeEnv])
def test_env_checkers_pass_with_state_obs_and_flat_actions(task):
    env = FlatDualArmAction(CPUGymWrapper(task(**STATE)))
    try:
        assert env.action_space.shape == (12,)
        np.testing.assert_allclose(env.action_space.high, 0.03)
        check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=False)
    finally:
        env.close()


def slit_gap(env) -> float:
    """Opening of Task A's slit at its mouth (top face), m: x distance between the two cut faces' nodes."""
    rest = env.mesh.vertices
    lo, hi = env.mesh.bounds()
    x_slit = env.rest_to_world(np.zeros(3))[0]
    mouth = np.flatnonzero((np.abs(rest[:, 0] - x_slit) < 1e-5) & (np.abs(rest[:, 1] - lo[1]) < 1e-5)
                           & (np.abs(rest[:, 2] - hi[2]) < 1e-5))
    assert len(mouth) == 2, "the slit's mouth has one duplicated node pair on the top face"
    positions = env.sponge_sim.positions[0, mouth]
    return float(abs(positions[0, 0] - positions[1, 0]))


def fresh_sponge_cloud(task) -> np.ndarray:
    """The sponge's points of a camera render made now, bypassing the env's capture cache."""
    return capture_object_cloud(task.scene.sensors[CAMERA_UID], task.sponge_render.segmentation_id).points


def test_scripted_arms_moving_apart_open_the_slit_and_reveal_the_marker():
    env = gym.make("DOM-SlitOpen-v1", render_mode="rgb_array", **CAMERA)
    try:
        obs, info = env.reset(seed=0)
        task = env.unwrapped
        start_cloud = task.sponge_cloud(obs)
        captures = []  # the elapsed step of every camera render from here on
        camera = task.scene.sensors[CAMERA_UID]
        camera_capture = camera.capture
        camera.capture = lambda: (captures.append(int(task.elapsed_steps.item())), camera_capture())[1]
        assert not task.task_success(True), "the marker must be hidden under the closed sponge"
        assert captures == [], "the marker check looks at the reset's render"
        assert detect_marker(task.targets[0]["rgb"], MARKER_ID), "the target's camera frame shows the marker"
        q0, q_target = info["q"][0].numpy(), task.targets[0]["qpos"]
        duration = np.abs(q_target - q0).max() / 0.03  # s, straight joint-space line at the speed limit
        steps = int(np.ceil(duration / task.control_timestep))
        q_dot = (q_target - q0) / (steps * task.control_timestep)
        gaps, marker_checks = [slit_gap(task)], []
        for _ in range(steps + 5):
            obs, reward, terminated, truncated, info = env.step(q_dot if len(gaps) <= steps else np.zeros(12))
            gaps.append(slit_gap(task))
            marker_checks += [int(task.elapsed_steps.item())] * bool(info["stage_success"].item())
        assert gaps[-1] > gaps[0] + 0.03
        assert np.all(np.diff(gaps[: steps + 1]) > -1e-4), "the gap grows monotonically while the arms pull"
        assert info["error_norm"].item() < task.task_spec.success_threshold
        assert task.task_success(True), "ArUco marker not detected in the camera image with the slit open"
        assert bool(info["success"].item())
        # a render for each step's observation, and one before it where the step's evaluation looked for the
        # marker; the check after the step reads the observation's render, which shows the scene as it is
        assert marker_checks and captures == sorted(list(range(1, steps + 6)) + marker_checks)
        end_cloud = task.sponge_cloud(obs)
        np.testing.assert_allclose(end_cloud, fresh_sponge_cloud(task), atol=1e-6)
        renders = len(captures)
        env.render()  # the overview frame updates the render state: the next look takes a new picture
        assert task.task_success(True) and len(captures) == renders + 1
        assert end_cloud[:, 0].max() - end_cloud[:, 0].min() > start_cloud[:, 0].max() - start_cloud[:, 0].min()
        assert info["clipped_actions"].item() == 0
    finally:
        env.close()


def test_targets_are_reachable_equilibria_and_reported_at_reset():
    env = gym.make("DOM-SquareGrab-v1", **CAMERA)
    try:
        obs, info = env.reset(seed=3)
        task = env.unwrapped
        assert [t["name"] for t in task.targets] == ["open", "grab"]
        assert len(info["target_clouds"]) == 2
        assert all(cloud.shape[1] == 3 and len(cloud) > 1000 for cloud in info["target_clouds"])
        for stage, target in enumerate(task.targets):
            np.testing.assert_allclose(info["target_material_points"][0, stage].numpy(), target["material_points"])
        assert info["stage"].item() == 0 and info["features"].shape == (1, 18)
        for target in task.targets:  # IK really reaches the sampled TCP poses
            for index, ik in enumerate(task._iks):
                reached = ik.tcp_pose(target["qpos"][6 * index: 6 * index + 6])
                np.testing.assert_allclose(reached.p, target["tcp_poses"][index, :3], atol=1e-4)
        grab = task.targets[1]["material_points"]
        assert grab[:, 2].min() > -1e-3, "the sponge stays above the table at the grab target"
    finally:
        env.close()


def test_same_seed_gives_the_same_targets_and_observations():
    runs = []
    for _ in range(2):
        env = gym.make("DOM-LetterShape-v1", **STATE)
        obs, info = env.reset(seed=11)
        obs2, *_ = env.step(np.full(12, 0.01))
        runs.append((info["target_material_points"].numpy(), obs.numpy(), obs2.numpy()))
        env.close()
    for first, second in zip(*runs, strict=True):
        np.testing.assert_array_equal(first, second)
    env = gym.make("DOM-LetterShape-v1", **STATE)
    _, other = env.reset(seed=12)
    env.close()
    assert not np.allclose(other["target_material_points"].numpy(), runs[0][0])


def test_bad_actions_and_options():
    env = gym.make("DOM-SlitOpen-v1", **STATE)
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match=r"non-finite \(NaN or inf\)"):
            env.step(np.r_[np.zeros(11), np.nan])
        with pytest.raises(ValueError, match=r"shape \(12,\) or \(1, 12\).*got an array of shape \(5,\)"):
            env.step(np.zeros(5))
        _, _, _, _, info = env.step(np.r_[np.full(3, 1.0), np.zeros(9)])
        assert info["clipped_actions"].item() == 3
        q = info["q"][0].numpy()
        _, _, _, _, info = env.step(torch.zeros(12))
        assert np.abs(info["q"][0].numpy() - q).max() < 0.03 * 0.1 + 1e-4  # the clip held: <= 0.03 rad/s
    finally:
        env.close()
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['stifness'\]; task options: .*youngs_modulus"):
        gym.make("DOM-SlitOpen-v1", stifness=3, **STATE)


@pytest.fixture
def no_heavy_work(monkeypatch):
    """ManiSkill's construction (scene, agents, the sponge) fails the test if it starts: refusals come first."""
    original = mani_skill_sapien_env.BaseEnv.__init__

    @functools.wraps(original)  # keeps the signature: the env lists ManiSkill's options from it
    def refuse(*args, **kwargs):
        raise AssertionError("BaseEnv.__init__ ran: the env should have refused before any heavy work")
    monkeypatch.setattr(mani_skill_sapien_env.BaseEnv, "__init__", refuse)


def test_more_than_one_env_is_refused_at_construction(no_heavy_work):
    with pytest.raises(ValueError, match=r"num_envs=2.*one sponge per process \(physx_cpu\).*batched env"):
        gym.make("DOM-SlitOpen-v1", num_envs=2, **STATE)
    with pytest.raises(ValueError, match="num_envs=4"):
        SquareGrabEnv(num_envs=4, obs_mode="state", sim_backend="physx_cuda", render_backend="none")


@pytest.mark.parametrize("option, value, allowed", [
    ("joint_speed_clip", -1, r"in \(0, 3.1416\] rad/s"),
    ("joint_speed_clip", "fast", "a finite number"),
    ("control_freq", 2.5, "a positive integer"),
    ("camera_width", 0, "a positive integer"),
    ("camera_height", True, "a positive integer"),
    ("fem_device", "gpu", r'"cpu", "cuda" or "cuda:N"'),
    ("youngs_modulus", -5.0, "positive and finite"),
    ("poisson_ratio", 0.5, r"in \[0, 0.5\)"),
    ("density", float("nan"), "a finite number"),
    ("target_scale", -0.5, ">= 0"),
    ("stage_switch", "nope", r"one of \('ground_truth', 'perceived'\)"),
    ("stage_switch", "external", "one of"),
    ("fem_max_substeps", 0, "a positive integer"),
    ("fem_max_substeps", 8.0, "a positive integer"),
    ("fem_time_budget_s", 0.0, r"a positive finite number of seconds, or None \(no budget\)"),
    ("fem_time_budget_s", float("inf"), "a positive finite number of seconds"),
    ("fem_time_budget_s", "1s", "a positive finite number of seconds"),
])
def test_a_bad_option_value_is_refused_naming_the_option_the_value_and_what_is_allowed(
        option, value, allowed, no_heavy_work):
    message = rf"{option} must .*{allowed}.*, got {re.escape(repr(value))}$"
    with pytest.raises(ValueError, match=message):
        SpongeTaskOptions(**{option: value})
    with pytest.raises(ValueError, match=message):
        gym.make("DOM-SquareGrab-v1", **{option: value}, **STATE)


def test_an_unknown_option_is_refused_with_the_valid_ones(no_heavy_work):
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['stifness'\]; task options: ") as err:
        gym.make("DOM-LetterShape-v1", stifness=3, **STATE)
    listed = err.value.args[0].split("task options: ")[1].split("; ManiSkill options")[0]
    assert listed == str(sorted(SpongeTaskOptions.names()))
    assert "obs_mode" in err.value.args[0].split("ManiSkill options: ")[1]


def test_task_options_are_typed_frozen_and_reach_the_env():
    defaults = SpongeTaskOptions()
    assert (defaults.joint_speed_clip, defaults.control_freq, defaults.stage_switch) == (0.03, 10, "ground_truth")
    assert (defaults.fem_max_substeps, defaults.fem_time_budget_s, defaults.fem_reset_time_budget_s) == (64, 1.0, 5.0)
    assert SpongeTaskOptions(fem_time_budget_s=None).fem_reset_time_budget_s is None
    assert SpongeTaskOptions(fem_time_budget_s=8).solver_settings().time_budget == 8.0
    assert STAGE_SWITCHES == ("ground_truth", "perceived")
    env = gym.make("DOM-SlitOpen-v1", joint_speed_clip=0.05, target_scale=0.5, stage_switch="perceived", **STATE)
    try:
        task = env.unwrapped
        options = task.task_options
        assert options == SpongeTaskOptions(joint_speed_clip=0.05, target_scale=0.5, stage_switch="perceived")
        with pytest.raises(dataclasses.FrozenInstanceError):
            options.joint_speed_clip = 1.0
        np.testing.assert_allclose(np.concatenate([s.high for s in env.action_space.spaces.values()]), 0.05)
        assert "SUPPORTED_ROBOTS" not in vars(task) and SpongeTaskEnv.SUPPORTED_ROBOTS == [("ur3", "ur3")]
        assert task.robot_uids == ("ur3", "ur3")
    finally:
        env.close()


@pytest.mark.parametrize("task", [SlitOpenEnv, SquareGrabEnv, LetterShapeEnv])
def test_each_task_class_has_maniskills_docstring_card(task):
    doc = task.__doc__
    headings = ("**Task Description:**", "**Randomizations:**", "**Success Conditions:**")
    assert all(heading in doc for heading in headings)
    assert [doc.index(heading) for heading in headings] == sorted(doc.index(heading) for heading in headings)
