"""The total potential of a soft body (Stable Neo-Hookean elastic energy + gravity + contact penalties) at
given node positions: energy terms, gradient and projected Hessian, evaluated by the Warp kernels.

Positions ``x`` are flat (num_envs * N,) vec3d Warp arrays, metres, as
:attr:`SoftBodyState.node_positions <dom_tasks.softbody.state.SoftBodyState.node_positions>`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import warp as wp

from dom_tasks.softbody import elastic_kernels as ek
from dom_tasks.softbody import node_kernels as nk
from dom_tasks.softbody.contact import contact_kernel
from dom_tasks.softbody.launcher import HostArray, Launcher
from dom_tasks.softbody.model import SoftBodyModel


class EnergyTerms(NamedTuple):
    """Potential energy per env, (num_envs,) float64 joules each."""

    elastic: np.ndarray
    gravity: np.ndarray
    contact: np.ndarray

    @property
    def total(self) -> np.ndarray:
        return self.elastic + self.gravity + self.contact


class EnergyAt(NamedTuple):
    """The total potential of a state and its smallest tet volume ratio V / V0, (num_envs,) float64 each
    (joules, unitless)."""

    energy: np.ndarray
    min_volume_ratio: np.ndarray


class Potential:
    """Evaluates the total potential of ``model``'s states on its device.

    The gradient evaluations write into these (num_envs * N,) vec3d buffers:

    Attributes:
        gradient: gradient of the total potential, N (minus the net force on each node).
        elastic_gradient: its elastic part, N.
        lift: after :meth:`evaluate_hessian`, ``-K d`` on the free nodes' rows, with d the prescribed step of
            the grasped nodes (zero elsewhere), N.
        launch: the :class:`~dom_tasks.softbody.launcher.Launcher` of its kernels (and of the solver's).
        ops: the :class:`~dom_tasks.softbody.node_kernels.NodeOps` on the model's node arrays.
    """

    def __init__(self, model: SoftBodyModel):
        self.model = model
        size, envs, dev = model.num_envs * model.num_nodes, model.num_envs, model.device
        self.gradient, self.elastic_gradient, self.lift, self._gravity_gradient = (
            wp.zeros(size, dtype=wp.vec3d, device=dev) for _ in range(4))
        self.launch = Launcher(dev)
        self.ops = nk.NodeOps(envs, model.num_nodes, self.launch)
        self._terms = tuple(HostArray(envs, wp.float64, dev) for _ in range(3))
        self._min_ratio = HostArray(envs, wp.float64, dev)
        self._sink = HostArray(envs, wp.float64, dev)
        self._norms = HostArray((envs, 3), wp.float64, dev)
        self._slope = HostArray(envs, wp.float64, dev)
        self._hessian_envs = HostArray(envs, wp.int32, dev)
        self._active_envs = HostArray(envs, wp.int32, dev)

    def energy(self, x: wp.array, envs: np.ndarray | None = None) -> tuple[EnergyTerms, np.ndarray]:
        """The energy terms at ``x`` and the smallest tet volume ratio V / V0 per env (num_envs,), in the
        ``envs`` (num_envs,) bool (None: all; the others' elastic energy is 0 and their ratio 1e30: not
        evaluated, the elastic term being the most of the cost)."""
        m = self.model
        elastic, gravity, contact = (t.write(0.0) for t in self._terms)
        min_ratio = self._min_ratio.write(1e30)
        self.launch(ek.elastic_energy_kernel, m.num_envs * m.num_tets,
                    [x, m.tets, m.dm_inv, m.rest_volume, *m.snh_constants, m.num_tets, m.num_nodes,
                     self._active(envs), elastic, min_ratio])
        self.launch(nk.gravity_kernel, x.shape[0], [x, m.mass, m.gravity, m.num_nodes, self._gravity_gradient,
                                                    self._gravity_gradient, gravity])
        self._contact(x, contact, self._gravity_gradient, self._hessian_envs.write(0))
        return EnergyTerms(*(t.read() for t in self._terms)), self._min_ratio.read()

    def energy_along(self, x: wp.array, direction: wp.array, alpha, out: wp.array,
                     envs: np.ndarray | None = None) -> EnergyAt:
        """Set ``out = x + alpha[env] * direction`` (``alpha`` (num_envs,), or a scalar for all); return its
        total energy and smallest tet volume ratio (in the ``envs``, as :meth:`energy`)."""
        self.ops.line_step(x, direction, alpha, out)
        terms, min_ratio = self.energy(out, envs)
        return EnergyAt(terms.total, min_ratio)

    def slope(self, direction: wp.array) -> np.ndarray:
        """(num_envs,) the directional derivative of the potential along ``direction`` over the free nodes, J
        per unit step, from the last gradient evaluation."""
        m = self.model
        self.launch(nk.directional_derivative_kernel, direction.shape[0],
                    [self.gradient, direction, m.grasps.fixed, m.num_nodes, self._slope.write(0.0)])
        return self._slope.read()

    def evaluate_gradient(self, x: wp.array, gradient: wp.array | None = None, envs: np.ndarray | None = None) -> None:
        """The gradient at ``x`` into ``gradient`` (default :attr:`gradient`), its elastic part into
        :attr:`elastic_gradient`, in the ``envs`` (num_envs,) bool (None: all; the others' rows hold gravity and
        contact only: their elastic part, the most of the cost, is not evaluated)."""
        self._evaluate(x, self.gradient if gradient is None else gradient, step=None, envs=None, active=envs)

    def evaluate_hessian(self, x: wp.array, step: wp.array, envs: np.ndarray | None = None) -> None:
        """The gradient at ``x`` (as :meth:`evaluate_gradient`), the projected Hessian into the values of
        ``model.pattern.matrix`` (grasped nodes' rows and columns identity) and :attr:`lift` of the grasped
        nodes' prescribed ``step`` ((num_envs * N,) vec3d, m, zero on free nodes), in the ``envs`` (num_envs,)
        bool (None: all): the other envs' blocks of the matrix are left as they were, their lift zero."""
        self._evaluate(x, self.gradient, step, np.ones(self.model.num_envs, dtype=bool) if envs is None else envs)

    def residuals(self) -> np.ndarray:
        """(num_envs,) relative force residual of the last gradient evaluation: |free-node gradient| divided
        by |elastic forces| + |gravity forces| (a floor keeps it defined at an unloaded rest state)."""
        m = self.model
        self.launch(nk.residual_norms_kernel, self.gradient.shape[0],
                    [self.gradient, self.elastic_gradient, m.mass, m.gravity, m.grasps.fixed, m.num_nodes,
                     self._norms.write(0.0)])
        sq = self._norms.read()
        floor = 1e-6 * m.material.youngs_modulus * m.min_edge_length ** 2
        return np.sqrt(sq[:, 0]) / (np.sqrt(sq[:, 1]) + np.sqrt(sq[:, 2]) + floor)

    def grasp_forces(self, x: wp.array) -> np.ndarray:
        """(num_envs, G, 3) force, newtons, that the body at ``x`` exerts on each grasp frame (the sum over its
        nodes of the potential's gradient)."""
        m = self.model
        self.evaluate_gradient(x)
        gradient = self.gradient.numpy().reshape(m.num_envs, m.num_nodes, 3)
        return np.stack([gradient[:, ids].sum(axis=1) for ids in m.grasps.node_ids], axis=1) \
            if m.num_grasps else np.zeros((m.num_envs, 0, 3))

    def _evaluate(self, x: wp.array, gradient: wp.array, step: wp.array | None, envs: np.ndarray | None,
                  active: np.ndarray | None = None) -> None:
        """The gradient at ``x`` in the ``active`` (num_envs,) bool envs (None: all), and with ``step`` the
        Hessian and lift in the ``envs`` (num_envs,) bool."""
        m, p = self.model, self.model.pattern
        with_hessian = step is not None
        self.elastic_gradient.zero_()
        hessian_envs = self._hessian_envs.write(envs if with_hessian else 0)
        if with_hessian:
            if envs.all():
                p.matrix.values.zero_()
            else:
                for env in np.flatnonzero(envs).tolist():
                    p.matrix.values[env * p.blocks_per_env:(env + 1) * p.blocks_per_env].zero_()
            self.lift.zero_()
        self.launch(ek.elastic_gradient_hessian_kernel, m.num_envs * m.num_tets,
                    [x, m.tets, m.dm_inv, m.rest_volume, *m.snh_constants, m.num_tets, m.num_nodes, m.grasps.fixed,
                     p.block_index, p.blocks_per_env, self._active(active), hessian_envs, 1,
                     self.lift if step is None else step,
                     self.elastic_gradient, p.matrix.values, self.lift])
        sink = self._sink.array  # the gravity energy, not wanted here
        self.launch(nk.gravity_kernel, x.shape[0],
                    [x, m.mass, m.gravity, m.num_nodes, self.elastic_gradient, gradient, sink])
        self._contact(x, sink, gradient, hessian_envs)
        if with_hessian:
            self.launch(nk.fixed_diagonal_kernel, x.shape[0],
                        [m.grasps.fixed, p.diag_index, m.num_nodes, p.blocks_per_env, p.matrix.values])

    def _active(self, envs: np.ndarray | None) -> wp.array:
        """The kernels' (num_envs,) int32 mask of the ``envs`` (num_envs,) bool to evaluate (None: all)."""
        return self._active_envs.write(1 if envs is None else envs)

    def _contact(self, x: wp.array, energy: wp.array, gradient: wp.array, hessian_envs: wp.array) -> None:
        """Adds the contact penalties' energy, gradient and (in the ``hessian_envs`` (num_envs,) int32 set to 1)
        free-node diagonal blocks."""
        m, p = self.model, self.model.pattern
        if m.contacts.empty:
            return
        self.launch(contact_kernel, m.num_envs * m.surface_nodes.shape[0],
                    [x, m.surface_nodes, m.contacts.planes, m.contacts.boxes, wp.float64(m.contact_stiffness),
                     m.num_nodes, m.grasps.fixed, p.diag_index, p.blocks_per_env, hessian_envs, energy,
                     gradient, p.matrix.values])
