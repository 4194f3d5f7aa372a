"""The env's state is the whole task (issue 22): ManiSkill's generic env checks (its ``tests/test_envs.py``:
seeded reset, seeded sequence over an episode boundary, NaN action, state round trip) on dom's three tasks,
with the sponge, the stage, the step counter and the targets in ``get_state`` / ``set_state``; a recorded
episode replays from its env states.

A restored state gives the saved observation and sponge bit for bit, and its next step does not depend on what
came before (bit for bit the same after any history, in any env of the task); it equals the original next step
to float32 round-off (:data:`ROUND_OFF`): PhysX keeps the arms' link velocities (float32) from its last step,
and setting joint positions and velocities recomputes them, one or two ulps apart (1e-9 rad/s here)."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import gymnasium as gym
import h5py
import numpy as np
import pytest
import torch
from mani_skill.trajectory import replay_trajectory
from mani_skill.trajectory import utils as trajectory_utils
from mani_skill.trajectory.dataset import load_h5_data
from mani_skill.utils.wrappers.record import RecordEpisode

import dom_tasks.envs  # noqa: F401  (registers the tasks)
from dom_tasks.agents import FlatDualArmAction
from dom_tasks.softbody import SoftBodySim, TablePlane, voxel_sponge
from dom_tasks.tasks.scripted import joint_line_action

TASKS = ("DOM-SlitOpen-v1", "DOM-SquareGrab-v1", "DOM-LetterShape-v1")
STATE = dict(obs_mode="state", sim_backend="physx_cpu", render_backend="none")
CAMERA = dict(obs_mode="pointcloud", sim_backend="physx_cpu", render_backend="sapien_cpu")
K, LATER = 2, 30  # steps before the saved state, steps after it before it is set back
ROUND_OFF = 1e-6  # rad, rad/s, m: a restored state's next step against the original one (float32 arms)


@pytest.fixture(scope="module", params=TASKS)
def env(request):
    env = gym.make(request.param, **STATE)
    yield env
    env.close()


def scripted(task) -> np.ndarray:
    """(12,) rad/s: the scripted policy (:func:`joint_line_action`) at gain 0.5 /s."""
    return joint_line_action(task, gain=0.5)


def sponge_positions(task) -> np.ndarray:
    """(N, 3) float64 node positions, m."""
    return task.sponge_sim.positions[0]


def assert_same_step(first: tuple, second: tuple, atol: float = 0.0) -> None:
    """Two ``env.step`` results (obs, reward, terminated, truncated, info) are equal (bit for bit by default;
    floats within ``atol``)."""
    for a, b in zip(first[:4], second[:4], strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=atol)
    for key in ("material_points", "features", "target_features", "stage", "error_norm", "q", "success"):
        torch.testing.assert_close(first[4][key], second[4][key], rtol=0, atol=atol)


# ---------------------------------------------------------------------------- ManiSkill's generic checks
def test_seeded_reset_is_reproducible(env):
    task = env.unwrapped
    obs, info = env.reset(seed=3)
    points = task.sponge_sim.positions
    obs_again, info_again = env.reset(seed=3)
    torch.testing.assert_close(obs, obs_again, rtol=0, atol=0)
    torch.testing.assert_close(info["target_material_points"], info_again["target_material_points"], rtol=0, atol=0)
    np.testing.assert_array_equal(task.sponge_sim.positions, points)


def test_seeded_sequence_reset_over_an_episode_boundary_is_reproducible(env):
    """As ManiSkill's test: a seeded episode, then an unseeded reset (seeded by the first), twice."""
    def sequence() -> list[torch.Tensor]:
        observations = [env.reset(seed=4)[0]]
        observations += [env.step(scripted(env.unwrapped))[0] for _ in range(2)]
        obs, info = env.reset()
        return [*observations, obs, info["target_material_points"]]

    for first, second in zip(sequence(), sequence(), strict=True):
        torch.testing.assert_close(first, second, rtol=0, atol=0)


def test_a_nan_action_is_a_value_error(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.full(12, np.nan))


# ---------------------------------------------------------------------------- state round trip
def test_get_state_is_the_flat_float64_state_dict_and_set_state_takes_it_back(env):
    task = env.unwrapped
    env.reset(seed=0)
    state_dict, flat = task.get_state_dict(), task.get_state()
    assert set(state_dict) >= {"articulations", "arm_drives", "sponge", "task", "targets"}
    assert flat.dtype == torch.float64 and flat.shape == (1, sum(leaf.shape[-1] for leaf in leaves(state_dict)))
    assert flat.shape[1] > 3 * task.sponge_sim.num_nodes  # the sponge is in it, not only the two arms (50)
    task.set_state(task.get_state())  # ManiSkill's own raised KeyError: 'actors'
    torch.testing.assert_close(task.get_state(), flat, rtol=0, atol=0)


