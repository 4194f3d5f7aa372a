"""Quasi-static soft-body simulation: elastic equilibrium of a tet mesh held by rigid grasps.

:class:`SoftBodySim` minimises the total potential (Stable Neo-Hookean elastic energy + gravity + contact
penalties) over the free nodes with Newton's method, ``num_envs`` independent copies at once. Grasped nodes
are kinematic: they follow their grasp frames rigidly. Per-step work is Warp kernels plus one sparse linear
solve per Newton step; nothing loops over nodes or tets in Python and nothing recompiles.

Poses are (x, y, z, qw, qx, qy, qz): metres and a unit quaternion in wxyz order (SAPIEN / ManiSkill).
Positions are float64 metres; env e's node i is row (e, i) of :attr:`SoftBodySim.positions`.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
import warp as wp

from dom_tasks.softbody import elastic_kernels as ek
from dom_tasks.softbody import node_kernels as nk
from dom_tasks.softbody.contact import ContactSet, Obstacle, contact_kernel
from dom_tasks.softbody.linear_solvers import make_linear_solver
from dom_tasks.softbody.material import NeoHookeanMaterial
from dom_tasks.softbody.mesh import TetMesh
from dom_tasks.softbody.poses import interpolate_poses, quat_conjugate, quat_rotate, rotation_angle, validate_poses
from dom_tasks.softbody.settings import SolverSettings
from dom_tasks.softbody.sparsity import build_hessian_pattern
from dom_tasks.softbody.status import SolveStatus

_STEP_DONE = 1e-9  # m: a grasped node this close to its target has arrived


class EnergyTerms(NamedTuple):
    """Potential energy per env, (num_envs,) float64 joules each."""

    elastic: np.ndarray
    gravity: np.ndarray
    contact: np.ndarray

    @property
    def total(self) -> np.ndarray:
        return self.elastic + self.gravity + self.contact


def best_fit_rotation(before: np.ndarray, after: np.ndarray) -> tuple[np.ndarray, float]:
    """Per env, the rotation (E, 3, 3) of the rigid motion that best maps points ``before`` (E, K, 3) onto
    ``after`` (Kabsch), and the largest distance (m) of any point from that rigid prediction."""
    p = before - before.mean(axis=1, keepdims=True)
    q = after - after.mean(axis=1, keepdims=True)
    u, _, vt = np.linalg.svd(np.einsum("eki,ekj->eij", p, q))
    d = np.sign(np.linalg.det(np.einsum("eij,ejk->eik", u, vt)))
    vt[:, 2] *= d[:, None]
    rotation = np.einsum("eji,ekj->eik", vt, u)  # V U^T
    deforming = np.linalg.norm(q - np.einsum("eij,ekj->eki", rotation, p), axis=-1).max()
    return rotation, float(deforming)


class SoftBodySim:
    """Quasi-static FEM of ``num_envs`` copies of a soft body on a Warp device.

    Args:
        mesh: the rest mesh (its vertices are the material coordinates and the initial positions).
        material: elastic constants and density.
        device: Warp device, "cpu" or "cuda:N".
        num_envs: number of independent copies, solved together.
        gravity: (3,) m/s^2.
        obstacles: static :class:`~dom_tasks.softbody.contact.TablePlane` / ``StaticBox`` contacts.
        settings: Newton solver settings.
    """

    def __init__(self, mesh: TetMesh, material: NeoHookeanMaterial | None = None, device: str = "cpu",
                 num_envs: int = 1, gravity=(0.0, 0.0, -9.81), obstacles: tuple[Obstacle, ...] = (),
                 settings: SolverSettings | None = None):
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        wp.init()
        self.mesh = mesh
        self.material = material or NeoHookeanMaterial()
        self.settings = settings or SolverSettings()
        self.device = wp.get_device(device)
        self.num_envs, self.num_nodes, self.num_tets = int(num_envs), mesh.num_nodes, mesh.num_tets
        self.gravity = wp.vec3d(*np.asarray(gravity, dtype=np.float64))
        self._mu, self._lam, self._alpha = (wp.float64(v) for v in self.material.stable_neo_hookean)

        rest = mesh.vertices.astype(np.float64)
        tets = mesh.tets.astype(np.int64)
        edges = np.stack([rest[tets[:, k]] - rest[tets[:, 0]] for k in (1, 2, 3)], axis=2)  # (M, 3, 3)
        volumes = np.linalg.det(edges) / 6.0
        mass = np.zeros(self.num_nodes)
        np.add.at(mass, tets.ravel(), np.repeat(self.material.density * volumes / 4.0, 4))
        pairs = tets[:, [0, 0, 0, 1, 1, 2]], tets[:, [1, 2, 3, 2, 3, 3]]
        edge_lengths = np.linalg.norm(rest[pairs[0]] - rest[pairs[1]], axis=-1)
        self.min_edge_length = float(edge_lengths.min())
        stiffness = self.settings.contact_stiffness or 20.0 * self.material.youngs_modulus * edge_lengths.mean()
        self.contact_stiffness = float(stiffness)
        # energies closer than this are equal to round-off (the elastic sum cancels near rest), J
        self._energy_tolerance = 1e-11 * self.material.stable_neo_hookean[0] * volumes.sum()

        dev = self.device
        self._tets = wp.array(mesh.tets, dtype=wp.vec4i, device=dev)
        self._dm_inv = wp.array(np.linalg.inv(edges), dtype=wp.mat33d, device=dev)
        self._rest_volume = wp.array(volumes, dtype=wp.float64, device=dev)
        self._mass = wp.array(mass, dtype=wp.float64, device=dev)
        self._rest_positions = np.tile(rest, (self.num_envs, 1))
        flat = self.num_envs * self.num_nodes
        self._x = wp.array(self._rest_positions, dtype=wp.vec3d, device=dev)
        self._x_trial, self._x_backup, self._dx, self._rhs, self._step, self._lift, self._gradient, \
            self._moved_gradient, self._elastic_gradient, self._scratch, self._previous_dx = \
            (wp.zeros(flat, dtype=wp.vec3d, device=dev) for _ in range(11))
        self._pattern = build_hessian_pattern(mesh.tets, self.num_nodes, self.num_envs, dev)
        self._contacts = ContactSet(obstacles, dev)
        self._surface_nodes = wp.array(mesh.surface_node_ids, dtype=wp.int32, device=dev)
        self._linear = make_linear_solver(self.settings.linear_solver, dev, self.settings.max_linear_iterations)

        self._fixed_np = np.zeros(self.num_nodes, dtype=np.int32)
        self._grasp_nodes: list[np.ndarray] = []
        self._grasp_local = np.zeros((self.num_envs, 0, 3))  # (E, K, 3) grasped nodes in their frames
        self._grasp_initial_poses = np.zeros((self.num_envs, 0, 7))
        self._poses = np.zeros((self.num_envs, 0, 7))
        self._upload_grasps()

    # ------------------------------------------------------------------ public API
    @property
    def num_grasps(self) -> int:
        return len(self._grasp_nodes)

    @property
    def grasp_poses(self) -> np.ndarray:
        """(num_envs, G, 7) current grasp frame poses (copy)."""
        return self._poses.copy()

    def add_grasp(self, node_ids, frame_pose) -> int:
        """Attach nodes ``node_ids`` (K,) rigidly to a grasp frame now at ``frame_pose`` ((7,) for every env,
        or (num_envs, 7)); returns the grasp index (the column of ``solve``'s poses). The nodes keep their
        current positions relative to the frame."""
        ids = np.asarray(node_ids)
        if ids.ndim != 1 or len(ids) == 0 or not np.issubdtype(ids.dtype, np.integer):
            raise ValueError("node_ids must be a non-empty 1-D integer array")
        if ids.min() < 0 or ids.max() >= self.num_nodes or len(np.unique(ids)) != len(ids):
            raise ValueError(f"node_ids must be unique ids in [0, {self.num_nodes})")
        if np.any(self._fixed_np[ids]):
            raise ValueError("some nodes already belong to another grasp")
        pose = np.asarray(frame_pose.detach().cpu() if hasattr(frame_pose, "detach") else frame_pose)
        pose = validate_poses(np.broadcast_to(pose, (self.num_envs, 7)), (self.num_envs,))
        x = self.positions[:, ids]  # (E, K, 3)
        local = quat_rotate(quat_conjugate(pose[:, None, 3:]), x - pose[:, None, :3])
        self._grasp_nodes.append(ids.astype(np.int32))
        self._grasp_local = np.concatenate([self._grasp_local, local], axis=1)
        self._grasp_initial_poses = np.concatenate([self._grasp_initial_poses, pose[:, None]], axis=1)
        self._poses = np.concatenate([self._poses, pose[:, None]], axis=1)
        self._fixed_np[ids] = 1
        self._upload_grasps()
        return self.num_grasps - 1

    def solve(self, grasp_poses) -> SolveStatus:
        """Move the grasp frames to ``grasp_poses`` (num_envs, G, 7) and solve for equilibrium.

        Large motions are split into sub-steps (pose interpolation). Envs that do not converge keep their
        previous state and poses; the status says which. Never leaves NaN in the state.
        """
        start_time = time.perf_counter()
        target = validate_poses(grasp_poses, (self.num_envs, self.num_grasps))
        start = self._poses
        substeps = self._count_substeps(start, target)
        wp.copy(self._x_backup, self._x)
        motion = self._grasp_node_positions(target) - self._grasp_node_positions(start)  # (E, K, 3)
        if substeps == 1:
            self._extrapolate(motion)
        active = np.ones(self.num_envs, dtype=bool)
        residual = np.zeros(self.num_envs)
        iterations = linear_iterations = 0
        messages = []
        for s in range(1, substeps + 1):
            tol = self.settings.residual_tol if s == substeps else min(1e-2, 100 * self.settings.residual_tol)
            poses = wp.array(interpolate_poses(start, target, s / substeps).reshape(-1, 7), dtype=wp.float64,
                             device=self.device)
            done, residual, its, lin_its, message = self._newton(poses, tol, active)
            iterations += its
            linear_iterations += lin_its
            if message:
                messages.append(f"sub-step {s}/{substeps}: {message}")
            active &= done
            if not active.any():
                break
        converged = active
        if not converged.all():
            keep = wp.array((~converged).astype(np.int32), dtype=wp.int32, device=self.device)
            wp.launch(nk.select_envs_kernel, self._x.shape[0], inputs=[self._x_backup, keep, self.num_nodes],
                      outputs=[self._x], device=self.device)
        self._poses = np.where(converged[:, None, None], target, start)
        _, min_ratio = self._energy(self._x)
        self._remember_step(np.where(converged[:, None, None], motion, 0.0), min_ratio.numpy())
        return SolveStatus(converged=converged, residual=residual, min_volume_ratio=min_ratio.numpy().copy(),
                           iterations=iterations, linear_iterations=linear_iterations, substeps=substeps,
                           wall_time=time.perf_counter() - start_time, message="; ".join(messages))

    def reset(self, env_ids=None) -> None:
        """Put envs ``env_ids`` (default all) back to the rest shape with the grasps' initial frames."""
        envs = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids, dtype=np.int64)
        x = self.positions
        x[envs] = self._rest_positions.reshape(self.num_envs, self.num_nodes, 3)[envs]
        self._poses[envs] = self._grasp_initial_poses[envs]
        self.set_positions(x)

    def set_positions(self, positions) -> None:
        """Overwrite the node positions (num_envs, N, 3) metres (e.g. to place the body in the world before
        adding grasps). Grasped nodes keep their frame-relative offsets, so move them consistently. The next
        solve starts from a new Hessian factorisation (if its linear solver keeps one), so that what follows
        depends only on the state set here, not on earlier solves."""
        positions = np.asarray(positions, dtype=np.float64)
        if positions.shape != (self.num_envs, self.num_nodes, 3) or not np.all(np.isfinite(positions)):
            raise ValueError(f"positions must be finite with shape {(self.num_envs, self.num_nodes, 3)}")
        self._x.assign(wp.array(positions.reshape(-1, 3), dtype=wp.vec3d, device=self.device))
        self._needs_factorization = True
        self._previous_motion = None

    @property
    def positions(self) -> np.ndarray:
        """(num_envs, N, 3) float64 node positions, metres (a numpy copy)."""
        return self._x.numpy().reshape(self.num_envs, self.num_nodes, 3).copy()

    @property
    def positions_warp(self) -> wp.array:
        """(num_envs, N) vec3d Warp view of the node positions on the sim's device (zero-copy, live)."""
        return self._x.reshape((self.num_envs, self.num_nodes))

    def positions_torch(self):
        """(num_envs, N, 3) float64 torch view of the node positions on the sim's device (zero-copy, live)."""
        return wp.to_torch(self._x).view(self.num_envs, self.num_nodes, 3)

    def surface_vertices(self) -> np.ndarray:
        """(num_envs, S, 3) positions of ``mesh.surface_node_ids``, for a render mesh with faces
        ``mesh.surface_faces_local()``."""
        return self.positions[:, self.mesh.surface_node_ids]

    def energy(self) -> EnergyTerms:
        """Potential energy terms of the current state."""
        terms, _ = self._energy(self._x)
        return EnergyTerms(*(t.numpy().copy() for t in terms))

    def grasp_forces(self) -> np.ndarray:
        """(num_envs, G, 3) force, newtons, that the body exerts on each grasp frame in the current state
        (the sum over its nodes of the potential's gradient)."""
        self._evaluate(self._x, with_hessian=False)
        gradient = self._gradient.numpy().reshape(self.num_envs, self.num_nodes, 3)
        return np.stack([gradient[:, ids].sum(axis=1) for ids in self._grasp_nodes], axis=1) \
            if self._grasp_nodes else np.zeros((self.num_envs, 0, 3))

    # ------------------------------------------------------------------ internals
    def _upload_grasps(self) -> None:
        dev = self.device
        nodes = np.concatenate(self._grasp_nodes) if self._grasp_nodes else np.zeros(0, np.int32)
        owner = np.concatenate([np.full(len(n), g, np.int32) for g, n in enumerate(self._grasp_nodes)]) \
            if self._grasp_nodes else np.zeros(0, np.int32)
        self._fixed = wp.array(self._fixed_np, dtype=wp.int32, device=dev)
        self._grasp_node = wp.array(nodes, dtype=wp.int32, device=dev)
        self._grasp_owner = wp.array(owner, dtype=wp.int32, device=dev)
        self._grasp_local_wp = wp.array(self._grasp_local.reshape(-1, 3), dtype=wp.vec3d, device=dev)
        self._needs_factorization = True  # the grasped nodes' rows changed
        self._previous_motion = None  # (E, K, 3) the last solve's grasped-node motion, m (None: no warm start)

    def _grasp_node_positions(self, poses: np.ndarray) -> np.ndarray:
        """(E, K, 3) positions of the grasped nodes (in grasp order) with the frames at ``poses`` (E, G, 7)."""
        owner = np.concatenate([np.full(len(n), g) for g, n in enumerate(self._grasp_nodes)]) \
            if self._grasp_nodes else np.zeros(0, np.int64)
        p = poses[:, owner]
        return p[..., :3] + quat_rotate(p[..., 3:], self._grasp_local)

    def _extrapolate(self, motion: np.ndarray) -> None:
        """Warm start for grasped nodes moving by ``motion`` (E, K, 3): where the last solve moved them
        along a similar direction, add its displacement of the whole body, scaled by the projection of the
        new motion on the old (at most 2x), unless that would more than halve the smallest tet volume ratio.
        The Newton iterations then only correct the change of the motion (only the residual decides)."""
        if self._previous_motion is None:
            return
        old = self._previous_motion
        old_sq = np.einsum("ekc,ekc->e", old, old)
        scale = np.where(old_sq > 0, np.einsum("ekc,ekc->e", motion, old) / np.maximum(old_sq, 1e-300), 0.0)
        scale = np.clip(scale, 0.0, 2.0)
        if not np.any(scale > 0):
            return
        self._launch(nk.line_step_kernel, self._x.shape[0],
                     [self._x, self._previous_dx, wp.array(scale, dtype=wp.float64, device=self.device),
                      self.num_nodes, self._x_trial])
        _, ratio = self._energy(self._x_trial)
        take = (scale > 0) & (ratio.numpy() > 0.5 * self._previous_min_ratio)
        keep = wp.array(take.astype(np.int32), dtype=wp.int32, device=self.device)
        self._launch(nk.select_envs_kernel, self._x.shape[0], [self._x_trial, keep, self.num_nodes, self._x])

    def _remember_step(self, motion: np.ndarray, min_ratio: np.ndarray) -> None:
        """Keep this solve's grasped-node motion (E, K, 3), body displacement and final smallest volume
        ratio (E,) for the next solve's :meth:`_extrapolate`."""
        minus_one = wp.array(np.full(self.num_envs, -1.0), dtype=wp.float64, device=self.device)
        self._launch(nk.line_step_kernel, self._x.shape[0],
                     [self._x, self._x_backup, minus_one, self.num_nodes, self._previous_dx])
        self._previous_motion, self._previous_min_ratio = motion, min_ratio

    def _count_substeps(self, start: np.ndarray, target: np.ndarray) -> int:
        """Sub-steps for the grasp motion start -> target (E, G, 7): the motion of the grasped nodes is split
        into its best-fit rigid part (free for the linearised predictor except for its rotation) and the
        rest, which deforms the body; each sub-step keeps both small (see :class:`SolverSettings`). With
        obstacles the whole motion counts, so that no sub-step moves a node through an obstacle."""
        if self.num_grasps == 0:
            return 1
        before, after = self._grasp_node_positions(start), self._grasp_node_positions(target)
        rotation, deforming = best_fit_rotation(before, after)
        if not self._contacts.empty:  # rigid motion too, or the predictor could tunnel through obstacles
            deforming = float(np.linalg.norm(after - before, axis=-1).max())
        angle = np.arccos(np.clip((np.trace(rotation, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)).max()
        angle = max(angle, rotation_angle(start[..., 3:], target[..., 3:]).max())
        by_motion = deforming / (self.settings.max_substep_motion * self.min_edge_length)
        return max(1, int(np.ceil(by_motion)), int(np.ceil(angle / self.settings.max_substep_rotation)))

    def _launch(self, kernel, dim, inputs):
        wp.launch(kernel, dim, inputs=inputs, device=self.device)

    def _energy(self, x: wp.array):
        """((elastic, gravity, contact) each (E,), min volume ratio (E,)) of state x."""
        dev, n = self.device, self.num_nodes
        terms = tuple(wp.zeros(self.num_envs, dtype=wp.float64, device=dev) for _ in range(3))
        min_ratio = wp.full(self.num_envs, 1e30, dtype=wp.float64, device=dev)
        self._launch(ek.elastic_energy_kernel, self.num_envs * self.num_tets,
                     [x, self._tets, self._dm_inv, self._rest_volume, self._mu, self._lam, self._alpha,
                      self.num_tets, n, terms[0], min_ratio])
        self._launch(nk.gravity_kernel, x.shape[0],
                     [x, self._mass, self.gravity, n, self._scratch, self._scratch, terms[1]])
        self._contact(x, terms[2], self._scratch, with_hessian=False)
        return terms, min_ratio

    def _contact(self, x, energy, gradient, with_hessian: bool) -> None:
        if self._contacts.empty:
            return
        p = self._pattern
        self._launch(contact_kernel, self.num_envs * self._surface_nodes.shape[0],
                     [x, self._surface_nodes, self._contacts.planes, self._contacts.boxes,
                      wp.float64(self.contact_stiffness), self.num_nodes, self._fixed, p.diag_index,
                      p.blocks_per_env, int(with_hessian), energy, gradient, p.matrix.values])

    def _evaluate(self, x: wp.array, with_hessian: bool, gradient: wp.array | None = None) -> None:
        """Gradient of the total potential into ``gradient`` (default ``_gradient``; elastic part in
        ``_elastic_gradient``); with the Hessian, also the BSR values (fixed rows identity) and the ``_lift``
        of the prescribed step."""
        p, n = self._pattern, self.num_nodes
        gradient = self._gradient if gradient is None else gradient
        self._elastic_gradient.zero_()
        if with_hessian:
            p.matrix.values.zero_()
            self._lift.zero_()
        self._launch(ek.elastic_gradient_hessian_kernel, self.num_envs * self.num_tets,
                     [x, self._tets, self._dm_inv, self._rest_volume, self._mu, self._lam, self._alpha,
                      self.num_tets, n, self._fixed, p.block_index, p.blocks_per_env, int(with_hessian),
                      self._step, self._elastic_gradient, p.matrix.values, self._lift])
        sink = wp.zeros(self.num_envs, dtype=wp.float64, device=self.device)
        self._launch(nk.gravity_kernel, x.shape[0],
                     [x, self._mass, self.gravity, n, self._elastic_gradient, gradient, sink])
        self._contact(x, sink, gradient, with_hessian)
        if with_hessian:
            self._launch(nk.fixed_diagonal_kernel, x.shape[0],
                         [self._fixed, p.diag_index, n, p.blocks_per_env, p.matrix.values])

    def _residuals(self) -> np.ndarray:
        """(E,) relative force residual of the last ``_evaluate``: |free-node gradient| divided by
        |elastic forces| + |gravity forces| (a floor keeps it defined at an unloaded rest state)."""
        norms = wp.zeros((self.num_envs, 3), dtype=wp.float64, device=self.device)
        self._launch(nk.residual_norms_kernel, self._x.shape[0],
                     [self._gradient, self._elastic_gradient, self._mass, self.gravity, self._fixed,
                      self.num_nodes, norms])
        sq = norms.numpy()
        floor = 1e-6 * self.material.youngs_modulus * self.min_edge_length ** 2
        return np.sqrt(sq[:, 0]) / (np.sqrt(sq[:, 1]) + np.sqrt(sq[:, 2]) + floor)

    def _newton(self, poses: wp.array, tol: float, active: np.ndarray):
        """Newton iterations towards the equilibrium with grasps at ``poses`` (E * G, 7). Returns (done (E,),
        residual (E,), Newton iterations, CG iterations, message).

        With a linear solver that reuses its factorisation, steps are modified Newton steps with the old
        matrix (the converged state is the same: only the residual decides). The first such step in this call
        that cuts the residual by less than ``settings.refresh_contraction``, or whose line search fails,
        makes the next step assemble and factorise the current Hessian; after a second one, every step does
        (to the end of this call), as full Newton does."""
        dev, n, flat = self.device, self.num_nodes, self._x.shape[0]
        settings = self.settings
        reuse = self._linear.reuses_factorization
        terms, min_ratio = self._energy(self._x)
        energy, min_ratio = sum(t.numpy() for t in terms), min_ratio.numpy()
        failed = ~active
        residual = np.full(self.num_envs, np.nan)
        linear_iterations = 0
        message = ""
        previous, old_matrix_step = residual, False  # the last step's residual, and whether it reused a matrix
        full_newton, slow_steps = not reuse, 0
        for iteration in range(settings.max_iterations + 1):
            self._step.zero_()
            max_step = wp.zeros(self.num_envs, dtype=wp.float64, device=dev)
            if self._grasp_node.shape[0]:
                self._launch(nk.grasp_step_kernel, self.num_envs * self._grasp_node.shape[0],
                             [self._x, poses, self._grasp_node, self._grasp_owner, self._grasp_local_wp, n,
                              self.num_grasps, self._step, max_step])
            moving = max_step.numpy() > _STEP_DONE
            done = np.zeros(self.num_envs, dtype=bool)
            if not np.all(moving & ~failed) or iteration == settings.max_iterations:
                # (while all grasps still move, no residual is needed: their step comes first)
                self._evaluate(self._x, with_hessian=False)
                residual = self._residuals()
                failed |= ~np.isfinite(residual)
                done = ~failed & ~moving & (residual <= tol)
                if np.all(done | failed):
                    break
                if iteration == settings.max_iterations:
                    message = f"not converged in {settings.max_iterations} Newton iterations"
                    break
                slow = (residual > settings.refresh_contraction * previous) & ~done & ~failed
                if old_matrix_step and np.any(slow):
                    slow_steps += 1
                    self._needs_factorization, full_newton = True, slow_steps > 1
            fresh = full_newton or self._needs_factorization
            if fresh:
                self._evaluate(self._x, with_hessian=True)
                self._linear.factorize(self._pattern.matrix)
                self._needs_factorization = False
                self._launch(nk.newton_rhs_kernel, flat, [self._gradient, self._lift, self._step, self._fixed, n,
                                                          self._rhs])
            else:
                self._old_matrix_rhs(moving)
            if np.any(moving & ~failed):
                rtol = settings.predictor_rtol
            else:
                scale = max(float(np.max(residual[~failed & ~done])), 1e-30)
                rtol = float(np.clip(0.5 * tol / scale, settings.linear_rtol_min, settings.linear_rtol_max))
            self._dx.zero_()
            linear_iterations += self._linear.solve(self._pattern.matrix, self._rhs, self._dx, rtol)
            step_ok, energy, min_ratio = self._line_search(energy, min_ratio, moving, done | failed)
            stuck = ~step_ok & ~done & ~failed
            if np.any(stuck) and not fresh:  # try again with the current Hessian
                slow_steps += 1
                self._needs_factorization, full_newton = True, slow_steps > 1
            elif np.any(stuck):
                message = "line search failed (no admissible step)"
                failed |= stuck
            previous, old_matrix_step = residual, not fresh and not np.any(moving)
        return done & ~failed, residual, iteration, linear_iterations, message

    def _old_matrix_rhs(self, moving: np.ndarray) -> None:
        """Right-hand side of a Newton step with the reused factorisation, whose matrix has no columns of the
        grasped nodes to give the lift -K d of their step d: the free rows are minus the gradient with the
        grasped nodes already moved by d (the same to first order in d), the grasped rows d."""
        n, flat = self.num_nodes, self._x.shape[0]
        self._lift.zero_()
        gradient = self._gradient
        if np.any(moving):
            ones = wp.array(np.ones(self.num_envs), dtype=wp.float64, device=self.device)
            self._launch(nk.line_step_kernel, flat, [self._x, self._step, ones, n, self._x_trial])
            self._evaluate(self._x_trial, with_hessian=False, gradient=self._moved_gradient)
            gradient = self._moved_gradient
        self._launch(nk.newton_rhs_kernel, flat, [gradient, self._lift, self._step, self._fixed, n, self._rhs])

    def _line_search(self, energy: np.ndarray, current_ratio: np.ndarray, moving: np.ndarray, frozen: np.ndarray):
        """Backtracking along ``_dx`` per env from the state of total potential ``energy`` (E,) and smallest
        tet volume ratio ``current_ratio`` (E,). Envs still moving their grasps accept the longest step that
        keeps every tet above half the current smallest volume ratio (and the settings' floor); the others
        also need the Armijo decrease of the total potential. Frozen envs do not move. Updates ``_x``;
        returns (success (E,), energy (E,), min volume ratio (E,)) of the new state."""
        dev, n, flat = self.device, self.num_nodes, self._x.shape[0]
        slope = wp.zeros(self.num_envs, dtype=wp.float64, device=dev)
        self._launch(nk.directional_derivative_kernel, flat, [self._gradient, self._dx, self._fixed, n, slope])
        slope = slope.numpy()
        alpha = np.where(frozen, 0.0, 1.0)
        ok = np.zeros(self.num_envs, dtype=bool)
        trial_energy = energy
        tolerance = 1e-12 * np.abs(energy) + self._energy_tolerance
        # no step may more than halve the smallest tet volume ratio (nor go below the settings' floor)
        floor = np.maximum(0.5 * current_ratio, self.settings.min_volume_ratio)
        for _ in range(self.settings.max_line_search_halvings):
            trial_energy, min_ratio = self._try_step(alpha)
            decrease = trial_energy <= energy + 1e-4 * alpha * slope + tolerance
            ok = np.isfinite(trial_energy) & (min_ratio > floor)
            ok &= moving | decrease
            ok |= alpha == 0.0
            if ok.all():
                break
            alpha = np.where(ok, alpha, 0.5 * alpha)
        if not ok.all():
            alpha = np.where(ok, alpha, 0.0)
            trial_energy, min_ratio = self._try_step(alpha)
        wp.copy(self._x, self._x_trial)
        # The projected Hessian over-estimates curvature in compression (buckling), which makes full Newton
        # steps too short: where the energy along dx is clearly convex with its minimum beyond the step,
        # try the minimiser of the quadratic through E(0), E'(0) and E(alpha).
        curvature = 2.0 * (trial_energy - energy - alpha * slope) / np.maximum(alpha, 1e-30) ** 2
        extend = ~moving & ~frozen & ok & (alpha == 1.0) & (curvature > 0)
        extend &= energy - trial_energy > 1e3 * self._energy_tolerance
        better = np.clip(-slope / np.where(curvature > 0, curvature, 1.0), 1.0, 8.0)
        if np.any(extend & (better > 1.5)):
            longer = np.where(extend & (better > 1.5), better, alpha)
            longer_energy, longer_ratio = self._try_step(longer)
            take = (longer_energy < trial_energy) & (longer_ratio > self.settings.min_volume_ratio)
            if np.any(take):
                keep = wp.array(take.astype(np.int32), dtype=wp.int32, device=dev)
                self._launch(nk.select_envs_kernel, flat, [self._x_trial, keep, n, self._x])
                trial_energy = np.where(take, longer_energy, trial_energy)
                min_ratio = np.where(take, longer_ratio, min_ratio)
        return ok | frozen, trial_energy, min_ratio

    def _try_step(self, alpha: np.ndarray):
        """``_x_trial = _x + alpha _dx``; returns its (total energy (E,), min volume ratio (E,))."""
        self._launch(nk.line_step_kernel, self._x.shape[0],
                     [self._x, self._dx, wp.array(alpha, dtype=wp.float64, device=self.device), self.num_nodes,
                      self._x_trial])
        terms, min_ratio = self._energy(self._x_trial)
        return sum(t.numpy() for t in terms), min_ratio.numpy()
