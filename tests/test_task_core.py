"""One task core for both envs (issue 32): the ManiSkill env and the batched env each own a
:class:`~dom_tasks.tasks.core.TaskCore`, and their task contract is its: their ``info`` is its evaluation of
their state (the same entries, dtypes, shapes and order in both), their counters and failure records are its,
their option errors are the same. Each test fails if one env goes back to a task implementation of its own.
"""

from __future__ import annotations

import dataclasses
import re

import gymnasium as gym
import numpy as np
import pytest
import torch

import dom_tasks.envs  # noqa: F401  (registers the tasks)
from dom_tasks.batched import BatchedSpongeEnv
from dom_tasks.tasks.core import TaskCore, TaskEvaluation
from dom_tasks.tasks.options import SpongeTaskOptions
from dom_tasks.tasks.scripted import joint_line_action
from dom_tasks.tasks.square_grab import SQUARE_GRAB

STATE = dict(obs_mode="state", sim_backend="physx_cpu", render_backend="none")
OPTIONS = dict(target_scale=0.5, fem_time_budget_s=None)
"""Task B with small targets (its two stages), and no wall-time budget (the machine's load ends no episode)."""
TASK_ENTRIES = (*(field.name for field in dataclasses.fields(TaskEvaluation)), "fem_converged")
"""The ``info`` entries the task core computes."""


@pytest.fixture(scope="module")
def envs():
    """The ManiSkill env of Task B (unwrapped, and its wrapper) and a batched env of one."""
    env = gym.make("DOM-SquareGrab-v1", **STATE, **OPTIONS)
    yield env.unwrapped, env, BatchedSpongeEnv("DOM-SquareGrab-v1", num_envs=1, **OPTIONS)
    env.close()


def core_evaluation(core, points: np.ndarray, stage_targets: list[np.ndarray]) -> TaskEvaluation:
    """``core``'s evaluation of one env's material points (M, 3) against its stages' targets, no failed solve."""
    return core.evaluate(points[None], np.stack(stage_targets)[None], torch.tensor([False]))


def test_the_info_of_both_envs_is_their_task_core_evaluation(envs):
    task, env, batched = envs
    _, info_m = env.reset(seed=1)
    _, info_b = batched.reset(seed=1)
    for step in range(4):
        action = joint_line_action(task)
        if step == 0:
            action[:2] = 0.05  # beyond the 0.03 clip: counted by the core
        _, reward_m, _, _, info_m = env.step(action)
        _, reward_b, _, _, info_b = batched.step(action[None])
        expected_m = core_evaluation(task.task_core, task.material_points(),
                                     [target["material_points"] for target in task.targets])
        expected_b = core_evaluation(batched.task_core, batched.material_points()[0].numpy(),
                                     [stage.material_points for stage in batched.targets[0].stages])
        for name in TASK_ENTRIES[:-1]:
            torch.testing.assert_close(info_m[name], getattr(expected_m, name), rtol=0, atol=0, msg=name)
            torch.testing.assert_close(info_b[name], getattr(expected_b, name), rtol=0, atol=0, msg=name)
        for name in TASK_ENTRIES:  # the same layout in both envs
            assert (info_m[name].dtype, info_m[name].shape) == (info_b[name].dtype, info_b[name].shape), name
        assert [key for key in info_m if key in TASK_ENTRIES] == [key for key in info_b if key in TASK_ENTRIES]
        torch.testing.assert_close(reward_m, task.task_core.reward(info_m), rtol=0, atol=0)
        torch.testing.assert_close(reward_b, batched.task_core.reward(info_b), rtol=0, atol=0)
        for name in ("stage", "success", "fail", "clipped_actions"):
            assert torch.equal(info_m[name], info_b[name]), name
        assert (task.stage, task.clipped_actions) == (int(batched.stage[0]), int(batched.clipped_actions[0])) == (
            int(info_m["stage"][0]), 2)


def test_a_failed_solve_is_recorded_alike_in_both_envs(envs):
    task, env, batched = envs
    env.reset(seed=2)
    batched.reset(seed=2)
    env.step(np.zeros(12))
    batched.step(np.zeros((1, 12)))
    task.sponge_sim.solver.inject_failure()
    batched.sim.solver.inject_failure()
    _, _, terminated_m, _, info_m = env.step(np.zeros(12))
    _, _, terminated_b, _, info_b = batched.step(np.zeros((1, 12)))
    for name in ("fail", "success", "fem_converged"):
        assert torch.equal(info_m[name], info_b[name]), name
    assert bool(terminated_m[0]) and bool(terminated_b[0]) and bool(info_m["fail"][0])
    step, message = task.fem_failure
    assert (step, int(batched.fem_failed_at[0])) == (2, 2)
    assert message.startswith("injected failure") and batched.fem_messages[0].startswith("injected failure")
    assert task.task_core.ended_envs().tolist() == batched.task_core.ended_envs().tolist() == [0]


def test_the_threshold_is_compared_exactly_for_the_stage_switch_and_success():
    """Two envs of Task B (threshold 0.015 m, above float32(0.015)): env 0's ROI error norm is float32(0.015),
    below the threshold (as the ManiSkill env always judged it), env 1's the next float32 up, not below."""
    core = TaskCore(SQUARE_GRAB, SpongeTaskOptions(), np.arange(SQUARE_GRAB.roi_size), 1.0, num_envs=2)
    core.start_episodes(torch.arange(2))
    just_below = np.float32(SQUARE_GRAB.success_threshold)
    assert float(just_below) < SQUARE_GRAB.success_threshold
    points = np.zeros((2, SQUARE_GRAB.num_material_points, 3), np.float32)
    points[:, 0, 0] = [just_below, np.nextafter(just_below, np.float32(1))]  # ROI point 0 off its target in x
    targets = np.zeros((2, len(SQUARE_GRAB.stages), *points.shape[1:]), np.float32)
    assert core.evaluate(points, targets, torch.zeros(2, dtype=torch.bool)).stage_success.tolist() == [True, False]
    core.switch_stages(points, targets, torch.ones(2, dtype=torch.bool))
    assert core.stage.tolist() == [1, 0]
    evaluation = core.evaluate(points, targets, torch.zeros(2, dtype=torch.bool))
    assert evaluation.success.tolist() == [True, False] and evaluation.error_norm.dtype == torch.float32


@pytest.mark.parametrize("option, value", [
    ("joint_speed_clip", -1), ("control_freq", 2.5), ("youngs_modulus", -5.0), ("stage_switch", "nope"),
    ("fem_time_budget_s", 0.0), ("target_scale", -0.5),
])
def test_a_bad_option_value_is_the_same_error_in_both_envs(option, value):
    with pytest.raises(ValueError) as single:
        gym.make("DOM-SlitOpen-v1", **{option: value}, **STATE)
    with pytest.raises(ValueError) as batched:
        BatchedSpongeEnv("DOM-SlitOpen-v1", **{option: value})
    assert str(single.value) == str(batched.value)
    assert re.search(rf"{option} must .*, got {re.escape(repr(value))}$", str(single.value))


def test_an_unknown_keyword_is_refused_by_both_envs_with_the_same_task_options():
    with pytest.raises(TypeError) as single:
        gym.make("DOM-SlitOpen-v1", stifness=3, **STATE)
    with pytest.raises(TypeError) as batched:
        BatchedSpongeEnv("DOM-SlitOpen-v1", stifness=3)
    for error in (single, batched):
        text = str(error.value)
        assert "(s) ['stifness']; task options: " in text
        assert re.search(r"task options: (\[[^\]]*\])", text).group(1) == str(sorted(SpongeTaskOptions.names()))