def leaves(tree: dict):
    for value in tree.values():
        yield from leaves(value) if isinstance(value, dict) else (value,)


def test_a_state_set_back_after_more_steps_gives_the_same_observation_points_and_next_step(env):
    """State after K steps, LATER more steps, set it back: the same observation, material points (float64
    node positions), stage and step counter, exactly; the same next step for the same action (to round-off
    against the original, exactly after any other history)."""
    task = env.unwrapped
    env.reset(seed=0)
    for _ in range(K):
        env.step(scripted(task))
    saved, obs, points, stage = task.get_state(), task.get_obs(), sponge_positions(task), task.stage
    action = scripted(task)
    original_next = env.step(action)
    for _ in range(LATER - 1):
        env.step(scripted(task))
    assert int(task.elapsed_steps[0]) == K + LATER

    task.set_state(saved)
    torch.testing.assert_close(task.get_obs(), obs, rtol=0, atol=0)
    np.testing.assert_array_equal(sponge_positions(task), points)
    assert task.stage == stage and int(task.elapsed_steps[0]) == K
    restored_next = env.step(action)
    assert_same_step(restored_next, original_next, atol=ROUND_OFF)
    assert int(task.elapsed_steps[0]) == K + 1
    for _ in range(3):
        env.step(scripted(task))
    task.set_state(saved)
    assert_same_step(env.step(action), restored_next)


def test_set_state_on_an_env_reset_with_another_seed_gives_the_saved_episode_and_its_targets(env):
    task = env.unwrapped
    env.reset(seed=0)
    env.step(scripted(task))
    saved = task.get_state_dict()
    targets = [target["material_points"].copy() for target in task.targets]
    action = scripted(task)
    original_next = env.step(action)
    task.set_state_dict(saved)
    restored_next = env.step(action)

    env.reset(seed=1)
    assert not np.array_equal(task.targets[-1]["material_points"], targets[-1])
    task.set_state_dict(saved)
    for target, expected in zip(task.targets, targets, strict=True):
        np.testing.assert_array_equal(target["material_points"], expected)
    fresh_next = env.step(action)
    assert_same_step(fresh_next, restored_next)
    assert_same_step(fresh_next, original_next, atol=ROUND_OFF)


def test_set_state_on_another_seed_renders_the_saved_episodes_target_clouds():
    """The target clouds and RGB are observations of the targets, rendered again from the state's target
    joints and node positions when the targets change: equal to those of the saved episode's reset."""
    env = gym.make("DOM-SquareGrab-v1", **CAMERA)
    task = env.unwrapped
    try:
        obs, _ = env.reset(seed=0)
        saved = task.get_state_dict()
        views = [(target["cloud"].copy(), target["rgb"].copy()) for target in task.targets]
        env.reset(seed=1)
        task.set_state_dict(saved)
        for target, (cloud, rgb) in zip(task.targets, views, strict=True):
            np.testing.assert_array_equal(target["cloud"], cloud)
            np.testing.assert_array_equal(target["rgb"], rgb)
        info = task.get_info()
        for cloud, (expected, _) in zip(info["target_clouds"], views, strict=True):
            np.testing.assert_array_equal(cloud, expected)
        torch.testing.assert_close(task.get_obs()["pointcloud"]["xyzw"], obs["pointcloud"]["xyzw"], rtol=0, atol=0)
    finally:
        env.close()


def test_the_state_holds_the_stage_counters_and_a_failed_solve_ending_the_episode():
    env = gym.make("DOM-LetterShape-v1", **STATE)
    task = env.unwrapped
    try:
        env.reset(seed=0)
        env.step(np.full(12, 1.0))  # clipped: counted
        task.advance_stage()
        task.sponge_sim.solver.inject_failure()
        *_, info = env.step(scripted(task))
        assert bool(info["fail"][0])
        failed = task.get_state_dict()
        env.reset(seed=2)
        task.set_state_dict(failed)
        assert (task.stage, task.clipped_actions, int(task.elapsed_steps[0])) == (1, 12, 2)
        assert bool(task.evaluate()["fail"][0])
        with pytest.raises(RuntimeError, match="failed FEM solve at step 2"):
            env.step(np.zeros(12))
    finally:
        env.close()


