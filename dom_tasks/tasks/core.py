"""The task core: a sponge task's contract over E envs, written once for both envs.

Public API: :class:`TaskCore` (the options, the episode counters, the stage switch and the evaluation of a
state) and :class:`TaskEvaluation` (what an evaluation gives: the task's ``info`` entries).

:class:`~dom_tasks.tasks.sponge_env.SpongeTaskEnv` owns a core of one env (ManiSkill's batch of one),
:class:`~dom_tasks.batched.env.BatchedSpongeEnv` one of ``num_envs``; both delegate to it what a task is: its
options, how episodes are counted (the stage, the clipped action components, the failed FEM solve that ended an
episode), when a stage is over, how a state is scored (success, fail, the ROI errors and features) and rewarded.
Each env keeps what differs between them: the simulation (PhysX or kinematic arms, the FEM), its targets and
how it draws them, its step clock (ManiSkill's ``elapsed_steps`` or the batched env's), its observations and the
wording of its refusals. Counters are (E,) int64 CPU tensors; points are float32 numpy arrays, m. An error norm
is compared with the task's ``success_threshold`` (a Python float, m) in float64, exactly (NumPy would round the
threshold to float32 for a float32 norm).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import torch

from dom_tasks.tasks.evaluation import dense_reward, roi_error, switches_stage
from dom_tasks.tasks.options import SpongeTaskOptions
from dom_tasks.tasks.spec import SpongeTaskSpec

TaskCheck = Callable[[int], bool]
"""A task's own success condition on top of the features (Task A: the marker is seen): env index -> whether it
holds; asked only for the envs whose last stage's features are reached."""


@dataclass(frozen=True)
class TaskEvaluation:
    """A task's score of the state of E envs: the task's ``info`` entries, each (E, ...) on the CPU.

    Attributes:
        stage: (E,) int64, the current stage.
        error_norm: (E,) float32 m, the norm of the ROI error against the stage's target.
        axis_error: (E, 3) float32 m, the largest ROI error per axis.
        stage_success: (E,) bool, the error norm below the task's ``success_threshold``.
        success: (E,) bool, the last stage reached (and the task's own check passed), no failed solve.
        fail: (E,) bool, a failed FEM solve ended the episode (this step or before).
        material_points: (E, M, 3) float32 m.
        features, target_features: (E, 3 * roi_size) float32 m, the ROI material points and their target.
        clipped_actions: (E,) int64, the episode's clipped action components.
    """

    stage: torch.Tensor
    error_norm: torch.Tensor
    axis_error: torch.Tensor
    stage_success: torch.Tensor
    success: torch.Tensor
    fail: torch.Tensor
    material_points: torch.Tensor
    features: torch.Tensor
    target_features: torch.Tensor
    clipped_actions: torch.Tensor

    def info(self, arms: Mapping[str, torch.Tensor], counters: Mapping[str, torch.Tensor],
             fem_message: str | list[str]) -> dict:
        """An env's ``info``, in order: the scores (``stage`` ... ``target_features``), the env's ``arms`` entries
        (``q`` (E, 12) rad, ...), ``clipped_actions``, the env's own ``counters``, ``fem_converged`` (E,) bool (not
        ``fail``) and ``fem_message`` (the env's: a str for one env, a list of E str for a batch)."""
        scores = dict(stage=self.stage, error_norm=self.error_norm, axis_error=self.axis_error,
                      stage_success=self.stage_success, success=self.success, fail=self.fail,
                      material_points=self.material_points, features=self.features,
                      target_features=self.target_features)
        return dict(**scores, **arms, clipped_actions=self.clipped_actions, **counters, fem_converged=~self.fail,
                    fem_message=fem_message)


