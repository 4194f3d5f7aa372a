"""A controller's diagnostics (control_plugins.common.diagnostics): checked when made, and what the runner logs of
a step (the columns bound and violations, the notices) comes from them alone."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import control_plugins
import dom_tasks.envs  # noqa: F401  (registers the tasks)
import perception
from control_plugins import Controller, ControllerDiagnostics
from dom_experiments.loop.features import FeatureReader
from dom_experiments.loop.trial import TrialConfig, run_trial


def test_nothing_to_report_by_default_and_a_bound_is_a_read_only_copy():
    nothing = ControllerDiagnostics()
    assert nothing.bound is None and nothing.bound_violations == 0 and nothing.notice is None
    given = [0.1, 0.2, 0.3]
    report = ControllerDiagnostics(bound=given, bound_violations=np.int64(2), notice="widened")
    assert report.bound.dtype == np.float64 and type(report.bound_violations) is int
    given[0] = 9.0
    assert report.bound[0] == 0.1
    with pytest.raises(ValueError, match="read-only"):
        report.bound[0] = 1.0


@pytest.mark.parametrize(("fields", "message"), [
    ({"bound": np.zeros((2, 3))}, "bound must be a finite"), ({"bound": [0.1, np.nan]}, "bound must be a finite"),
    ({"bound": [0.1, 0.0]}, "bound must be a finite"), ({"bound": []}, "bound must be a finite"),
    ({"bound_violations": 1}, r"in \[0, 0\]"), ({"bound": [0.1], "bound_violations": 2}, r"in \[0, 1\]"),
    ({"bound": [0.1], "bound_violations": True}, "bound_violations must be an int"),
    ({"notice": ""}, "notice must be a non-empty str"), ({"notice": 3}, "notice must be a non-empty str")])
def test_diagnostics_refuse_what_the_log_could_not_hold(fields, message):
    with pytest.raises(ValueError, match=message):
        ControllerDiagnostics(**fields)


class Reporting(Controller):
    """Holds still and reports a bound of ``0.1 + step`` m, ``step % 2`` violations and a notice at step 1."""

    def __init__(self):
        self.steps = 0

    def compute(self, obs):
        self.steps += 1
        return np.zeros(12)

    def diagnostics(self):
        step = self.steps - 1
        return ControllerDiagnostics(bound=np.full(18, 0.1 + step), bound_violations=step % 2,
                                     notice="the second step" if step == 1 else None)


class WrongBound(Reporting):
    def diagnostics(self):
        return ControllerDiagnostics(bound=np.ones(3))


def test_the_trial_logs_bound_violations_and_notices_from_the_diagnostics():
    env = gym.make("DOM-SlitOpen-v1", obs_mode="state", sim_backend="physx_cpu", render_backend="none",
                   stage_switch="perceived")
    config = TrialConfig(seed=0, duration_s=0.4, hold_s=10.0)
    try:
        def trial(controller):
            reader = FeatureReader(perception.make({"name": "oracle", "num_keypoints": 32}), env)
            return run_trial(env, reader, controller, config, progress=False)

        log = trial(Reporting())
        np.testing.assert_array_equal(log["bound"], 0.1 + np.arange(4)[:, None] * np.ones(18))
        np.testing.assert_array_equal(log["violations"], [0, 1, 0, 1])
        assert log["notices"].tolist() == ["t = 0.1 s: the second step"]
        plain = trial(control_plugins.make({"name": "hold"}))  # the default: nothing to report
        assert np.isnan(plain["bound"]).all() and plain["bound"].shape == (4, 18)
        assert not plain["violations"].any() and plain["notices"].shape == (0,)
        with pytest.raises(RuntimeError, match=r"bound of shape \(3,\) for features \(18,\)"):
            trial(WrongBound())
    finally:
        env.close()
