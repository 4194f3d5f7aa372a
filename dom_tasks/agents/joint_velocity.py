"""A joint-velocity controller whose action is in rad/s and is clipped to a speed limit.

ManiSkill's ``PDJointVelController`` either rescales a normalised action in [-1, 1] or passes a raw action
through unclipped. The paper commands joint speeds in rad/s, saturated at the robot's speed limit (0.03
rad/s), so :class:`ClippedJointVelController` takes rad/s, clips each joint to ``[lower, upper]`` and drives
it with a damping-only (velocity) drive. On reset the velocity targets go back to zero, so a reset robot
holds still until it is commanded.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from mani_skill.agents.controllers.pd_joint_vel import PDJointVelController, PDJointVelControllerConfig


class ClippedJointVelController(PDJointVelController):
    """Velocity drive; action (num_envs, n_joints) rad/s, clipped to the action space bounds."""

    config: ClippedJointVelControllerConfig

    def _preprocess_action(self, action: torch.Tensor) -> torch.Tensor:
        action = super()._preprocess_action(action)
        low = torch.as_tensor(self.single_action_space.low, dtype=action.dtype, device=action.device)
        high = torch.as_tensor(self.single_action_space.high, dtype=action.dtype, device=action.device)
        return torch.clamp(action, low, high)

    def reset(self):
        super().reset()
        # One row, broadcast over the envs being reset (GPU) or read as env 0 (CPU).
        zeros = torch.zeros((1, len(self.joints)), device=self.device)
        self.articulation.set_joint_drive_velocity_targets(zeros, self.joints, self.active_joint_indices)


@dataclass
class ClippedJointVelControllerConfig(PDJointVelControllerConfig):
    """``lower``/``upper``: speed bounds (rad/s); ``damping``: drive gain (N m s/rad); ``force_limit``: N m."""

    normalize_action: bool = False
    controller_cls = ClippedJointVelController

    def __post_init__(self):
        if self.normalize_action:
            raise ValueError("ClippedJointVelControllerConfig takes rad/s; normalize_action must be False")
