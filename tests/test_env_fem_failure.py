"""A failed FEM solve is an event, not a state (issue 16): the env refuses the step as a whole (arms back where
they were, the sponge unchanged), ends the episode (``terminated``, ``info["fail"]``, ``info["fem_converged"]``
False, ``info["fem_message"]``), refuses further steps until reset, and holds a step-time budget.

The failure is injected through the solver's hook (``QuasiStaticSolver.inject_failure``), or made real by a
time budget too small for any solve. The slow rough-driving probe drives the arms fast at random.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import pytest

import dom_tasks.envs  # noqa: F401  (registers the tasks)
from dom_experiments.loop.failures import fem_failure
from dom_tasks.agents import flat_qpos, flat_qvel, tcp_poses
from dom_tasks.softbody import SolverSettings

STATE = dict(obs_mode="state", sim_backend="physx_cpu", render_backend="none")
MOTION = np.tile([0.02, -0.02, 0.02, 0.01, -0.01, 0.02], 2)  # rad/s, a steady pull within the 0.03 clip


@pytest.fixture(scope="module")
def env():
    env = gym.make("DOM-SlitOpen-v1", **STATE)
    yield env
    env.close()


def arm_snapshot(task) -> dict[str, np.ndarray]:
    arms = task.agent.agents
    return dict(q=flat_qpos(task.agent)[0].numpy().copy(), q_dot=flat_qvel(task.agent)[0].numpy().copy(),
                drive_velocities=np.concatenate([arm.robot.get_drive_velocities()[0].numpy() for arm in arms]))


def test_a_failed_solve_refuses_the_step_ends_the_episode_and_reset_starts_afresh(env):
    task = env.unwrapped
    first_obs, _ = env.reset(seed=0)
    for _ in range(3):
        _, _, terminated, _, info = env.step(MOTION)
        assert not terminated[0] and bool(info["fem_converged"][0]) and info.get("fem_message", "") == ""
    before, nodes_before = arm_snapshot(task), task.sponge_sim.positions
    points_before = info["material_points"][0].numpy()
    task.sponge_sim.solver.inject_failure()  # the next solve (step 4's) fails

    obs, reward, terminated, truncated, info = env.step(3 * MOTION)  # faster, and clipped, to move far
    after = arm_snapshot(task)
    for key in before:  # the step is refused as a whole: the arms did not move past the sponge
        np.testing.assert_array_equal(after[key], before[key], err_msg=key)
    gap = np.abs(tcp_poses(task.agent)[0].numpy() - task.sponge_sim.grasp_poses[0]).max()
    assert gap < 1e-6, f"the clamps left the sponge's grasps: {gap} m"
    np.testing.assert_array_equal(task.sponge_sim.positions, nodes_before)
    np.testing.assert_array_equal(info["material_points"][0].numpy(), points_before)
    assert bool(terminated[0]) and not bool(truncated[0])
    assert bool(info["fail"][0]) and not bool(info["fem_converged"][0]) and not bool(info["success"][0])
    assert isinstance(info["fem_message"], str) and info["fem_message"].startswith("injected failure")
    assert fem_failure(info) == info["fem_message"]  # what the experiment layer reads
    assert task.fem_failure == (4, info["fem_message"])
    assert info["elapsed_steps"].item() == 4

    with pytest.raises(RuntimeError, match=r"the episode ended on a failed FEM solve at step 4 \(injected failure"
                                           r".*\); reset the env"):
        env.step(np.zeros(12))

    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(obs.numpy(), first_obs.numpy())
    assert bool(info["fem_converged"][0]) and not bool(info["fail"][0]) and info["fem_message"] == ""
    _, _, terminated, _, info = env.step(MOTION)
    assert not terminated[0] and bool(info["fem_converged"][0]) and task.fem_failure is None


def test_a_solve_past_its_time_budget_ends_the_episode_within_the_budget():
    env = gym.make("DOM-SlitOpen-v1", fem_time_budget_s=1e-4, **STATE)  # no solve fits: a real failure
    try:
        task = env.unwrapped
        env.reset(seed=0)  # reset's solves get the reset budget (the solver's default)
        assert task.sponge_sim.settings.time_budget == 1e-4, "the step budget is back after reset"
        before = arm_snapshot(task)
        start = time.perf_counter()
        _, _, terminated, _, info = env.step(MOTION)
        elapsed = time.perf_counter() - start
        assert bool(terminated[0]) and bool(info["fail"][0])
        assert "time budget of 0.0001 s exceeded" in info["fem_message"]
        np.testing.assert_array_equal(arm_snapshot(task)["q"], before["q"])
        assert elapsed < 0.5, f"a step past its budget took {elapsed:.2f} s"
        with pytest.raises(RuntimeError, match="failed FEM solve at step 1"):
            env.step(MOTION)
    finally:
        env.close()


def test_the_retry_budget_is_a_task_option_that_reaches_the_solver():
    env = gym.make("DOM-LetterShape-v1", fem_max_substeps=16, fem_time_budget_s=0.75, **STATE)
    try:
        task = env.unwrapped
        env.reset(seed=1)
        settings = task.sponge_sim.settings
        assert (settings.max_substeps, settings.time_budget) == (16, 0.75)
        assert task.task_options.fem_reset_time_budget_s == SolverSettings.time_budget
    finally:
        env.close()


def rough_drive(task_id: str, steps: int = 80, seed: int = 0, clip: float = 0.3) -> dict:
    """Fast random joint velocities (uniform in +-clip, new each step) for ``steps`` steps; an episode that
    ends on a failed solve is reset and the drive goes on."""
    env = gym.make(task_id, joint_speed_clip=clip, **STATE)
    task = env.unwrapped
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    times, statuses, ended = [], [], []
    try:
        for step in range(steps):
            start = time.perf_counter()
            _, _, terminated, _, info = env.step(rng.uniform(-clip, clip, 12))
            times.append(time.perf_counter() - start)
            statuses.append(task.fem_status)
            ended.append(bool(terminated[0]) and bool(info["fail"][0]) and not bool(info["fem_converged"][0]))
            if not task.fem_status.all_converged:
                with pytest.raises(RuntimeError, match="reset the env"):
                    env.step(np.zeros(12))
                env.reset(seed=seed + step + 1)
        return dict(times=np.array(times), statuses=statuses, ended=ended,
                    budget=task.task_options.fem_time_budget_s)
    finally:
        env.close()


@pytest.mark.slow
@pytest.mark.parametrize("task_id", ["DOM-SlitOpen-v1", "DOM-SquareGrab-v1", "DOM-LetterShape-v1"])
def test_rough_driving_probe(task_id):
    """The issue's reproduction: joint_speed_clip 0.3 rad/s, 80 random steps. Every failed solve ends its
    episode (and the drive goes on after a reset); no step exceeds the FEM's time budget by more than
    STEP_MARGIN_S (the solver stops within about one Newton step of it, plus PhysX and observations)."""
    result = rough_drive(task_id)
    times, statuses = result["times"], result["statuses"]
    failed = np.array([not s.all_converged for s in statuses])
    retried = np.array([s.tries > 1 for s in statuses])
    cut = np.array(["time budget" in s.message for s in statuses])
    print(f"\n{task_id}: step ms median {np.median(times) * 1e3:.0f}, p90 {np.percentile(times, 90) * 1e3:.0f}, "
          f"max {times.max() * 1e3:.0f} (budget {result['budget']:g} s); solves {len(statuses)}: failed "
          f"{failed.sum()} (ended by the time budget {(cut & failed).sum()}), retried {retried.sum()} "
          f"(converged on a retry {(retried & ~failed).sum()})")
    assert result["ended"] == failed.tolist(), "every failed solve, and only those, ended the episode"
    assert times.max() <= result["budget"] + STEP_MARGIN_S, f"slowest step {times.max():.2f} s"


STEP_MARGIN_S = 0.4
"""s, how far a step may run past the FEM's time budget in the probe (measured: up to 0.2 s on a loaded 2-core CPU,
where a Newton step of Task B takes 0.1-0.2 s)."""
