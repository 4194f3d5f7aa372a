"""The equilibrium's derivatives: how the nodes of a solved state move when its grasp frames move.

Public API: :class:`EquilibriumJacobian` (``node_jacobian(state, envs)``: d node positions / d grasp twists,
(E', N, 3, 6 G)) and :func:`grasp_node_twists` (d grasped node positions / d grasp twists, (E, K, 3, 6 G)).

At an equilibrium the gradient of the total potential vanishes on the free nodes, g_f(x_f, x_g) = 0, with the
grasped nodes x_g held rigidly by their frames (:mod:`dom_tasks.softbody.grasps`). Differentiating,
K_ff dx_f + K_fg dx_g = 0, so ``dx_f = -K_ff^-1 K_fg dx_g``, with K the Hessian of the total potential at the
equilibrium (elastic energy, gravity, which adds nothing, and the contact penalties of the nodes in contact as
the solver has them). A grasp's twist (v, w), world frame, at the frame's origin p (m/s and rad/s: what a TCP's
geometric Jacobian gives), moves its node k by ``dx_k = v + w x (x_k - p)``. The columns of a Jacobian are the
grasps' twists side by side: grasp g's linear part at 6 g .. 6 g + 2 (m/m, unitless), its angular part at
6 g + 3 .. 6 g + 5 (m/rad).

The solver's own matrix is no use here: it is the PSD-projected Hessian (a descent direction for Newton's
steps, not the Hessian where a tet's energy is not convex, e.g. compressed ones) and its kept factorisation is
usually of an earlier state (modified Newton). So each call assembles the exact Hessian at the state
(``elastic_gradient_hessian_kernel`` with ``projected`` 0, every node free, into a matrix of its own),
factorises its free block (CHOLMOD where installed, else SuperLU) and back-substitutes the 6 G columns; the
solver's matrix, factorisation and warm start are left as they were. Derivation, accuracy and cost:
docs/softbody.md.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import warp as wp
import warp.sparse as wps

from dom_tasks.softbody import elastic_kernels as ek
from dom_tasks.softbody.contact import contact_kernel
from dom_tasks.softbody.launcher import HostArray
from dom_tasks.softbody.linear_solvers import cholmod_available, env_block
from dom_tasks.softbody.model import SoftBodyModel
from dom_tasks.softbody.potential import Potential
from dom_tasks.softbody.state import SoftBodyState

DEFAULT_MAX_RESIDUAL = 1e-4
"""The largest relative force residual (:meth:`Potential.residuals
<dom_tasks.softbody.potential.Potential.residuals>`) of a state whose Jacobian is taken: ten times the solver's
default tolerance. Beyond it the state is not an equilibrium and its "Jacobian" means nothing."""


class EquilibriumJacobian:
    """d node positions / d grasp twists at the equilibria of ``model``'s states (see the module docstring).

    Args:
        model: the model (its grasps as they are at each call).
        projected: assemble the PSD-projected Hessian (what the solver factorises) instead of the exact one:
            only to measure what the projection costs in accuracy.
        max_residual: refuse a state whose relative force residual exceeds this (not an equilibrium).
    """

    def __init__(self, model: SoftBodyModel, projected: bool = False, max_residual: float = DEFAULT_MAX_RESIDUAL):
        self.model, self.projected, self.max_residual = model, projected, max_residual
        self.potential = Potential(model)  # its own buffers: the solver's potential keeps its gradient
        size, device = model.num_envs * model.num_nodes, model.device
        self._matrix = wps.bsr_copy(model.pattern.matrix)  # the pattern's slots, values of its own
        self._no_fixed = wp.zeros(model.num_nodes, dtype=wp.int32, device=device)  # every node's rows assembled
        self._envs = HostArray(model.num_envs, wp.int32, device)
        self._zero_step, self._gradient, self._lift = (wp.zeros(size, dtype=wp.vec3d, device=device)
                                                       for _ in range(3))
        self._sink = wp.zeros(model.num_envs, dtype=wp.float64, device=device)
        self._solve = _FreeBlockSolver()

    def node_jacobian(self, state: SoftBodyState, envs=None) -> np.ndarray:
        """(E', N, 3, 6 G) float64: d node positions / d grasp twists of the ``envs`` (indices, default all: E'
        of them, in that order) at ``state`` (grasped nodes' rows: :func:`grasp_node_twists`). ValueError if
        ``state`` is another model's, the model has no grasps, or an env is not at an equilibrium (its relative
        force residual above ``max_residual``, e.g. a state set by hand and not solved); RuntimeError if an
        env's free-node Hessian is not positive definite (an unstable equilibrium: no Jacobian)."""
        model = self.model
        if state.model is not model:
            raise ValueError("the state belongs to another model than the Jacobian's")
        if model.num_grasps == 0:
            raise ValueError("the model has no grasps: nothing to differentiate with respect to")
        envs = np.arange(model.num_envs) if envs is None else np.asarray(envs, dtype=np.int64).reshape(-1)
        x = state.node_positions
        self._check_equilibrium(x, envs)
        selected = np.zeros(model.num_envs, dtype=bool)
        selected[envs] = True
        self.assemble(x, selected)
        fixed = np.concatenate(model.grasps.node_ids)
        free = np.setdiff1d(np.arange(model.num_nodes), fixed)
        free_dofs, fixed_dofs = (3 * ids[:, None] + np.arange(3) for ids in (free, fixed))
        twists = grasp_node_twists(model, state.grasp_poses)  # (E, K, 3, 6G)
        out = np.empty((len(envs), model.num_nodes, 3, 6 * model.num_grasps))
        for row, env in enumerate(envs.tolist()):
            k = env_block(self._matrix, env, model.num_envs)
            k_free = k[free_dofs.reshape(-1)]
            grasped = twists[env].reshape(3 * len(fixed), -1)
            rhs = -(k_free[:, fixed_dofs.reshape(-1)] @ grasped)
            out[row, free] = self._solve(k_free[:, free_dofs.reshape(-1)], rhs, env).reshape(len(free), 3, -1)
            out[row, fixed] = twists[env]
        return out

    def assemble(self, x: wp.array, envs: np.ndarray) -> None:
        """The Hessian of the total potential at ``x`` ((num_envs * N,) vec3d, m), every node's rows and
        columns (grasped ones too), exact or projected as set, N/m, into this object's matrix, in the ``envs``
        (num_envs,) bool; the other envs' blocks are zero. Read an env's block with :func:`env_block
        <dom_tasks.softbody.linear_solvers.env_block>` of :attr:`matrix`."""
        m, p = self.model, self.model.pattern
        self._matrix.values.zero_()
        hessian_envs = self._envs.write(envs)
        self.potential.launch(ek.elastic_gradient_hessian_kernel, m.num_envs * m.num_tets,
                              [x, m.tets, m.dm_inv, m.rest_volume, *m.snh_constants, m.num_tets, m.num_nodes,
                               self._no_fixed, p.block_index, p.blocks_per_env, hessian_envs, hessian_envs,
                               int(self.projected), self._zero_step, self._gradient, self._matrix.values,
                               self._lift])
        if not m.contacts.empty:
            self.potential.launch(contact_kernel, m.num_envs * m.surface_nodes.shape[0],
                                  [x, m.surface_nodes, m.contacts.planes, m.contacts.boxes,
                                   wp.float64(m.contact_stiffness), m.num_nodes, self._no_fixed, p.diag_index,
                                   p.blocks_per_env, hessian_envs, self._sink, self._gradient,
                                   self._matrix.values])

    @property
    def matrix(self) -> wps.BsrMatrix:
        """The BSR matrix :meth:`assemble` writes (the model's sparsity pattern), N/m."""
        return self._matrix

    def _check_equilibrium(self, x: wp.array, envs: np.ndarray) -> None:
        """ValueError naming the ``envs`` whose relative force residual at ``x`` exceeds ``max_residual``."""
        self.potential.evaluate_gradient(x)
        residual = self.potential.residuals()[envs]
        bad = ~(residual <= self.max_residual)
        if bad.any():
            raise ValueError(f"env(s) {envs[bad].tolist()} not at an equilibrium (relative force residual "
                             f"{residual[bad].tolist()} > {self.max_residual:g}): the Jacobian is of a solved state")


