"""Reachable targets: TCP poses offset from the start, turned into joint configurations by IK.

:func:`draw_stage_target` is how every env draws a stage's target (the ManiSkill env and the batched env call
it with their own IK and FEM): the sampling, the order of the draws and the redraw rule live here only. Each
arm's inverse kinematics in the ManiSkill env uses SAPIEN's Pinocchio model of the articulation (damped Newton
on the TCP pose, :class:`ArmIK`), started from the start configuration so the solution stays on the same IK
branch.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
import sapien
from transforms3d.euler import euler2quat
from transforms3d.quaternions import qmult

from dom_tasks.agents import UR3
from dom_tasks.softbody import SolveStatus
from dom_tasks.tasks.spec import StageSpec

Reach = Callable[[Sequence[tuple[np.ndarray, float]]], tuple[np.ndarray, np.ndarray]]
"""Per-arm (offset (3,) m, yaw rad) samples -> joint targets (12,) rad and TCP poses (2, 7); ValueError if IK
cannot reach them."""
Settle = Callable[[np.ndarray, np.ndarray], SolveStatus]
"""(joint targets (12,) rad, TCP poses (2, 7)) -> the FEM's solve of the sponge's equilibrium there."""


class DrawnTarget(NamedTuple):
    """A stage target that :func:`draw_stage_target` accepted: joint targets ``qpos`` (12,) rad, TCP ``poses``
    (2, 7) (the sponge is at its equilibrium there when it returns) and ``redraws``, the draws refused before."""

    qpos: np.ndarray
    poses: np.ndarray
    redraws: int


def reach_offsets(samples: Sequence[tuple[np.ndarray, float]], start_poses: Sequence[sapien.Pose],
                  solve: Callable[[list[sapien.Pose]], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The :data:`Reach` of an env: each arm's start TCP pose (left, right) moved by its (offset, yaw) sample
    (:func:`offset_pose`), and the joint targets (12,) rad that ``solve`` (the env's IK; ValueError if
    unreachable) finds for the two target poses; returns them and the TCP poses (2, 7)."""
    targets = [offset_pose(pose, offset, yaw) for pose, (offset, yaw) in zip(start_poses, samples, strict=True)]
    qpos = solve(targets)
    return qpos, np.stack([np.concatenate([target.p, target.q]) for target in targets])


def draw_stage_target(stage: StageSpec, rng: np.random.RandomState, scale: float, reach: Reach, settle: Settle,
                      attempts: int) -> DrawnTarget:
    """Sample the stage's per-arm TCP offsets (left, then right: :meth:`TcpOffsetRange.sample
    <dom_tasks.tasks.spec.TcpOffsetRange.sample>` times ``scale``), turn them into joint targets with
    ``reach`` and settle the sponge there with ``settle``. A sample that ``reach`` cannot reach (ValueError)
    or where the FEM finds no equilibrium is drawn again (``settle`` leaves the sponge as it was then), up to
    ``attempts`` times; RuntimeError, with every draw's reason, after that."""
    failures = []
    for _ in range(attempts):
        samples = [offsets.sample(rng, scale) for offsets in (stage.left, stage.right)]
        try:
            qpos, poses = reach(samples)
        except ValueError as err:
            failures.append(str(err))
            continue
        status = settle(qpos, poses)
        if status.converged.all():
            return DrawnTarget(qpos, poses, len(failures))
        failures.append(f"no FEM equilibrium: {status.message}")
    raise RuntimeError(f"no reachable {stage.name} target in {attempts} draws: {failures}")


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
