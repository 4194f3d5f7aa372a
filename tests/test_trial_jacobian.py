"""A trial scores the controller's Jacobian estimate against the FEM's exact one every ``jacobian_every`` steps,
and runs a controller that acts through the exact Jacobian (issue 35)."""

import gymnasium as gym
import numpy as np
import pytest

import control_plugins
import dom_tasks.envs  # noqa: F401  (registers the tasks)
import perception
from dom_experiments.loop.features import FeatureReader
from dom_experiments.loop.metrics import trial_metrics
from dom_experiments.loop.trial import TrialConfig, run_trial


@pytest.fixture(scope="module")
def env():
    env = gym.make("DOM-SlitOpen-v1", obs_mode="state", sim_backend="physx_cpu", render_backend="none",
                   stage_switch="perceived")
    yield env
    env.close()


def trial(env, controller, **config):
    reader = FeatureReader(perception.make({"name": "oracle", "num_keypoints": 32}), env)
    return run_trial(env, reader, controller, TrialConfig(seed=1, duration_s=1.1, hold_s=10.0, calibration_samples=12,
                                                          **config), progress=False)


def test_the_estimate_is_scored_on_every_kth_step_from_the_first(env):
    log = trial(env, control_plugins.make({"name": "pinv_p"}), jacobian_every=5)
    scored = np.flatnonzero(np.isfinite(log["jacobian_error"]))
    assert list(scored) == [0, 5, 10]
    assert np.all(log["jacobian_error"][scored] > 0) and np.all(log["jacobian_signs"][scored] <= 1)
    assert log["jacobian_error"][0] < 0.1  # calibrated at the start, read there: near the truth (measured 1.3 %)
    metrics = trial_metrics(log, 0.01)
    assert metrics["jacobian_error_start"] == log["jacobian_error"][0]
    assert metrics["jacobian_error_median"] == np.median(log["jacobian_error"][scored])


def test_no_scores_when_switched_off_and_the_exact_jacobian_drives_the_controller(env):
    off = trial(env, control_plugins.make({"name": "pinv_p"}), jacobian_every=0)
    assert np.isnan(off["jacobian_error"]).all() and "jacobian_error_start" not in trial_metrics(off, 0.01)
    exact = trial(env, control_plugins.make({"name": "pinv_p", "jacobian": "exact"}))
    assert np.isnan(exact["jacobian_error"]).all()  # it holds no estimate
    assert exact["error_norm"][-1] < exact["error_norm"][0]  # toward the target through the FEM's Jacobian


def test_a_jacobian_the_env_cannot_give_leaves_the_step_unscored_and_says_so(env, monkeypatch):
    task = env.unwrapped

    def unstable():
        raise RuntimeError("the free block is not positive definite")

    monkeypatch.setattr(task, "feature_jacobian", unstable)
    log = trial(env, control_plugins.make({"name": "pinv_p"}), jacobian_every=5)
    assert np.isnan(log["jacobian_error"]).all() and len(log["t"]) == 11  # the trial ran to its end
    assert [n for n in log["notices"] if "not positive definite" in n] and "t = 0.0 s" in log["notices"][0]
