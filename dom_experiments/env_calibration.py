"""Calibration on a task env: the paper's random joint motions near the start, seen through perception."""

from __future__ import annotations

import numpy as np

from control_plugins.common.calibration import CalibrationData, collect_calibration
from dom_experiments.features import FeatureReader
from dom_tasks.common.joints import NUM_JOINTS


def calibrate(env, reader: FeatureReader, num_samples: int = 100, hold_steps: int = 1,
              seed: int = 0) -> CalibrationData:
    """Drive ``env`` (already reset; ``reader.select_roi`` done) through ``num_samples`` random motions
    near its current configuration, each held ``hold_steps`` control periods, and return the (q, p) samples
    and their finite differences.

    Leaves the env wherever the motions ended: reset it before the trial proper.
    """
    task = env.unwrapped

    def step(q_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        obs, _, _, _, info = env.step(q_dot)
        return info["q"][0].numpy().astype(np.float64), reader.features(obs, info)

    obs, _, _, _, info = env.step(np.zeros(NUM_JOINTS))  # a null step: the observation and info of the start
    q0, p0 = info["q"][0].numpy().astype(np.float64), reader.features(obs, info)
    speed = task.task_options.joint_speed_clip
    return collect_calibration(step, q0, p0, dt=task.control_timestep, num_samples=num_samples, speed=speed,
                               hold_steps=hold_steps, seed=seed)
