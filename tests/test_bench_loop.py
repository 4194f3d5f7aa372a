"""The loop's stage timing (dom_experiments.loop_timing, tools/bench_loop.py): steps are cut at the feature reads,
the calibration's are left out, the stages add up to the step, and timing changes neither the trial nor anything
it wrapped."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
import torch

import control_plugins
import dom_experiments.collection.clouds as clouds
import dom_experiments.trial as trial
import dom_tasks.envs  # noqa: F401  (registers the tasks)
from dom_experiments.config import group_config
from dom_experiments.features import FeatureReader
from dom_experiments.loop_timing import STAGES, StageClock, _patched, timed_trial
from dom_experiments.trial import TrialConfig, run_trial
from dom_tasks.common.point_ops import farthest_point_sample
from perception import KeypointExtractor

ROOT = Path(__file__).resolve().parents[1]


def test_a_step_runs_from_one_feature_read_to_the_next_and_only_acting_steps_count():
    clock = StageClock()
    clock.add("fem", 1.0)  # before the first step: counted nowhere
    clock.new_step()
    clock.add("fps", 0.002)  # a calibration step: no controller act
    clock.new_step()
    clock.timed("fps", time.sleep)(0.01)
    clock.acted()
    clock.timed("control", time.sleep)(0.005)
    clock.finish()
    assert len(clock.steps) == 1
    step = clock.steps[0]
    assert step["fem"] == 0.0 and 0.01 <= step["fps"] < 0.1 and step["control"] >= 0.005
    assert sum(step[stage] for stage in STAGES) == pytest.approx(step["step"])
    assert step["rest"] >= 0.0 and 0.0 <= step["step_cpu"] < step["step"]  # asleep: no CPU time
    split = clock.split()
    assert set(split) == {*STAGES, "step", "step_cpu"}
    assert split["fps"]["median"] == pytest.approx(1e3 * step["fps"])
    with pytest.raises(ValueError, match="no loop step"):
        StageClock().split()


def test_patching_restores_instance_module_and_class_attributes():
    owner = SimpleNamespace(value=1)
    with _patched(owner, "value", 2):
        assert owner.value == 2
    assert owner.value == 1
    clock = StageClock()
    method = clock.new_step
    with _patched(clock, "new_step", None):
        assert clock.new_step is None
    assert "new_step" not in vars(clock) and clock.new_step == method
    original = clouds.voxel_thin
    with pytest.raises(RuntimeError), _patched(clouds, "voxel_thin", None):
        raise RuntimeError
    assert clouds.voxel_thin is original


class SampledKeypoints(KeypointExtractor):
    """32 keypoints = a farthest-point sample of the camera cloud (learning-free, so no weights)."""

    num_keypoints = 32

    def extract_batch(self, cloud):
        index = farthest_point_sample(cloud, self.num_keypoints)
        return torch.stack([c[i] for c, i in zip(cloud, index, strict=True)])


def test_a_timed_trial_logs_what_the_plain_trial_logs_and_restores_everything():
    env = gym.make("DOM-SlitOpen-v1", obs_mode="pointcloud", sim_backend="physx_cpu", render_backend="sapien_cpu",
                   stage_switch="perceived")
    config = TrialConfig(seed=3, duration_s=0.4, hold_s=0.4, calibration_samples=12)
    try:
        logs = []
        for timed in (False, True):
            extractor = SampledKeypoints()
            reader = FeatureReader(extractor, env, num_points=512)
            controller = control_plugins.make(group_config("controller", "pinv_p"))
            wrapped = (trial.calibrate, trial.trial_filter, clouds.farthest_point_sample, clouds.voxel_thin)
            if timed:
                log, clock = timed_trial(env, reader, controller, config)
            else:
                log = run_trial(env, reader, controller, config, progress=False)
            assert (trial.calibrate, trial.trial_filter, clouds.farthest_point_sample, clouds.voxel_thin) == wrapped
            assert reader.extractor is extractor
            for owner, name in ((reader, "features"), (controller, "act"), (env, "step"),
                                (env.unwrapped, "sponge_cloud")):
                assert name not in vars(owner), name
            logs.append(log)
    finally:
        env.close()
    for key, plain in logs[0].items():
        np.testing.assert_array_equal(plain, logs[1][key], err_msg=key)  # NaNs (no bound) equal
    assert len(clock.steps) == 4 and {"calibration", "trial"} <= set(clock.totals)
    split = clock.split()
    for stage in ("fem", "render", "cloud", "voxel", "outliers", "fps", "network", "control"):
        assert split[stage]["median"] > 0, stage
    assert split["step"]["median"] < 1e3 * clock.totals["trial"] / 4


@pytest.mark.slow
def test_the_bench_tool_prints_the_split_and_writes_json(tmp_path):
    out = tmp_path / "bench.json"
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "bench_loop.py"), "--steps", "3", "--json",
                             str(out), "calibration.samples=12"], capture_output=True, text=True, cwd=ROOT,
                            timeout=600)
    assert result.returncode == 0, result.stderr
    assert "fps" in result.stdout and "trial" in result.stdout
    assert out.exists()
