"""The model of a soft-body simulation: everything that stays constant over an episode.

A :class:`SoftBodyModel` holds the rest mesh and what is derived from it (rest shapes, volumes, lumped
masses, the Hessian's sparsity pattern), the material, gravity, the static obstacles, the grasps' node sets
and the number of envs, all on one Warp device. Its :meth:`~SoftBodyModel.state` makes the
:class:`~dom_tasks.softbody.state.SoftBodyState` that a
:class:`~dom_tasks.softbody.solver.QuasiStaticSolver` advances. Units: metres, kilograms, newtons, joules.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from dom_tasks.common.checks import require_integer
from dom_tasks.softbody.contact import ContactSet, Obstacle
from dom_tasks.softbody.grasps import GraspSet
from dom_tasks.softbody.material import NeoHookeanMaterial
from dom_tasks.softbody.mesh import TetMesh
from dom_tasks.softbody.sparsity import build_hessian_pattern
from dom_tasks.softbody.state import SoftBodyState


class SoftBodyModel:
    """``num_envs`` copies of a soft body, its material, grasps and obstacles on a Warp device.

    Args:
        mesh: the rest mesh (its vertices are the material coordinates and the rest positions).
        material: elastic constants and density.
        device: Warp device, "cpu" or "cuda:N".
        num_envs: number of independent copies.
        gravity: (3,) m/s^2.
        obstacles: static :class:`~dom_tasks.softbody.contact.TablePlane` / ``StaticBox`` contacts.
        contact_stiffness: penalty stiffness per surface node, N/m; None: 20 E h (E Young's modulus, h the
            mean edge length).

    Attributes (besides the arguments; Warp arrays on ``device``):
        num_nodes, num_tets: N and M of the mesh.
        rest_positions: (N, 3) float64 rest node positions, metres.
        tets: (M,) vec4i node ids; dm_inv: (M,) mat33d inverse rest edge matrices, 1/m; rest_volume: (M,)
            float64, m^3; mass: (N,) float64 lumped node masses, kg.
        gravity: vec3d, m/s^2; snh_constants: the Stable Neo-Hookean (mu, lambda, alpha) as wp.float64.
        contact_stiffness: N/m; contacts: the packed obstacles; surface_nodes: (S,) int32 surface node ids.
        min_edge_length: shortest rest edge, m.
        energy_tolerance: J; total energies closer than this are equal to round-off (the elastic sum
            cancels near rest).
        pattern: the Hessian's :class:`~dom_tasks.softbody.sparsity.HessianPattern` (its matrix values are
            the solvers' work space).
        grasps: the :class:`~dom_tasks.softbody.grasps.GraspSet`.
    """

    def __init__(self, mesh: TetMesh, material: NeoHookeanMaterial | None = None, device: str = "cpu",
                 num_envs: int = 1, gravity=(0.0, 0.0, -9.81), obstacles: tuple[Obstacle, ...] = (),
                 contact_stiffness: float | None = None):
        require_integer("num_envs", num_envs, 1)
        wp.init()
        self.mesh = mesh
        self.material = material or NeoHookeanMaterial()
        self.device = dev = wp.get_device(device)
        self.num_envs, self.num_nodes, self.num_tets = int(num_envs), mesh.num_nodes, mesh.num_tets
        gravity = np.asarray(gravity, dtype=np.float64)
        if gravity.shape != (3,) or not np.all(np.isfinite(gravity)):
            raise ValueError(f"gravity must be 3 finite numbers (m/s^2), got {gravity.tolist()}")
        self.gravity = wp.vec3d(*gravity)
        self.snh_constants = tuple(wp.float64(v) for v in self.material.stable_neo_hookean)

        rest = mesh.vertices.astype(np.float64)
        tets = mesh.tets.astype(np.int64)
        edges = np.stack([rest[tets[:, k]] - rest[tets[:, 0]] for k in (1, 2, 3)], axis=2)  # (M, 3, 3)
        volumes = np.linalg.det(edges) / 6.0
        mass = np.zeros(self.num_nodes)
        np.add.at(mass, tets.ravel(), np.repeat(self.material.density * volumes / 4.0, 4))
        pairs = tets[:, [0, 0, 0, 1, 1, 2]], tets[:, [1, 2, 3, 2, 3, 3]]
        edge_lengths = np.linalg.norm(rest[pairs[0]] - rest[pairs[1]], axis=-1)
        self.min_edge_length = float(edge_lengths.min())
        stiffness = contact_stiffness or 20.0 * self.material.youngs_modulus * edge_lengths.mean()
        self.contact_stiffness = float(stiffness)
        self.energy_tolerance = 1e-11 * self.material.stable_neo_hookean[0] * volumes.sum()

        self.rest_positions = rest
        self.tets = wp.array(mesh.tets, dtype=wp.vec4i, device=dev)
        self.dm_inv = wp.array(np.linalg.inv(edges), dtype=wp.mat33d, device=dev)
        self.rest_volume = wp.array(volumes, dtype=wp.float64, device=dev)
        self.mass = wp.array(mass, dtype=wp.float64, device=dev)
        self.pattern = build_hessian_pattern(mesh.tets, self.num_nodes, self.num_envs, dev)
        self.contacts = ContactSet(obstacles, dev)
        self.surface_nodes = wp.array(mesh.surface_node_ids, dtype=wp.int32, device=dev)
        self.grasps = GraspSet(self.num_envs, self.num_nodes, dev)

    @property
    def num_grasps(self) -> int:
        return len(self.grasps)

    def state(self) -> SoftBodyState:
        """A new state: every env at the rest positions, the grasps at their initial poses."""
        x = wp.array(np.tile(self.rest_positions, (self.num_envs, 1)), dtype=wp.vec3d, device=self.device)
        return SoftBodyState(self, x, self.grasps.initial_poses.copy())

    def add_grasp(self, node_ids, frame_pose, state: SoftBodyState) -> int:
        """Attach nodes ``node_ids`` (K_g,) rigidly to a grasp frame now at ``frame_pose`` ((7,) for every
        env, or (num_envs, 7)), the nodes keeping their positions in ``state`` relative to the frame; the
        pose becomes the grasp's column of ``state.grasp_poses`` (states made earlier lack it: add grasps
        before copying states). Returns the grasp index."""
        index = self.grasps.add(node_ids, frame_pose, state.positions())
        state.grasp_poses = np.concatenate([state.grasp_poses, self.grasps.initial_poses[:, index:]], axis=1)
        return index