# ---------------------------------------------------------------------------- the soft body's own state
def test_a_soft_body_state_dict_makes_the_next_solve_repeat_bit_for_bit_also_in_another_sim():
    """Positions, grasp poses, the kept factorisation's positions and the warm start: loaded (after
    other solves, or into a new sim of the same mesh and grasps), the next solve repeats exactly."""
    mesh = voxel_sponge((0.16, 0.06, 0.03), 0.01)
    identity = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])

    def new_sim() -> SoftBodySim:
        sim = SoftBodySim(mesh, obstacles=(TablePlane(mesh.vertices[:, 2].min() - 0.002),))
        sim.add_grasp(mesh.end_nodes(axis=0, side=-1, width=0.015), identity)
        sim.add_grasp(mesh.end_nodes(axis=0, side=+1, width=0.015), identity)
        return sim

    def poses(step: int) -> np.ndarray:
        target = np.stack([identity, identity])[None].copy()
        target[0, 1, :3] += 0.0015 * step * np.array([0.8, 0.0, 0.6])
        return target

    sim = new_sim()
    for step in range(1, 5):
        sim.solve(poses(step))
    saved = sim.state_dict()
    # both memories are in use, the warm start of the last four solves (its whole window)
    assert saved["fresh"][0, 0] == 0.0 and saved["warm_start"][0, 0] == 4.0
    sim.solve(poses(5))
    expected = sim.positions
    for step in range(6, 9):
        sim.solve(poses(step))
    for target in (sim, new_sim()):
        target.load_state_dict(saved)
        assert target.solve(poses(5)).all_converged
        np.testing.assert_array_equal(target.positions, expected)


# ---------------------------------------------------------------------------- recorded trajectories
RECORDED_STEPS = 6


class Recording(NamedTuple):
    """A scripted episode recorded by ``RecordEpisode``: ``path`` its .h5, ``points`` the material points
    (steps + 1, 32, 3) m seen while recording, ``states`` its env states per step, ``actions`` (steps, 12)."""

    path: Path
    points: np.ndarray
    states: list[dict]
    actions: np.ndarray


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Recording:
    folder = tmp_path_factory.mktemp("trajectory")
    env = RecordEpisode(FlatDualArmAction(gym.make("DOM-SlitOpen-v1", **STATE)), str(folder), save_trajectory=True,
                        save_video=False, trajectory_name="scripted")
    env.reset(seed=0)
    points = [env.unwrapped.material_points()]
    for _ in range(RECORDED_STEPS):
        *_, info = env.step(scripted(env.unwrapped))
        points.append(info["material_points"][0].numpy())
    env.close()  # flushes the trajectory
    path = folder / "scripted.h5"
    states, actions = read_trajectory(path)
    return Recording(path, np.array(points), states, actions)


def read_trajectory(path: Path) -> tuple[list[dict], np.ndarray]:
    """The env states (one dict per step, reset included) and actions of a .h5's first trajectory."""
    with h5py.File(path) as file:
        trajectory = file["traj_0"]
        return (trajectory_utils.dict_to_list_of_dicts(load_h5_data(trajectory["env_states"])),
                trajectory["actions"][:])


def test_recorded_env_states_hold_the_sponge_in_float64(recording):
    assert len(recording.states) == RECORDED_STEPS + 1 and len(recording.actions) == RECORDED_STEPS
    positions = recording.states[-1]["sponge"]["positions"]
    assert positions.dtype == np.float64 and positions.shape[-1] > 3 * 32


def test_a_recorded_episode_replays_from_its_env_states_and_from_its_actions_on_another_seed(recording):
    """On a fresh env reset with another seed, each recorded state gives the recorded material points, and the
    recorded actions from the first state give the final ones (bit for bit: the first state is the reset's,
    whose arm link velocities are what set_state recomputes)."""
    replay = gym.make("DOM-SlitOpen-v1", **STATE)
    task = replay.unwrapped
    try:
        replay.reset(seed=7)
        for state, points in zip(recording.states, recording.points, strict=True):
            task.set_state_dict(state)
            np.testing.assert_array_equal(task.material_points(), points)
        task.set_state_dict(recording.states[0])
        for action in recording.actions:
            *_, info = replay.step(action)
        np.testing.assert_array_equal(info["material_points"][0].numpy(), recording.points[-1])
    finally:
        replay.close()


@pytest.mark.parametrize("use_env_states", [False, True])
def test_maniskills_replay_tool_reproduces_the_recorded_episode(recording, use_env_states):
    """``mani_skill.trajectory.replay_trajectory`` (by actions from the seeded reset, or by env states)
    writes a trajectory whose final sponge (FEM node positions) is the recorded one, exactly."""
    for old in recording.path.parent.glob("scripted.state.*"):
        old.unlink()
    replay_trajectory.main(replay_trajectory.Args(traj_path=str(recording.path), save_traj=True, allow_failure=True,
                                                  use_env_states=use_env_states))
    (replayed,) = recording.path.parent.glob("scripted.state.*.h5")
    states, _ = read_trajectory(replayed)
    assert len(states) == RECORDED_STEPS + 1
    np.testing.assert_array_equal(states[-1]["sponge"]["positions"], recording.states[-1]["sponge"]["positions"])
