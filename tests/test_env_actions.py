"""Actions the sponge env refuses and those it clips (issue 16): a refusal names what was received and what is
allowed, happens before anything is counted or sent, and "non-finite" means NaN or inf only."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import dom_tasks.envs  # noqa: F401  (registers the tasks)
from dom_tasks.agents import FlatDualArmAction, flat_qpos
from dom_tasks.agents.dual_arm import ABSURD_ACTION_FACTOR, check_action

STATE = dict(obs_mode="state", sim_backend="physx_cpu", render_backend="none")
ALLOWED = (r"expected an array of shape \(12,\) or \(1, 12\) or the dict \{\"ur3-0\": \(6,\), \"ur3-1\": \(6,\)\}"
           r" \(or \(1, 6\) each\), left arm first, within \+-0.03 rad/s per joint \(beyond: clipped and counted\)")


@pytest.fixture(scope="module")
def env():
    env = gym.make("DOM-SlitOpen-v1", **STATE)
    env.reset(seed=0)
    yield env
    env.close()


def refused(env, action, error: type[Exception], match: str) -> None:
    """``action`` raises ``error`` matching ``match``, and nothing happened: no step, no count, no motion."""
    task = env.unwrapped
    steps, clipped, q = int(task.elapsed_steps[0]), task.clipped_actions, flat_qpos(task.agent).clone()
    with pytest.raises(error, match=match):
        env.step(action)
    assert int(task.elapsed_steps[0]) == steps and task.clipped_actions == clipped
    torch.testing.assert_close(flat_qpos(task.agent), q, rtol=0, atol=0)


@pytest.mark.parametrize("action, match", [
    (np.ones((2, 12)), r"got an array of shape \(2, 12\)"),
    (np.ones(13), r"got an array of shape \(13,\)"),
    (np.ones((1, 1, 12)), r"got an array of shape \(1, 1, 12\)"),
    ({"ur3-0": np.ones(5), "ur3-1": np.ones(6)}, r"got a dict of shapes \{'ur3-0': \(5,\), 'ur3-1': \(6,\)\}"),
    ({"ur3-0": np.ones((2, 6)), "ur3-1": np.ones((2, 6))}, r"got a dict of shapes \{'ur3-0': \(2, 6\)"),
    ({"ur3-0": np.ones(6)}, r"got a dict with keys \['ur3-0'\]"),
    ({"left": np.ones(6), "right": np.ones(6)}, r"got a dict with keys \['left', 'right'\]"),
])
def test_a_wrong_shape_or_key_set_is_a_value_error_naming_it_and_the_shapes_allowed(env, action, match):
    refused(env, action, ValueError, rf"action: {ALLOWED}; {match}")


@pytest.mark.parametrize("action, what, match", [
    ("fast", "action", r"str 'fast'"),
    (None, "action", r"NoneType None"),
    (np.ones(12, dtype=bool), "action", r"ndarray of dtype bool"),
    ([[0.0] * 6, [0.0] * 5], "action", r"list: setting an array element"),
    ({"ur3-0": "x", "ur3-1": np.zeros(6)}, r"action\['ur3-0'\]", r"str 'x'"),
])
def test_a_wrong_type_is_a_type_error_naming_it(env, action, what, match):
    refused(env, action, TypeError, rf"{what} must be an array of real numbers \({ALLOWED[len('expected '):]}\), "
                                    rf"got {match}")


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_only_nan_and_inf_are_non_finite(env, value):
    refused(env, np.r_[np.zeros(11), value], ValueError,
            r"action is non-finite \(NaN or inf\) at component\(s\) \[11\]")


@pytest.mark.parametrize("value", [1e300, -1e300, 3.1e4, 1e39])
def test_a_value_absurdly_beyond_the_limit_is_refused_not_called_non_finite(env, value):
    assert value > ABSURD_ACTION_FACTOR * 0.03 or value < -ABSURD_ACTION_FACTOR * 0.03
    refused(env, np.r_[value, np.zeros(11)], ValueError,
            r"action component\(s\) \[0\] = \[.*\] are more than 1e\+06 times the bound \(\+-0.03 rad/s per joint\):"
            r" refused, not clipped")


def test_values_beyond_the_limit_are_clipped_and_counted_after_validation(env):
    task = env.unwrapped
    env.reset(seed=0)
    assert task.clipped_actions == 0
    _, _, _, _, info = env.step(np.r_[2e4, -1.0, 0.031, np.zeros(9)])  # 2e4 < 1e6 x the limit: still clipped
    assert info["clipped_actions"].item() == 3
    q = info["q"][0].numpy()
    _, _, _, _, info = env.step(np.r_[0.03, -0.03, np.zeros(10)])  # at the limit: not clipped
    assert info["clipped_actions"].item() == 3
    assert np.abs(info["q"][0].numpy() - q).max() < 0.03 * 0.1 + 1e-4  # the clip held: <= 0.03 rad/s
    for bad in (np.ones((2, 12)), {"ur3-0": np.ones(5), "ur3-1": np.ones(6)}, np.r_[np.ones(11), np.nan]):
        with pytest.raises(ValueError):
            env.step(bad)
    _, _, _, _, info = env.step(np.zeros(12))
    assert info["clipped_actions"].item() == 3, "refused actions are not counted"


def test_every_accepted_form_drives_the_same_joints(env):
    task = env.unwrapped
    command = 0.002 * np.arange(1, 13) * np.array([1, -1] * 6)
    forms = [command, command[None], torch.from_numpy(command).float(), command.tolist(),
             {"ur3-1": command[6:], "ur3-0": command[:6]},  # a dict's keys, not its order, say which arm
             {"ur3-0": command[None, :6], "ur3-1": command[None, 6:]}]
    results = []
    for action in forms:
        env.reset(seed=0)
        for _ in range(2):
            _, _, _, _, info = env.step(action)
        results.append(info["q"][0].numpy())
        assert task.clipped_actions == 0
    for result in results[1:]:
        np.testing.assert_array_equal(result, results[0])
    env.reset(seed=0)
    _, _, _, _, info = env.step({"ur3-1": np.ones(6), "ur3-0": np.zeros(6)})
    assert info["clipped_actions"].item() == 6
    assert np.abs(info["q"][0, :6].numpy() - results[0][:6]).max() < 0.01  # the left arm barely moved


def test_the_flat_wrapper_and_check_action_refuse_alike(env):
    wrapped = FlatDualArmAction(env.unwrapped)
    with pytest.raises(TypeError, match="action must be an array of real numbers, got str"):
        wrapped.step("fast")
    with pytest.raises(ValueError, match=r"beyond float32's range"):
        wrapped.step(np.r_[1e300, np.zeros(11)])
    checked = check_action(env.unwrapped.agent, np.r_[1.0, np.zeros(11)])
    assert checked.flat.shape == (1, 12) and checked.flat.dtype == torch.float32 and checked.beyond_bounds == 1
    assert check_action(env.unwrapped.agent, np.r_[1e300, np.zeros(11)], absurd_factor=None).beyond_bounds == 1
