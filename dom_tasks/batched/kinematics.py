"""Forward kinematics of the two facing UR3s, batched in torch: joint positions (E, 12) -> TCP poses (E, 2, 7).

Public API: :class:`DualArmKinematics` (``tcp_poses(q)``, the TCPs' geometric Jacobians ``tcp_jacobians(q)``,
and ``solve_ik``, damped least squares on them, for the targets' joint configurations). The chain is
:data:`~dom_tasks.agents.ur3_model.UR3_DH` as the generated URDF builds it (see :mod:`dom_tasks.agents.ur3_model`):
``tcp`` in ``base_link`` is ``Rz(pi) * prod_i Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i) * T(CLAMP.tcp_offset)``, and each
arm's ``base_link`` stands where :class:`~dom_tasks.agents.dual_arm.DualArmLayout` puts it. Poses are (x, y, z, qw,
qx, qy, qz): metres and a unit quaternion (w, x, y, z), the layout of ManiSkill's ``tcp_poses`` and the FEM's grasp
poses.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from dom_tasks.agents.ur3_model import CLAMP, UR3_DH
from dom_tasks.common.joints import ARM_DOF, NUM_JOINTS


def _matrix(rotation: np.ndarray, translation) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rotation, translation
    return out


def _rz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def matrix_to_quaternion(rotation: torch.Tensor) -> torch.Tensor:
    """Unit quaternions (..., 4) wxyz, w >= 0, of rotation matrices (..., 3, 3) (Shepperd's method: the
    largest of the four candidate components is taken from the diagonal, the others from the off-diagonal
    entries, so it is accurate for every rotation)."""
    m = rotation
    trace = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    candidates = torch.stack([1 + trace, 1 + 2 * m[..., 0, 0] - trace, 1 + 2 * m[..., 1, 1] - trace,
                              1 + 2 * m[..., 2, 2] - trace], dim=-1)  # 4 q_k^2
    best = candidates.argmax(dim=-1, keepdim=True)
    w_terms = torch.stack([candidates[..., 0], m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                           m[..., 1, 0] - m[..., 0, 1]], dim=-1)
    x_terms = torch.stack([m[..., 2, 1] - m[..., 1, 2], candidates[..., 1], m[..., 0, 1] + m[..., 1, 0],
                           m[..., 0, 2] + m[..., 2, 0]], dim=-1)
    y_terms = torch.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0], candidates[..., 2],
                           m[..., 1, 2] + m[..., 2, 1]], dim=-1)
    z_terms = torch.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1],
                           candidates[..., 3]], dim=-1)
    rows = torch.stack([w_terms, x_terms, y_terms, z_terms], dim=-2)  # row k: 4 q_k q_j
    quat = torch.gather(rows, -2, best[..., None].expand(*best.shape[:-1], 1, 4)).squeeze(-2)
    quat = quat / (2 * torch.sqrt(torch.gather(candidates, -1, best)))
    quat = quat / torch.linalg.norm(quat, dim=-1, keepdim=True)
    return torch.where(quat[..., :1] < 0, -quat, quat)


class DualArmKinematics:
    """The TCP poses of both arms, left then right, for batches of joint positions.

    Args:
        base_poses: the arms' ``base_link`` world poses, left then right (``DualArmLayout.base_poses()``:
            anything with ``.p`` (3,) m and ``.q`` (4,) wxyz).
        device: torch device of the inputs and outputs.

    Attributes:
        device: as given. Computation is float64.
    """

    def __init__(self, base_poses, device: torch.device | str = "cpu"):
        self.device = torch.device(device)
        flip = _matrix(_rz(np.pi), np.zeros(3))  # base_link -> base_link_inertia (the DH base frame)
        bases = np.stack([_matrix(quaternion_matrix(torch.as_tensor(np.asarray(pose.q, dtype=np.float64))).numpy(),
                                   pose.p) @ flip for pose in base_poses])
        self._bases = torch.as_tensor(bases, dtype=torch.float64, device=self.device)  # (2, 4, 4)
        # per joint, the constant part Tz(d) Tx(a) Rx(alpha) after Rz(q)
        links = []
        for joint in UR3_DH:
            c, s = np.cos(joint.alpha), np.sin(joint.alpha)
            links.append(_matrix(np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]), (joint.a, 0.0, joint.d)))
        self._links = torch.as_tensor(np.stack(links), dtype=torch.float64, device=self.device)  # (6, 4, 4)
        self._tcp = torch.as_tensor(_matrix(np.eye(3), CLAMP.tcp_offset), dtype=torch.float64, device=self.device)

    def tcp_matrices(self, q: torch.Tensor) -> torch.Tensor:
        """(E, 2, 4, 4) float64 world TCP transforms for joint positions ``q`` (E, 12) rad."""
        return self._chain(q)[2]

    def tcp_poses(self, q: torch.Tensor) -> torch.Tensor:
        """(E, 2, 7) float64 world TCP poses (position m, quaternion wxyz with w >= 0) for ``q`` (E, 12) rad."""
        return matrix_pose(self.tcp_matrices(q))

    def tcp_jacobians(self, q: torch.Tensor) -> torch.Tensor:
        """(E, 2, 6, 6) float64 geometric Jacobians of the TCPs at joint positions ``q`` (E, 12) rad: arm a's
        (rows) TCP twist, world frame, at the TCP's origin (linear velocity m/s, then angular velocity rad/s)
        per unit velocity of its own six joints (columns, rad/s). An arm's joints move its own TCP only."""
        axes, origins, tcp = self._chain(q)
        return _geometric_jacobian(axes, origins, tcp)

    def solve_ik(self, targets: torch.Tensor, start: torch.Tensor, iterations: int = 100,
                 tolerance: float = 1e-5) -> IKResult:
        """Joint positions reaching world TCP poses ``targets`` (E, 2, 7), started from ``start`` (E, 12) rad so
        that the solution stays on the start's IK branch: damped least squares (Levenberg-Marquardt, damping
        1e-6) on the geometric Jacobian, all arms at once, until the pose error is below 1e-12 or after
        ``iterations`` steps. ``reached`` is what :class:`~dom_tasks.tasks.targets.ArmIK` accepts: error norm
        (position m and rotation vector rad together) within ``tolerance`` and every joint within its limits."""
        targets = targets.to(device=self.device, dtype=torch.float64)
        target_rotation = quaternion_matrix(targets[..., 3:])
        q = start.to(device=self.device, dtype=torch.float64).clone()
        eye = torch.eye(6, dtype=torch.float64, device=self.device)
        for _ in range(iterations):
            axes, origins, tcp = self._chain(q)
            error = pose_error(targets[..., :3], target_rotation, tcp)  # (E, 2, 6)
            if float(torch.linalg.norm(error, dim=-1).max()) < 1e-12:
                break
            jacobian = _geometric_jacobian(axes, origins, tcp)
            step = jacobian.transpose(-1, -2) @ torch.linalg.solve(
                jacobian @ jacobian.transpose(-1, -2) + 1e-6 * eye, error[..., None])
            q = q + step[..., 0].reshape(q.shape)
        error = torch.linalg.norm(pose_error(targets[..., :3], target_rotation, self.tcp_matrices(q)), dim=-1)
        inside = (q.abs() <= JOINT_LIMITS.to(self.device)).reshape(-1, 2, ARM_DOF).all(dim=-1)
        return IKResult(q, error, (error <= tolerance) & inside)

    def _chain(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Joint axes (E, 2, 6, 3) and origins (E, 2, 6, 3) in the world, and the TCP transforms (E, 2, 4, 4)."""
        if q.ndim != 2 or q.shape[-1] != NUM_JOINTS:
            raise ValueError(f"q must have shape (num_envs, {NUM_JOINTS}), got {tuple(q.shape)}")
        q = q.to(device=self.device, dtype=torch.float64).reshape(-1, 2, ARM_DOF)
        c, s = torch.cos(q), torch.sin(q)
        zero, one = torch.zeros_like(q), torch.ones_like(q)
        rz = torch.stack([c, -s, zero, zero, s, c, zero, zero, zero, zero, one, zero, zero, zero, zero, one],
                         dim=-1).reshape(*q.shape, 4, 4)
        joints = rz @ self._links  # (E, 2, 6, 4, 4)
        frame = self._bases.expand(q.shape[0], 2, 4, 4)
        frames = []
        for index in range(ARM_DOF):
            frames.append(frame)  # joint index turns about this frame's z axis
            frame = frame @ joints[:, :, index]
        frames = torch.stack(frames, dim=2)
        return frames[..., :3, 2], frames[..., :3, 3], frame @ self._tcp


def _geometric_jacobian(axes: torch.Tensor, origins: torch.Tensor, tcp: torch.Tensor) -> torch.Tensor:
    """(E, 2, 6 rows, 6 joints): [z_i x (p_tcp - o_i); z_i] per joint i, of :meth:`DualArmKinematics._chain`'s
    joint axes, origins and TCP transforms."""
    return torch.cat([torch.linalg.cross(axes, tcp[..., None, :3, 3] - origins, dim=-1), axes],
                     dim=-1).transpose(-1, -2)


JOINT_LIMITS = torch.tensor([joint.position_limit for joint in UR3_DH] * 2, dtype=torch.float64)
"""(12,) rad: each joint moves within +- its limit (the URDF's, which PhysX enforces)."""


class IKResult(NamedTuple):
    """:meth:`DualArmKinematics.solve_ik`'s answer: ``q`` (E, 12) rad, per arm the final pose ``error`` (E, 2)
    and whether it ``reached`` (E, 2) bool its target."""

    q: torch.Tensor
    error: torch.Tensor
    reached: torch.Tensor


def matrix_pose(matrices: torch.Tensor) -> torch.Tensor:
    """(..., 7) poses (position, quaternion wxyz with w >= 0) of transforms (..., 4, 4)."""
    return torch.cat([matrices[..., :3, 3], matrix_to_quaternion(matrices[..., :3, :3])], dim=-1)


def quaternion_matrix(quat: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) wxyz."""
    w, x, y, z = quat.unbind(-1)
    return torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
                       dim=-1).reshape(*quat.shape[:-1], 3, 3)


def pose_error(target_position: torch.Tensor, target_rotation: torch.Tensor, current: torch.Tensor) -> torch.Tensor:
    """(..., 6): the position error (m) and the world rotation vector (rad) taking ``current`` (..., 4, 4) to
    the target (position (..., 3), rotation (..., 3, 3))."""
    delta = matrix_to_quaternion(target_rotation @ current[..., :3, :3].transpose(-1, -2))
    sine = torch.linalg.norm(delta[..., 1:], dim=-1, keepdim=True)
    angle = 2 * torch.atan2(sine, delta[..., :1])
    scale = torch.where(sine > 1e-12, angle / sine.clamp_min(1e-300), torch.full_like(sine, 2.0))
    return torch.cat([target_position - current[..., :3, 3], scale * delta[..., 1:]], dim=-1)
