"""The experiment layer reads FEM failures: a trial whose solve gives out is recorded as failed (never a
success), with fem_failures and the message in its metrics and log, the summaries count it, the next trial
runs. The failure is injected at the env's interface (what the env reports after a failed solve)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import torch

from dom_experiments.loop import runner
from dom_experiments.loop.runner import rescore, run_experiment


class FailingSolves(gym.Wrapper):
    """Reports a failed FEM solve on step ``k`` after the ``n``-th reset of seed ``s``: ``fail_at[s] = (n, k)``."""

    def __init__(self, env, fail_at: dict[int, tuple[int, int]]):
        super().__init__(env)
        self.fail_at, self.resets, self.steps, self.seed = fail_at, {}, 0, None

    def reset(self, *, seed=None, options=None):
        self.seed, self.steps = seed, 0
        self.resets[seed] = self.resets.get(seed, 0) + 1
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        if self.fail_at.get(self.seed) == (self.resets[self.seed], self.steps):
            info = {**info, "fem_converged": torch.tensor([False]), "fem_message": "line search failed (injected)"}
            terminated = torch.tensor([True])
        return obs, reward, terminated, truncated, info


def experiment(trials: int) -> dict:
    return {
        "task": {"name": "slit_open", "env_id": "DOM-SlitOpen-v1",
                 "env_kwargs": {"obs_mode": "state", "sim_backend": "physx_cpu", "render_backend": "none"}},
        "perception": {"name": "oracle", "num_keypoints": 32},
        "controller": {"name": "pinv_p"}, "seed": 0, "trials": trials, "duration_s": 2.0, "hold_s": 1.0,
        "calibration": {"samples": 10, "hold_steps": 1}, "cloud_sampling": "farthest_point",
        "cloud_resamples": 1, "target_resamples": 1,
        "stage_switch": "perceived", "force_task_mismatch": False,
    }


def test_failed_solves_in_calibration_and_in_the_loop_are_failed_trials_and_the_next_trial_runs(tmp_path,
                                                                                                  monkeypatch):
    make = gym.make
    # seed 0: the 4th calibration step fails; seed 1: the 7th closed-loop step (after the second reset); seed 2 runs
    monkeypatch.setattr(runner.gym, "make", lambda *a, **k: FailingSolves(make(*a, **k), {0: (1, 4), 1: (2, 7)}))
    summary = run_experiment(experiment(3), tmp_path, progress=False)
    calibration, loop, clean = summary["trials"]
    assert calibration["outcome"] == "failed" and calibration["fem_failures"] == 1 and not calibration["success"]
    assert "calibration, step 4: line search failed (injected)" in calibration["failure"]
    assert not (tmp_path / "trial_000_seed0" / "log.npz").exists()
    assert loop["outcome"] == "failed" and loop["fem_failures"] == 1 and not loop["success"]
    assert loop["steps"] == 7 and "t = 0.6 s: line search failed (injected)" in loop["failure"]
    log = np.load(tmp_path / "trial_001_seed1" / "log.npz")
    np.testing.assert_array_equal(log["fem_failure"], [False] * 6 + [True])
    assert clean["outcome"] in ("success", "no_success") and clean["fem_failures"] == 0
    stats = summary["summary"]
    assert stats["fem_failed"] == {"count": 2, "n": 3} and stats["steady_state_error_cm"]["n"] == 1
    assert stats["success_rate"]["n"] == 3
    assert json.loads((tmp_path / "trial_001_seed1" / "metrics.json").read_text())["outcome"] == "failed"
    table = (tmp_path / "summary.md").read_text()
    assert "3 trials, 2 failed (FEM), 0 crashed" in table and "| 0 | failed: FEM failure during calibration" in table
    assert "failed (FEM)" in table
    rescored, _ = rescore(tmp_path)
    assert [t["outcome"] for t in rescored["trials"]] == [t["outcome"] for t in summary["trials"]]
