"""The loop's stage timing (dom_experiments.analysis.loop_timing, tools/bench_loop.py): a trial callback whose steps are
the trial's loop steps (not the calibration's), whose stages add up to the step, and which changes nothing of the
trial (nothing is patched)."""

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
import dom_tasks.envs  # noqa: F401  (registers the tasks)
from dom_experiments.analysis.loop_timing import STAGES, LoopTiming
from dom_experiments.config import group_config
from dom_experiments.loop.features import FeatureReader
from dom_experiments.loop.trial import TrialConfig, run_trial
from dom_tasks.common.point_ops import farthest_point_sample
from perception import KeypointExtractor

ROOT = Path(__file__).resolve().parents[1]


def test_stages_come_from_the_phases_and_the_env_timings_and_add_up_to_the_step():
    timings = {"physx": 0.001, "fem": 0.002, "total": 0.0035}
    timing = LoopTiming()
    timing.on_trial_start(SimpleNamespace(unwrapped=SimpleNamespace(step_timings=timings)), None)
    with timing.phase("calibration"):
        with timing.phase("fps"):  # the calibration's own work: in no loop step
            time.sleep(0.002)
    timing.on_step_start(0)
    with timing.phase("features"):
        with timing.phase("fps"):
            time.sleep(0.01)
        with timing.phase("network"):
            pass
    for name in ("filter", "controller"):
        with timing.phase(name):
            time.sleep(0.003)
    with timing.phase("env_step"):
        pass
    timing.on_step_end(0)
    timing.on_trial_end({})
    assert len(timing.steps) == 1
    step = timing.steps[0]
    assert 0.01 <= step["fps"] < 0.1 and step["control"] >= 0.006 and step["cloud"] == 0.0
    assert (step["physx"], step["fem"]) == (0.001, 0.002) and step["render"] == pytest.approx(0.0005)
    assert sum(step[stage] for stage in STAGES) == pytest.approx(step["step"])
    assert 0.0 <= step["step_cpu"] < step["step"]  # asleep: little CPU time
    assert timing.totals["calibration"] >= 0.002 and timing.totals["trial"] >= step["step"]
    split = timing.split()
    assert set(split) == {*STAGES, "step", "step_cpu"}
    assert split["fps"]["median"] == pytest.approx(1e3 * step["fps"])
    with pytest.raises(ValueError, match="no loop step"):
        LoopTiming().split()


class SampledKeypoints(KeypointExtractor):
    """32 keypoints = a farthest-point sample of the camera cloud (learning-free, so no weights)."""

    num_keypoints = 32

    def extract_batch(self, cloud):
        index = farthest_point_sample(cloud, self.num_keypoints)
        return torch.stack([c[i] for c, i in zip(cloud, index, strict=True)])


def test_a_timed_trial_logs_what_the_plain_trial_logs_and_its_stages_fit_in_each_step():
    env = gym.make("DOM-SlitOpen-v1", obs_mode="pointcloud", sim_backend="physx_cpu", render_backend="sapien_cpu",
                   stage_switch="perceived")
    config = TrialConfig(seed=3, duration_s=0.4, hold_s=0.4, calibration_samples=12)
    timing = LoopTiming()
    try:
        logs = []
        for callbacks in ((), (timing,)):
            reader = FeatureReader(SampledKeypoints(), env, num_points=512)
            controller = control_plugins.make(group_config("controller", "pinv_p"))
            logs.append(run_trial(env, reader, controller, config, progress=False, callbacks=callbacks))
    finally:
        env.close()
    for key, plain in logs[0].items():
        np.testing.assert_array_equal(plain, logs[1][key], err_msg=key)  # NaNs (no bound) equal
    assert len(timing.steps) == 4 and {"calibration", "trial"} <= set(timing.totals)
    for step in timing.steps:  # the stages timed are within the step's wall time: nothing counted twice
        assert step["rest"] >= 0.0 and step["physx"] + step["fem"] + step["render"] < step["step"]
    split = timing.split()
    for stage in ("fem", "render", "cloud", "voxel", "outliers", "fps", "network", "control"):
        assert split[stage]["median"] > 0, stage
    assert sum(step["step"] for step in timing.steps) < timing.totals["trial"] - timing.totals["calibration"]


@pytest.mark.slow
def test_the_bench_tool_prints_the_split_and_writes_json(tmp_path):
    out = tmp_path / "bench.json"
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "bench_loop.py"), "--steps", "3", "--json",
                             str(out), "calibration.samples=12"], capture_output=True, text=True, cwd=ROOT,
                            timeout=600)
    assert result.returncode == 0, result.stderr
    assert "fps" in result.stdout and "trial" in result.stdout
    assert out.exists()
