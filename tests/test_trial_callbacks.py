"""Trial callbacks (dom_experiments.loop.callbacks): a trial calls the hooks in the documented order with the
phases of dom_experiments.loop.phases, a reading reports its own phases, and the hooks change nothing."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

import control_plugins
import dom_tasks.envs  # noqa: F401  (registers the tasks)
import perception
from dom_experiments.loop.callbacks import CallbackList, TrialCallback
from dom_experiments.loop.features import FeatureReader
from dom_experiments.loop.phases import READING_PHASES, TRIAL_PHASES
from dom_experiments.loop.trial import TrialConfig, run_trial
from perception import KeypointExtractor


class Recorder(TrialCallback):
    """Every hook call as a tuple, in order."""

    def __init__(self, calls: list | None = None, tag: str = ""):
        self.calls = [] if calls is None else calls
        self.tag = tag

    def on_trial_start(self, env, config):
        self.calls.append((self.tag + "trial_start", config.seed))

    def on_step_start(self, step):
        self.calls.append((self.tag + "step_start", step))

    def on_phase_start(self, name):
        self.calls.append((self.tag + "start", name))

    def on_phase_end(self, name):
        self.calls.append((self.tag + "end", name))

    def on_step_end(self, step):
        self.calls.append((self.tag + "step_end", step))

    def on_trial_end(self, log):
        self.calls.append((self.tag + "trial_end", len(log["t"])))


def test_the_base_does_nothing_and_a_list_nests_its_callbacks_phases():
    base = TrialCallback()
    with base.phase("filter"):
        base.on_step_start(0)
    calls = []
    hooks = CallbackList([Recorder(calls, "a."), Recorder(calls, "b.")])
    with pytest.raises(RuntimeError), hooks.phase("controller"):
        raise RuntimeError  # a phase that raises is ended all the same
    hooks.on_step_start(3)
    hooks.on_step_end(3)
    assert calls == [("a.start", "controller"), ("b.start", "controller"), ("b.end", "controller"),
                     ("a.end", "controller"), ("a.step_start", 3), ("b.step_start", 3), ("b.step_end", 3),
                     ("a.step_end", 3)]
    with pytest.raises(TypeError, match="must be a TrialCallback"):
        CallbackList([object()])


def test_a_trial_calls_the_hooks_in_order_and_logs_what_it_logs_without_them():
    env = gym.make("DOM-SlitOpen-v1", obs_mode="state", sim_backend="physx_cpu", render_backend="none",
                   stage_switch="perceived")
    config = TrialConfig(seed=2, duration_s=0.3, hold_s=10.0, calibration_samples=12)
    try:
        logs, recorder = [], Recorder()
        for callbacks in ((), (recorder,)):
            reader = FeatureReader(perception.make({"name": "oracle", "num_keypoints": 32}), env)
            logs.append(run_trial(env, reader, control_plugins.make({"name": "pinv_p"}), config, progress=False,
                                  callbacks=callbacks))
    finally:
        env.close()
    for key, plain in logs[0].items():
        np.testing.assert_array_equal(plain, logs[1][key], err_msg=key)
    step = [("start", "features"), ("start", "network"), ("end", "network"), ("end", "features"),
            ("start", "filter"), ("end", "filter"), ("start", "jacobian"), ("end", "jacobian"),
            ("start", "controller"), ("end", "controller"),
            ("start", "env_step"), ("end", "env_step")]
    expected = [("trial_start", 2), ("start", "calibration"), ("end", "calibration")]
    for index in range(3):
        expected += [("step_start", index), *step, ("step_end", index)]
    assert recorder.calls == [*expected, ("trial_end", 3)]
    assert {name for kind, name in recorder.calls if kind == "start"} <= {*TRIAL_PHASES, *READING_PHASES}


class Centroid(KeypointExtractor):
    num_keypoints = 6

    def extract_batch(self, cloud):
        return cloud.mean(dim=1, keepdim=True).expand(-1, self.num_keypoints, -1)


@pytest.mark.parametrize(("options", "phases"), [
    ({}, ["cloud", "voxel", "outliers", "fps", "network"]),
    ({"resamples": 3}, ["cloud", "voxel", "outliers", "fps", "network"]),
    ({"sampling": "fixed_pixels"}, ["cloud", "outliers", "network"])])
def test_a_camera_reading_reports_its_phases_in_order(options, phases):
    rng = np.random.default_rng(0)
    pixels = rng.permutation(100 * 80)[:6000]
    cloud = rng.uniform([0, 0, 0], [0.1, 0.06, 0.01], (6000, 3)).astype(np.float32)
    task = SimpleNamespace(sponge_cloud=lambda obs: cloud, sponge_pixels=lambda obs: pixels,
                           task_options=SimpleNamespace(camera_pixels=100 * 80))
    readers = [FeatureReader(Centroid(), SimpleNamespace(unwrapped=task), num_points=256, seed=1, **options)
               for _ in range(2)]
    for reader in readers:
        reader.roi = np.arange(6)
    recorder = Recorder()
    features = readers[0].features(None, {}, phase=recorder.phase)
    np.testing.assert_array_equal(features, readers[1].features(None, {}))  # the hook changes nothing
    assert recorder.calls == [call for name in phases for call in (("start", name), ("end", name))]
