"""Kinematic arms: the two UR3s of ``num_envs`` envs as joint positions integrated from joint-velocity commands.

Public API: :class:`KinematicArms` (``check``, ``step``, ``reset``, ``q``, ``tcp_poses``) and
:class:`ArmStep` (what a step clipped and where it met a joint limit).

A step does what the ManiSkill env's velocity drives are asked to do (``pd_joint_vel``,
:class:`~dom_tasks.agents.joint_velocity.ClippedJointVelController`): the float32 command is clipped to the
speed limit in float32, and the joints move by that velocity times the control period, ``q <- q + v dt``
(float64). PhysX's drives do not track their targets exactly: a new target is reached in ~0.2-5 ms
(damping-only drives on the links' inertia), and under a held command each joint then runs up to ~1 % off
it, by an amount that depends on how all the joints move (measured: with every joint at the same speed all
run 1.0014 times it; along the scripted line to a target, single joints 0.8-1.1 % off; the links' damping
of 0.05 /s and their inertia couple the joints, a likely cause, not a verified one). So the ManiSkill env's
joints trail or lead this integral by up to a few 1e-4 rad over tens of steps (``tests/test_batched_env.py``
measures it); forward kinematics of the same joint positions agrees with PhysX's TCP poses to 1e-6 m. A
joint that would pass its position limit stops at it, and the component is counted.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from dom_tasks.agents.dual_arm import CheckedAction, DualArmLayout, check_flat_action
from dom_tasks.batched.kinematics import JOINT_LIMITS, DualArmKinematics
from dom_tasks.common.joints import NUM_JOINTS

ACTION_KEYS = ["ur3-0", "ur3-1"]
"""The arms' action keys (ManiSkill's agent uids), left then right: a dict action uses them."""


class ArmStep(NamedTuple):
    """What :meth:`KinematicArms.step` did, per env: ``clipped`` (E,) int64, the command's components beyond
    the speed limit (clipped), and ``at_limit`` (E,) int64, the joints stopped at a position limit."""

    clipped: torch.Tensor
    at_limit: torch.Tensor


class KinematicArms:
    """Joint positions (E, 12) rad of both arms in ``num_envs`` envs, left arm first.

    Args:
        layout: where the bases stand (:class:`~dom_tasks.agents.dual_arm.DualArmLayout`).
        num_envs: E.
        speed_clip: rad/s, every joint's speed limit (``joint_speed_clip``).
        control_freq: Hz; a step lasts ``1 / control_freq`` s.
        device: torch device of :attr:`q` and the poses.

    Attributes:
        q: (E, 12) float64 joint positions, rad.
        kinematics: the :class:`~dom_tasks.batched.kinematics.DualArmKinematics` of the layout.
    """

    def __init__(self, layout: DualArmLayout, num_envs: int, speed_clip: float, control_freq: int,
                 device: torch.device | str = "cpu"):
        self.num_envs, self.device, self.dt = num_envs, torch.device(device), 1.0 / control_freq
        self.kinematics = DualArmKinematics(layout.base_poses(), self.device)
        self.low = np.full(NUM_JOINTS, -speed_clip, dtype=np.float32)
        self.high = np.full(NUM_JOINTS, speed_clip, dtype=np.float32)
        self.q = torch.zeros((num_envs, NUM_JOINTS), dtype=torch.float64, device=self.device)
        self._limits = JOINT_LIMITS.to(self.device)

    def check(self, action) -> CheckedAction:
        """``action`` validated as the ManiSkill env validates its own
        (:func:`~dom_tasks.agents.dual_arm.check_action`): (E, 12) or (12,) rad/s (the latter for every env),
        or ``{"ur3-0": ..., "ur3-1": ...}``; TypeError or ValueError (wrong type, shape, keys, NaN or inf,
        absurdly large) before anything moves."""
        return check_flat_action(action, ACTION_KEYS, self.num_envs, self.low, self.high, "rad/s")

    def step(self, checked: CheckedAction, active: torch.Tensor | None = None) -> ArmStep:
        """Move the joints of the ``active`` (E,) bool envs (default all) by the clipped command for one control
        period; the others keep their positions (their counts are zero)."""
        velocity = torch.clamp(checked.flat, torch.from_numpy(self.low), torch.from_numpy(self.high))
        moved = self.q + velocity.to(device=self.device, dtype=torch.float64) * self.dt
        stopped = moved.abs() > self._limits
        moved = torch.clamp(moved, -self._limits, self._limits)
        active = torch.ones(self.num_envs, dtype=torch.bool, device=self.device) if active is None else active
        self.q = torch.where(active[:, None], moved, self.q)
        return ArmStep(torch.where(active.cpu(), checked.beyond_per_env, 0),
                       torch.where(active, stopped.sum(dim=1), 0).cpu())

    def reset(self, env_ids: torch.Tensor, q: torch.Tensor) -> None:
        """Put envs ``env_ids`` at joint positions ``q`` ((12,) or (len(env_ids), 12)) rad."""
        self.q[env_ids] = q.to(device=self.device, dtype=torch.float64)

    def tcp_poses(self) -> torch.Tensor:
        """(E, 2, 7) float64 world TCP poses now (position m, quaternion wxyz), left then right."""
        return self.kinematics.tcp_poses(self.q)
