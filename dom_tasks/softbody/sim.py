"""Quasi-static soft-body simulation: elastic equilibrium of a tet mesh held by rigid grasps.

:class:`SoftBodySim` is the convenience facade over the model / state / control / solver pieces (as in
NVIDIA Warp's Newton): one :class:`~dom_tasks.softbody.model.SoftBodyModel`, one
:class:`~dom_tasks.softbody.state.SoftBodyState` and one
:class:`~dom_tasks.softbody.solver.QuasiStaticSolver`, reachable as :attr:`SoftBodySim.model`, ``.state``
and ``.solver`` for work that needs them apart (copying or batching states).

Poses are (x, y, z, qw, qx, qy, qz): metres and a unit quaternion in wxyz order (SAPIEN / ManiSkill).
Positions are float64 metres; env e's node i is row (e, i) of :attr:`SoftBodySim.positions`.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from dom_tasks.softbody.contact import Obstacle
from dom_tasks.softbody.control import SoftBodyControl
from dom_tasks.softbody.material import NeoHookeanMaterial
from dom_tasks.softbody.mesh import TetMesh
from dom_tasks.softbody.model import SoftBodyModel
from dom_tasks.softbody.potential import EnergyTerms
from dom_tasks.softbody.settings import SolverSettings
from dom_tasks.softbody.solver import QuasiStaticSolver
from dom_tasks.softbody.status import SolveStatus


class SoftBodySim:
    """Quasi-static FEM of ``num_envs`` copies of a soft body on a Warp device.

    Args:
        mesh: the rest mesh (its vertices are the material coordinates and the initial positions).
        material: elastic constants and density.
        device: Warp device, "cpu" or "cuda:N".
        num_envs: number of independent copies, solved together.
        gravity: (3,) m/s^2.
        obstacles: static :class:`~dom_tasks.softbody.contact.TablePlane` / ``StaticBox`` contacts.
        settings: Newton solver settings (its ``contact_stiffness`` goes to the model).

    Attributes:
        model, state, solver: the pieces.
        mesh, material, settings, device, num_envs, num_nodes, num_tets: as in the model and solver.
    """

    def __init__(self, mesh: TetMesh, material: NeoHookeanMaterial | None = None, device: str = "cpu",
                 num_envs: int = 1, gravity=(0.0, 0.0, -9.81), obstacles: tuple[Obstacle, ...] = (),
                 settings: SolverSettings | None = None):
        settings = settings or SolverSettings()
        self.model = SoftBodyModel(mesh, material, device, num_envs, gravity, obstacles, settings.contact_stiffness)
        self.state = self.model.state()
        self.solver = QuasiStaticSolver(self.model, settings)
        self.mesh, self.material, self.device = mesh, self.model.material, self.model.device
        self.num_envs, self.num_nodes, self.num_tets = self.model.num_envs, mesh.num_nodes, mesh.num_tets

    @property
    def settings(self) -> SolverSettings:
        """The solver's settings (those it uses now: :meth:`QuasiStaticSolver.inject_failure
        <dom_tasks.softbody.solver.QuasiStaticSolver.inject_failure>` changes them)."""
        return self.solver.settings

    @property
    def num_grasps(self) -> int:
        return self.model.num_grasps

    @property
    def grasp_poses(self) -> np.ndarray:
        """(num_envs, G, 7) current grasp frame poses (copy)."""
        return self.state.grasp_poses.copy()

    def add_grasp(self, node_ids, frame_pose) -> int:
        """Attach nodes ``node_ids`` (K,) rigidly to a grasp frame now at ``frame_pose`` ((7,) for every env,
        or (num_envs, 7)); returns the grasp index (the column of ``solve``'s poses). The nodes keep their
        current positions relative to the frame."""
        return self.model.add_grasp(node_ids, frame_pose, self.state)

    def solve(self, grasp_poses) -> SolveStatus:
        """Move the grasp frames to ``grasp_poses`` (num_envs, G, 7) and solve for equilibrium.

        Large motions are split into sub-steps (pose interpolation); a failed solve is tried again with more
        sub-steps within the settings' ``max_substeps`` and ``time_budget``. Envs that still do not converge
        keep their previous state and poses exactly; the status says which and why. Never leaves NaN in the
        state. See :meth:`QuasiStaticSolver.solve <dom_tasks.softbody.solver.QuasiStaticSolver.solve>`.
        """
        return self.solver.solve(self.state, SoftBodyControl(grasp_poses))

    def reset(self, env_ids=None, positions=None) -> None:
        """Put envs ``env_ids`` (default all) back to the rest shape, or to node ``positions`` ((N, 3) for each
        of them, or (len(env_ids), N, 3), m: a start equilibrium of the initial grasp frames), with the grasps'
        initial frames; the other envs keep their positions and poses. The next solve starts afresh (a new
        factorisation, no warm start) for every env: it converges to the same equilibria, by other iterates."""
        self.state.reset(env_ids)
        if positions is not None:
            envs = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids, dtype=np.int64)
            x = self.state.positions()
            x[envs] = np.asarray(positions, dtype=np.float64)
            self.state.set_positions(x)
        self.solver.forget()

    def set_positions(self, positions) -> None:
        """Overwrite the node positions (num_envs, N, 3) metres (e.g. to place the body in the world before
        adding grasps). Grasped nodes keep their frame-relative offsets, so move them consistently. The next
        solve starts from a new Hessian factorisation (if its linear solver keeps one), so that what follows
        depends only on the state set here, not on earlier solves."""
        self.state.set_positions(positions)
        self.solver.forget()

    def state_dict(self) -> dict[str, np.ndarray]:
        """Everything a solve reads, as float64 copies of shape (num_envs, D) each (ManiSkill's state-dict
        layout): ``positions`` (N * 3,) m, ``grasp_poses`` (G * 7,) (x, y, z, qw, qx, qy, qz), and what the
        solver carries between solves (:meth:`QuasiStaticSolver.memory
        <dom_tasks.softbody.solver.QuasiStaticSolver.memory>`: the kept factorisation's positions, the warm
        start). :meth:`load_state_dict` of it makes the next solve repeat, bit for bit, the one that
        followed."""
        envs = self.num_envs
        return dict(positions=self.positions.reshape(envs, -1), grasp_poses=self.grasp_poses.reshape(envs, -1),
                    **self.solver.memory())

    def load_state_dict(self, state: dict) -> None:
        """Put back a :meth:`state_dict` of a sim of the same mesh and grasps (numpy or torch leaves, (D,) or
        (num_envs, D))."""
        arrays = {key: np.asarray(value.cpu() if hasattr(value, "cpu") else value, dtype=np.float64)
                  for key, value in state.items()}
        envs = self.num_envs
        self.state.set_positions(arrays.pop("positions").reshape(envs, self.num_nodes, 3))
        self.state.grasp_poses = arrays.pop("grasp_poses").reshape(envs, self.num_grasps, 7).copy()
        self.solver.restore_memory(arrays)

    @property
    def positions(self) -> np.ndarray:
        """(num_envs, N, 3) float64 node positions, metres (a numpy copy)."""
        return self.state.positions()

    @property
    def positions_warp(self) -> wp.array:
        """(num_envs, N) vec3d Warp view of the node positions on the sim's device (zero-copy, live)."""
        return self.state.node_positions.reshape((self.num_envs, self.num_nodes))

    def positions_torch(self):
        """(num_envs, N, 3) float64 torch view of the node positions on the sim's device (zero-copy, live)."""
        return wp.to_torch(self.state.node_positions).view(self.num_envs, self.num_nodes, 3)

    def surface_vertices(self) -> np.ndarray:
        """(num_envs, S, 3) positions of ``mesh.surface_node_ids``, for a render mesh with faces
        ``mesh.surface_faces_local()``."""
        return self.positions[:, self.mesh.surface_node_ids]

    def energy(self) -> EnergyTerms:
        """Potential energy terms of the current state."""
        return self.solver.potential.energy(self.state.node_positions)[0]

    def grasp_forces(self) -> np.ndarray:
        """(num_envs, G, 3) force, newtons, that the body exerts on each grasp frame in the current state
        (the sum over its nodes of the potential's gradient)."""
        return self.solver.potential.grasp_forces(self.state.node_positions)
