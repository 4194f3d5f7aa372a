"""Calibration on a task env: the paper's random joint motions near the start, seen through perception."""

from __future__ import annotations

import numpy as np

from control_plugins.common.calibration import CalibrationData, collect_calibration
from dom_experiments.loop.failures import FemFailure, fem_failure
from dom_experiments.loop.features import FeatureReader
from dom_tasks.common.joints import NUM_JOINTS


def calibrate(env, reader: FeatureReader, num_samples: int = 100, hold_steps: int = 1,
              seed: int = 0) -> CalibrationData:
    """Drive ``env`` (already reset; ``reader.select_roi`` done) through ``num_samples`` random motions
    near its current configuration, each held ``hold_steps`` control periods, and return the (q, p) samples
    and their finite differences.

    Leaves the env wherever the motions ended: reset it before the trial proper.
    A FEM solve that fails on the way raises :class:`~dom_experiments.loop.failures.FemFailure` (the env has
    ended the episode).
    """
    task = env.unwrapped
    steps = 0

    def step(q_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nonlocal steps
        obs, _, _, _, info = env.step(q_dot)
        steps += 1
        failure = fem_failure(info)
        if failure is not None:
            raise FemFailure(f"FEM failure during calibration, step {steps}: {failure}")
        return info["q"][0].numpy().astype(np.float64), reader.features(obs, info)

    q0, p0 = step(np.zeros(NUM_JOINTS))  # a null step (step 1): the observation of the start
    speed = task.task_options.joint_speed_clip
    return collect_calibration(step, q0, p0, dt=task.control_timestep, num_samples=num_samples, speed=speed,
                               hold_steps=hold_steps, seed=seed)