def grasp_node_twists(model: SoftBodyModel, poses: np.ndarray) -> np.ndarray:
    """(E, K, 3, 6 G) float64: d grasped node positions / d grasp twists with the frames at ``poses`` (E, G, 7):
    node k of grasp g moves by ``v_g + w_g x r_k`` (r_k its offset from the frame's origin, m), so its block
    of columns 6 g .. 6 g + 5 is [I, -[r_k]x]; zero in the other grasps' columns. Rows in the grasped nodes'
    order (:mod:`dom_tasks.softbody.grasps`)."""
    grasps = model.grasps
    offsets = grasps.node_positions(poses)  # (E, K, 3)
    out = np.zeros((model.num_envs, offsets.shape[1], 3, 6 * len(grasps)))
    start = 0
    for g, ids in enumerate(grasps.node_ids):
        stop = start + len(ids)
        r = offsets[:, start:stop] - poses[:, g, None, :3]
        out[:, start:stop, :, 6 * g:6 * g + 3] = np.eye(3)
        block = out[:, start:stop, :, 6 * g + 3:6 * g + 6]  # -[r]x: w x r = -r x w
        block[..., 0, 1], block[..., 0, 2] = r[..., 2], -r[..., 1]
        block[..., 1, 0], block[..., 1, 2] = -r[..., 2], r[..., 0]
        block[..., 2, 0], block[..., 2, 1] = r[..., 1], -r[..., 0]
        start = stop
    return out


class _FreeBlockSolver:
    """Solves K_ff X = B for the free nodes' block of an env's Hessian: CHOLMOD's Cholesky factorisation, its
    symbolic analysis (ordering, supernodes) kept while the block's pattern stays (the same for every env and
    call of a model), or SuperLU's without scikit-sparse. RuntimeError if K_ff is not positive definite."""

    def __init__(self):
        self._analysis, self._pattern = None, None

    def __call__(self, k_free: sp.csr_matrix, rhs: np.ndarray, env: int) -> np.ndarray:
        if not cholmod_available():
            factor = spla.splu(k_free.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                               options={"SymmetricMode": True})
            if np.any(factor.U.diagonal() <= 0):
                raise _indefinite(env)
            return factor.solve(rhs)
        from sksparse.cholmod import CholmodNotPositiveDefiniteError, analyze
        symmetric = sp.csc_matrix((k_free.data, k_free.indices, k_free.indptr), shape=k_free.shape)  # K = K^T
        pattern = (k_free.shape, k_free.indptr.tobytes(), k_free.indices.tobytes())
        if pattern != self._pattern:
            self._analysis, self._pattern = analyze(symmetric, mode="supernodal"), pattern
        try:
            return self._analysis.cholesky(symmetric)(rhs)
        except CholmodNotPositiveDefiniteError as error:
            raise _indefinite(env) from error


def _indefinite(env: int) -> RuntimeError:
    return RuntimeError(f"env {env}: the free nodes' Hessian is not positive definite (an unstable equilibrium): "
                        "the Jacobian is not defined")
