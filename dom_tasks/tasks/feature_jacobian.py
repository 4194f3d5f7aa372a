"""A sponge task's deformation Jacobian: d material points / d joint positions at the current equilibrium, and
its ROI features' rows; one implementation for the ManiSkill env and the batched env.

Public API: :class:`SpongeJacobian` (``material(q, envs)``, ``features(q, envs)``) and
:func:`material_jacobian` (the chain rule of one state).

The chain: joint positions q (E, 12) rad, left arm first (the envs' joint-velocity action's order) -> each
arm's TCP twist through its geometric Jacobian (6 x 6, :meth:`DualArmKinematics.tcp_jacobians
<dom_tasks.batched.kinematics.DualArmKinematics.tcp_jacobians>`; arm a's joints move TCP a only) -> the grasp
frames, which are the TCPs (both envs add grasp a at arm a's TCP pose and solve at the TCP poses, no offset) ->
the sponge's nodes (:class:`~dom_tasks.softbody.jacobian.EquilibriumJacobian`: d node positions / d grasp
twists, the exact Hessian at the equilibrium) -> the material points, fixed barycentric combinations of their
tets' nodes (:class:`~dom_tasks.tasks.material_points.MaterialPoints`). Rows 3 p + c: material point p, axis c
(x, y, z), as ``info["material_points"].reshape(-1)``; the features' rows are those of the task's ROI points, in
``info["features"]``'s order. Units: m/rad.
"""

from __future__ import annotations

import numpy as np
import torch

from dom_tasks.softbody import SoftBodySim
from dom_tasks.softbody.jacobian import EquilibriumJacobian
from dom_tasks.tasks.material_points import MaterialPoints

NUM_ARMS = 2
ARM_DOF = 6


class SpongeJacobian:
    """The deformation Jacobians of a task's sponge (see the module docstring).

    Args:
        sim: the task's FEM, its grasps added at the arms' TCPs, arm a's as grasp a.
        kinematics: the arms' kinematics (anything with ``tcp_jacobians(q) -> (E, 2, 6, 6)``, e.g.
            :class:`~dom_tasks.batched.kinematics.DualArmKinematics`).
        points: the task's material points (M of them).
        roi: (R,) indices into the material points: the features' points.

    Attributes:
        sim, kinematics, points, roi: as given; equilibrium: the sim's
            :class:`~dom_tasks.softbody.jacobian.EquilibriumJacobian`.
    """

    def __init__(self, sim: SoftBodySim, kinematics, points: MaterialPoints, roi: np.ndarray):
        if sim.num_grasps != NUM_ARMS:
            raise ValueError(f"the sponge must have one grasp per arm ({NUM_ARMS}), it has {sim.num_grasps}")
        self.sim, self.kinematics, self.points, self.roi = sim, kinematics, points, np.asarray(roi)
        self.equilibrium = EquilibriumJacobian(sim.model)

    def material(self, q: torch.Tensor, envs=None) -> np.ndarray:
        """(E', 3 M, 12) float64 m/rad: d material points / d joint positions of the ``envs`` (indices, default
        all), whose joints are at ``q`` (E', 12) rad. Errors: :meth:`EquilibriumJacobian.node_jacobian
        <dom_tasks.softbody.jacobian.EquilibriumJacobian.node_jacobian>`'s."""
        nodes = self.equilibrium.node_jacobian(self.sim.state, envs)
        tcp = self.kinematics.tcp_jacobians(torch.as_tensor(q, dtype=torch.float64)).cpu().numpy()
        return material_jacobian(nodes, tcp, self.points)

    def features(self, q: torch.Tensor, envs=None) -> np.ndarray:
        """(E', 3 R, 12) float64 m/rad: the ROI features' rows of :meth:`material`."""
        rows = (3 * self.roi[:, None] + np.arange(3)).reshape(-1)
        return self.material(q, envs)[:, rows]


def material_jacobian(node_jacobian: np.ndarray, tcp_jacobians: np.ndarray, points: MaterialPoints) -> np.ndarray:
    """(E, 3 M, 12) m/rad: d material points / d joint positions from ``node_jacobian`` (E, N, 3, 12), d node
    positions / d grasp twists (grasp a's twist at columns 6 a .. 6 a + 5), and ``tcp_jacobians`` (E, 2, 6, 6),
    each arm's TCP twist per unit joint velocity (arm a's joints at columns 6 a .. 6 a + 5 of the result)."""
    twists = np.einsum("epkcj,pk->epcj", node_jacobian[:, points.nodes], points.weights)  # (E, M, 3, 12)
    joints = [twists[..., ARM_DOF * a:ARM_DOF * (a + 1)] @ tcp_jacobians[:, a, None] for a in range(NUM_ARMS)]
    return np.concatenate(joints, axis=-1).reshape(len(twists), -1, ARM_DOF * NUM_ARMS)