class TaskCore:
    """A sponge task over ``num_envs`` envs (see the module docstring).

    Args:
        spec: the task.
        options: its options (:meth:`SpongeTaskOptions.from_keywords
            <dom_tasks.tasks.options.SpongeTaskOptions.from_keywords>`).
        roi: (roi_size,) indices into the material points (:attr:`TaskGeometry.roi
            <dom_tasks.tasks.placement.TaskGeometry.roi>`).
        success_bonus: the dense reward's bonus on success.
        num_envs: E >= 1.

    Attributes:
        stage, clipped_actions: (E,) int64, each env's current stage and its episode's clipped action
            components.
        fem_failed_at: (E,) int64, the step of the failed FEM solve that ended the env's episode; -1: none.
        fem_messages: per env, that solve's message ("" while the episode goes on).
    """

    def __init__(self, spec: SpongeTaskSpec, options: SpongeTaskOptions, roi: np.ndarray, success_bonus: float,
                 num_envs: int):
        self.spec, self.options, self.roi, self.success_bonus = spec, options, roi, success_bonus
        self.num_envs = num_envs
        self.stage = torch.zeros(num_envs, dtype=torch.int64)
        self.clipped_actions = torch.zeros(num_envs, dtype=torch.int64)
        self.fem_failed_at = torch.full((num_envs,), -1, dtype=torch.int64)
        self.fem_messages = [""] * num_envs

    @property
    def num_stages(self) -> int:
        """The task's number of stages."""
        return len(self.spec.stages)

    # ------------------------------------------------------------------ counters
    def start_episodes(self, envs: torch.Tensor) -> None:
        """New episodes in envs ``envs`` (int64 indices): the first stage, nothing clipped, no failure."""
        self.stage[envs] = 0
        self.clipped_actions[envs] = 0
        self.fem_failed_at[envs] = -1
        for env in envs.tolist():
            self.fem_messages[env] = ""

    def count_clipped(self, clipped: torch.Tensor) -> None:
        """Add a step's clipped action components, (E,) int64, to the episodes' counts."""
        self.clipped_actions += clipped

    def record_failures(self, failed: torch.Tensor, steps: torch.Tensor, message: str) -> None:
        """The episodes of envs ``failed`` ((E,) bool) ended on a failed solve at their ``steps`` ((E,) int),
        with the solver's ``message``."""
        self.fem_failed_at[failed] = steps.to(torch.int64)[failed]
        for env in torch.nonzero(failed)[:, 0].tolist():
            self.fem_messages[env] = message

    def restore_counters(self, env: int, stage: int, clipped_actions: int, fem_failed_at: int,
                         fem_message: str) -> None:
        """Env ``env``'s counters put back (from a saved state)."""
        self.stage[env], self.clipped_actions[env], self.fem_failed_at[env] = stage, clipped_actions, fem_failed_at
        self.fem_messages[env] = fem_message

    def ended_envs(self) -> torch.Tensor:
        """int64 indices of the envs whose episode ended on a failed solve (a further step is refused)."""
        return torch.nonzero(self.fem_failed_at >= 0)[:, 0]

    # ------------------------------------------------------------------ stages
    def stage_targets(self, target_points: np.ndarray) -> np.ndarray:
        """(E, M, 3) each env's target material points of its current stage, out of ``target_points`` (E, stages,
        M, 3) m."""
        return target_points[np.arange(self.num_envs), self.stage.numpy()]

    def switch_stages(self, points: np.ndarray, target_points: np.ndarray, converged: torch.Tensor) -> None:
        """After a step: the envs whose solve ``converged`` ((E,) bool) move on to their next stage where the task's
        stage switch says so (:func:`~dom_tasks.tasks.evaluation.switches_stage`): with ``stage_switch ==
        "ground_truth"``, not in the last stage, the ROI error of ``points`` (E, M, 3) against ``target_points``
        (E, stages, M, 3) below the threshold."""
        _, norm = roi_error(points, self.stage_targets(target_points), self.roi)
        switch = torch.from_numpy(np.asarray(switches_stage(self.options.stage_switch, self.stage.numpy(),
                                                            self.num_stages, norm.astype(np.float64),
                                                            self.spec.success_threshold)))
        self.stage += (switch & converged).long()

    def advance_stage(self, envs: torch.Tensor) -> torch.Tensor:
        """Move envs ``envs`` (int64 indices) to their next stage (what ``stage_switch="perceived"`` leaves to the
        caller). Returns those of ``envs`` already in their last stage; if there are any, no env moves (the env
        refuses the call naming them)."""
        last = self.stage[envs] + 1 >= self.num_stages
        if not last.any():
            self.stage[envs] += 1
        return envs[last]

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, points: np.ndarray, target_points: np.ndarray, failed: torch.Tensor,
                 task_check: TaskCheck | None = None) -> TaskEvaluation:
        """The score of the state with material points ``points`` (E, M, 3) float32 m, the episodes' targets
        ``target_points`` (E, stages, M, 3) float32 m and this step's failed solves ``failed`` ((E,) bool; the
        episodes that ended on one before fail too). ``task_check``: the task's own success condition, asked
        for the envs that succeed on the features (in their last stage, reached, no failed solve)."""
        targets, roi = self.stage_targets(target_points), self.roi
        error, norm = roi_error(points, targets, roi)
        reached = norm.astype(np.float64) < self.spec.success_threshold
        failed = failed | (self.fem_failed_at >= 0)
        success = (~failed & (self.stage == self.num_stages - 1)).numpy() & reached
        if task_check is not None:
            for env in np.flatnonzero(success).tolist():
                success[env] = task_check(env)
        return TaskEvaluation(
            stage=self.stage.clone(), error_norm=torch.from_numpy(norm),
            axis_error=torch.from_numpy(np.abs(error).max(axis=-2)), stage_success=torch.from_numpy(reached),
            success=torch.from_numpy(success), fail=failed, material_points=torch.from_numpy(points),
            features=torch.from_numpy(points[:, roi].reshape(self.num_envs, -1)),
            target_features=torch.from_numpy(targets[:, roi].reshape(self.num_envs, -1)),
            clipped_actions=self.clipped_actions.clone())

    def reward(self, info: Mapping[str, torch.Tensor], normalized: bool = False) -> torch.Tensor:
        """(E,) float32: minus ``info["error_norm"]`` (m) plus :attr:`success_bonus` where ``info["success"]``
        (the ``dense`` reward); over the bonus if ``normalized`` (``normalized_dense``)."""
        reward = dense_reward(info["error_norm"], info["success"], self.success_bonus)
        return reward / self.success_bonus if normalized else reward
