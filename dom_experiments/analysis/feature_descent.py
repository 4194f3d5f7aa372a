"""Descend the perceived feature error with the features' own measured Jacobians, from a closed-loop trial's
state: can any controller lower the perceived error there, and does the material follow?

From step ``from_step`` of a trial's logged path (replayed, checked against its joints), each iteration measures
the features' local Jacobian ``J (3n, 12)`` m/rad by central differences of every joint
(:func:`~dom_experiments.analysis.path_consistency.probe_joints`, each reading the mean of ``probe_resamples``
farthest-point subsets), then moves the joints by the damped Gauss-Newton step ``-J^+ e`` over ``move_steps``
control periods (the largest joint at most at the speed limit), and records the perceived error (the same mean
reading against the trial's target features) and the true ROI error. A perceived error that does not fall under
steps along the features' own measured gradient is a property of the features, not of a controller's Jacobian
estimate; one that falls while the true error stays is features that do not stand for the material.

    steps = descend_features(env, reader, dict(np.load(log)), from_step=200, iterations=10, seed=0)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from control_plugins.common.command import damped_pinv
from dom_experiments.analysis.path_consistency import Frame, LoggedPath, central_jacobian, frame_of, probe_joints
from dom_experiments.loop.failures import FemFailure, fem_failure
from dom_experiments.loop.features import FeatureReader
from dom_tasks.common.checks import is_positive, require, require_integer


@dataclass(frozen=True)
class DescentStep:
    """The state after one iteration (iteration ``-1``: the trial's own state at ``from_step``): perceived and
    true ROI error norms, m; the extreme singular values of the Jacobian the step used, m/rad (NaN at -1)."""

    iteration: int
    perceived_error: float
    true_error: float
    singular_max: float = float("nan")
    singular_min: float = float("nan")


def descend_features(env, reader: FeatureReader, log: Mapping[str, np.ndarray], from_step: int, iterations: int,
                     seed: int, move_steps: int = 10, probe_steps: int = 3, probe_resamples: int = 8,
                     damping: float = 0.01) -> list[DescentStep]:
    """Run the descent (module docstring) on ``env`` (a sponge task, ``obs_mode="pointcloud"``,
    ``stage_switch="perceived"``) from step ``from_step`` of the trial ``log`` (its ``q``, ``q_dot``, ``stage``)
    of ``seed``; ``reader`` reads the features as the trial did. Returns ``iterations + 1`` steps."""
    if not 0 <= from_step < len(log["q"]):
        raise ValueError(f"from_step must be in [0, {len(log['q'])}), got {from_step}")
    for name, value, minimum in (("iterations", iterations, 0), ("move_steps", move_steps, 1),
                                 ("probe_steps", probe_steps, 1), ("probe_resamples", probe_resamples, 1)):
        require_integer(name, value, minimum)
    require("damping", damping, is_positive(damping), "a positive finite number")
    task = env.unwrapped
    obs, reset_info = env.reset(seed=seed)
    reader.select_roi(obs, reset_info)
    info = reset_info
    commands = LoggedPath(log).commands(task)
    for _ in range(from_step):
        obs, _, _, _, info = _checked(env.step(next(commands)))
    next(commands)  # checks the replay reached the logged joints of from_step
    target = reader.target_features(reset_info, task.stage)
    speed = task.task_options.joint_speed_clip
    current = {"frame": frame_of(task, obs, info), "target": info["target_features"][0].numpy()}

    def step(q_dot: np.ndarray) -> Frame:
        obs, _, _, _, info = _checked(env.step(q_dot))
        current.update(frame=frame_of(task, obs, info), target=info["target_features"][0].numpy())
        return current["frame"]

    def perceived(frame: Frame) -> np.ndarray:
        if reader.extractor.input_key == "material_points":
            return reader.roi_features(reader.reading(None, frame.material_points))
        return reader.roi_features(reader.subset_keypoints(frame.cloud, probe_resamples, frame.pixels).mean(axis=0))

    def state(iteration: int, singular: np.ndarray | None = None) -> DescentStep:
        frame = current["frame"]
        extremes = (float(singular[0]), float(singular[-1])) if singular is not None else (np.nan, np.nan)
        return DescentStep(iteration, float(np.linalg.norm(perceived(frame) - target)),
                           float(np.linalg.norm(frame.roi - current["target"])), *extremes)

    steps = [state(-1)]
    for iteration in range(iterations):
        jacobian = central_jacobian(probe_joints(current["frame"], 0, probe_steps, speed, step), perceived)
        q_dot = -damped_pinv(jacobian, damping) @ (perceived(current["frame"]) - target) / (
            move_steps * task.control_timestep)
        q_dot *= min(1.0, speed / np.abs(q_dot).max())
        for _ in range(move_steps):
            step(q_dot)
        steps.append(state(iteration, np.linalg.svd(jacobian, compute_uv=False)))
    return steps


def _checked(result: tuple) -> tuple:
    """An env step's result, or :class:`FemFailure` if its FEM solve failed (never a silent bad frame)."""
    failure = fem_failure(result[-1])
    if failure is not None:
        raise FemFailure(f"FEM failure during the feature descent: {failure}")
    return result
