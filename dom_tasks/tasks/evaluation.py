"""How a sponge task scores a state: the ROI error, the ground-truth stage switch and the dense reward.

Plain functions over arrays with any leading batch dimensions, called by the task core
(:class:`~dom_tasks.tasks.core.TaskCore`) that both envs own, the ManiSkill env's (one env) and the batched
env's (``num_envs``), so that both score a state the same way.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch


class RoiError(NamedTuple):
    """``error`` (..., roi_size, 3) m, the ROI material points minus their target, and ``norm`` (...) m, the
    norm of each env's whole error (of its ``3 * roi_size`` features)."""

    error: np.ndarray
    norm: np.ndarray


def roi_error(points: np.ndarray, target_points: np.ndarray, roi: np.ndarray) -> RoiError:
    """The ROI error of material points ``points`` (..., M, 3) m against ``target_points`` (..., M, 3);
    ``roi`` indexes the M points. Each norm is ``np.linalg.norm`` of that env's error (float32 in, float32 out)."""
    error = points[..., roi, :] - target_points[..., roi, :]
    flat = error.reshape(-1, error.shape[-2] * error.shape[-1])
    norm = np.array([np.linalg.norm(row) for row in flat], dtype=error.dtype).reshape(error.shape[:-2])
    return RoiError(error, norm)


def switches_stage(stage_switch: str, stage, num_stages: int, error_norm, threshold: float):
    """Whether the env moves on to the next stage after a converged step (bool, or (E,) bool): only with
    ``stage_switch == "ground_truth"``, not in the last stage, and when the ROI error norm (m) is below the
    task's ``threshold``."""
    return (stage_switch == "ground_truth") & (np.asarray(stage) + 1 < num_stages) & (np.asarray(error_norm)
                                                                                        < threshold)


def dense_reward(error_norm: torch.Tensor, success: torch.Tensor, success_bonus: float) -> torch.Tensor:
    """Minus the feature error norm (m), plus ``success_bonus`` on success; float32, per env."""
    return -error_norm.float() + success_bonus * success.float()
