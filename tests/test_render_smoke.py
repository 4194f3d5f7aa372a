"""Rendering works on this machine: a ManiSkill camera frame through the CPU (or GPU) renderer."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from dom_experiments.analysis.camera_check import step_with_camera
from dom_tasks.vulkan import probe_renderer

ROOT = Path(__file__).resolve().parents[1]
ENV_KWARGS = dict(obs_mode="rgbd", sim_backend="physx_cpu", render_backend="sapien_cpu")


@pytest.fixture(scope="module")
def renderer():
    try:
        return probe_renderer()
    except RuntimeError as err:  # only a machine without any Vulkan device gets here
        pytest.skip(f"no Vulkan device on this machine: {err}")


def test_camera_frame_shows_a_scene(renderer, tmp_path):
    summary = step_with_camera("PickCube-v1", ENV_KWARGS, steps=2, seed=0, out_dir=tmp_path)
    frame = imread(summary["frames"][-1])[..., :3]
    assert frame.shape == (128, 128, 3)
    assert frame.std() > 0.05, "camera frame is flat: nothing was rendered"
    assert json.loads((tmp_path / "camera_check.json").read_text())["steps"] == 2


def test_main_entry_point_runs_end_to_end(renderer, tmp_path):
    run_dir = tmp_path / "run"
    out = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "run.py"), "trials=1", "duration_s=1.0", "calibration.samples=12",
         f"hydra.run.dir={run_dir}"],
        capture_output=True, text=True, cwd=ROOT, timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert "controller plugins: " in out.stdout and "ppc" in out.stdout
    assert "slit_open / oracle / ppc: 1 trials, 0 failed (FEM), 0 crashed" in out.stdout
    metrics = json.loads((run_dir / "trial_000_seed0" / "metrics.json").read_text())
    assert metrics["steps"] == 10 and np.isfinite(metrics["steady_state_error_cm"])
