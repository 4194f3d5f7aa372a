"""Reachable targets: TCP poses offset from the start, turned into joint configurations by IK.

Each arm's inverse kinematics uses SAPIEN's Pinocchio model of the articulation (damped Newton on the
TCP pose), started from the start configuration so the solution stays on the same IK branch.
"""

from __future__ import annotations

import numpy as np
import sapien
from transforms3d.euler import euler2quat
from transforms3d.quaternions import qmult

from dom_tasks.agents import UR3


class ArmIK:
    """Inverse kinematics of one UR3's TCP, in world coordinates.

    Args:
        arm: the loaded agent (one env).
        base_pose: world pose of its ``base_link``.
    """

    def __init__(self, arm: UR3, base_pose: sapien.Pose):
        articulation = arm.robot._objs[0]
        self.model = articulation.create_pinocchio_model()
        names = [link.name for link in articulation.get_links()]
        self.tcp_index = next(i for i, name in enumerate(names) if name.endswith(arm.tcp_link_name))
        self.base_pose = base_pose
        self.limits = articulation.get_qlimits()  # (6, 2) rad

    def tcp_pose(self, qpos: np.ndarray) -> sapien.Pose:
        """World TCP pose at joint positions ``qpos (6,)`` rad."""
        self.model.compute_forward_kinematics(np.asarray(qpos, dtype=np.float64))
        return self.base_pose * self.model.get_link_pose(self.tcp_index)

    def solve(self, target: sapien.Pose, start_qpos: np.ndarray, tolerance: float = 1e-5) -> np.ndarray:
        """Joint positions (6,) rad reaching world pose ``target``; ValueError if unreachable."""
        local = self.base_pose.inv() * target
        qpos, ok, error = self.model.compute_inverse_kinematics(
            self.tcp_index, local, initial_qpos=np.asarray(start_qpos, dtype=np.float64), eps=1e-6, max_iterations=1000
        )
        qpos = np.asarray(qpos)
        inside = np.all((qpos >= self.limits[:, 0]) & (qpos <= self.limits[:, 1]))
        if not ok or np.linalg.norm(error) > tolerance or not inside:
            raise ValueError(f"TCP target {target} is unreachable (IK error {np.linalg.norm(error):.2e})")
        return qpos


def offset_pose(pose: sapien.Pose, offset: np.ndarray, yaw: float) -> sapien.Pose:
    """``pose`` moved by ``offset (3,)`` m and turned by ``yaw`` rad about the world z axis."""
    return sapien.Pose(pose.p + np.asarray(offset), qmult(euler2quat(0.0, 0.0, yaw), pose.q))
