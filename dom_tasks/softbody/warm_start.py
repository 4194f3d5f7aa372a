"""Warm start of a quasi-static solve: extrapolate the body's motion over the last solves.

The equilibrium positions x(g) are a smooth function of the grasps' positions g. Over a solve that moves
the grasped nodes by m = s m1 (m1 the last solve's motion), Taylor's expansion about the last state gives the
body's displacement ``d = s d1 + s (1 + s) / 2 * H[m1, m1]`` (d1 the last solve's displacement, H the second
derivative of x). Where the motion before, m2, was along the same line too (m1 = r m2), the last two
displacements measure that curvature: ``H[m1, m1] = 2 r (d1 - r d2) / (r + 1)`` (d2 the displacement before),
so the prediction is second order, ``d = s d1 + s (1 + s) r / (r + 1) * (d1 - r d2)``: for a steady motion
(r = s = 1) that is ``2 d1 - d2``. Otherwise it is first order (``s d1``). Measured on the slit sponge along
the bench motion (``tools/bench_softbody.py --parts``): a solve's first relative force residual is 1.8e-4 with
the second-order guess, 3.5e-3 with the first-order one (median of solves 4-20).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from dom_tasks.softbody.model import SoftBodyModel
from dom_tasks.softbody.node_kernels import NodeOps
from dom_tasks.softbody.potential import EnergyAt, Potential

COLLINEAR = 0.05  # a motion is along the line of another when it is off that line by at most this fraction of it


class WarmStart:
    """What the last two solves leave for the next one's initial guess, its updates launched by ``ops``.

    Attributes:
        model: the model whose solves it follows.
        displacement: (num_envs * N,) vec3d Warp array, the body's displacement over the last solve, m.
        previous_displacement: the same over the solve before it, m.
        motion: (num_envs, K, 3) float64 the grasped nodes' motion over the last solve, m (zero in envs that
            did not converge); None: nothing to extrapolate from.
        previous_motion: the same over the solve before it (None: only a first-order guess).
        min_volume_ratio: (num_envs,) float64 smallest tet V / V0 after the last solve.
    """

    def __init__(self, model: SoftBodyModel, ops: NodeOps):
        self.model, self._ops = model, ops
        self.num_envs, self.num_nodes = model.num_envs, model.num_nodes
        self.displacement, self.previous_displacement, self._direction = (
            wp.zeros(model.num_envs * model.num_nodes, dtype=wp.vec3d, device=model.device) for _ in range(3))
        self.motion: np.ndarray | None = None
        self.previous_motion: np.ndarray | None = None
        self.min_volume_ratio: np.ndarray | None = None

    def clear(self) -> None:
        """Forget the last solves: the next :meth:`apply` does nothing."""
        self.motion = self.previous_motion = None

    def memory(self) -> dict[str, np.ndarray]:
        """Copies, each (num_envs, D): ``warm_start`` 1.0 where there is a last solve to extrapolate from (2.0:
        the one before it too), ``warm_displacement`` and ``warm_previous_displacement`` (N * 3,) m,
        ``warm_motion`` and ``warm_previous_motion`` (K * 3,) m and ``warm_min_volume_ratio`` (1,) (zero where
        not known; K: the model's grasped nodes now)."""
        envs, grasped = self.num_envs, self.model.grasps.local.shape[1]
        known = 0 if self.motion is None else 1 if self.previous_motion is None else 2

        def flat(motion):
            return np.zeros((envs, grasped * 3)) if motion is None else motion.reshape(envs, -1).copy()

        return dict(warm_start=np.full((envs, 1), float(known)),
                    warm_displacement=self.displacement.numpy().reshape(envs, -1).copy(),
                    warm_previous_displacement=self.previous_displacement.numpy().reshape(envs, -1).copy(),
                    warm_motion=flat(self.motion), warm_previous_motion=flat(self.previous_motion),
                    warm_min_volume_ratio=self.min_volume_ratio.reshape(envs, 1).copy() if known
                    else np.zeros((envs, 1)))

    def restore_memory(self, memory: dict[str, np.ndarray]) -> None:
        """Put back what :meth:`memory` returned (of a warm start of the same model)."""
        envs = self.num_envs
        for key, array in (("warm_displacement", self.displacement),
                           ("warm_previous_displacement", self.previous_displacement)):
            values = np.asarray(memory[key], dtype=np.float64).reshape(-1, 3)
            array.assign(wp.array(values, dtype=wp.vec3d, device=array.device))
        known = float(np.asarray(memory["warm_start"]).reshape(-1)[0])
        self.clear()
        if not known:
            return
        self.motion = np.asarray(memory["warm_motion"], dtype=np.float64).reshape(envs, -1, 3).copy()
        if known > 1:
            self.previous_motion = np.asarray(memory["warm_previous_motion"],
                                              dtype=np.float64).reshape(envs, -1, 3).copy()
        self.min_volume_ratio = np.asarray(memory["warm_min_volume_ratio"], dtype=np.float64).reshape(envs).copy()

    def remember(self, x: wp.array, x_before: wp.array, motion: np.ndarray, min_ratio: np.ndarray) -> None:
        """Keep a solve's displacement ``x - x_before`` (flat vec3d, m), grasped-node ``motion`` (E, K, 3) and
        final smallest volume ratio ``min_ratio`` (E,); the last solve's become the previous ones."""
        wp.copy(self.previous_displacement, self.displacement)
        self._ops.line_step(x, x_before, -1.0, self.displacement)
        self.previous_motion = self.motion
        self.motion, self.min_volume_ratio = motion, min_ratio

    def apply(self, potential: Potential, x: wp.array, motion: np.ndarray, trial: wp.array) -> EnergyAt | None:
        """Initial guess in ``x`` (in place) for grasped nodes about to move by ``motion`` (E, K, 3): where the
        last solve moved them along a similar direction, add the extrapolated displacement of the whole body
        (the module's rule, with ``s`` the projection of the new motion on the old, at most 2), unless that
        would more than halve the smallest tet volume ratio. The Newton iterations then only correct the
        error of the guess (only the residual decides). ``trial`` (like ``x``) is work space. Returns the energy
        at the new ``x`` where every env took the guess (the Newton iterations start from it), else None."""
        if self.motion is None:
            return None
        scale = np.clip(_projection(motion, self.motion), 0.0, 2.0)
        if not np.any(scale > 0):
            return None
        curvature = np.zeros(self.num_envs)
        if self.previous_motion is not None:
            ratio = _projection(self.motion, self.previous_motion)
            steady = ((ratio > 0) & _collinear(self.motion, self.previous_motion, ratio)
                      & _collinear(motion, self.motion, scale))
            curvature = np.where(steady, scale * (1 + scale) * ratio / np.maximum(ratio + 1, 1e-300), 0.0)
        else:
            ratio = np.zeros(self.num_envs)
        self._ops.combine(self.displacement, scale + curvature, self.previous_displacement, -curvature * ratio,
                          self._direction)
        guess = potential.energy_along(x, self._direction, 1.0, trial)
        take = (scale > 0) & (guess.min_volume_ratio > 0.5 * self.min_volume_ratio)
        self._ops.select_envs(trial, take, x)
        return guess if take.all() else None


def _projection(motion: np.ndarray, onto: np.ndarray) -> np.ndarray:
    """(E,) the factor s minimising |motion - s onto| per env (zero where ``onto`` is zero); (E, K, 3) each."""
    onto_sq = np.einsum("ekc,ekc->e", onto, onto)
    return np.where(onto_sq > 0, np.einsum("ekc,ekc->e", motion, onto) / np.maximum(onto_sq, 1e-300), 0.0)


def _collinear(motion: np.ndarray, onto: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """(E,) bool: ``motion`` is ``factor`` times ``onto`` to :data:`COLLINEAR` of its size."""
    off = motion - factor[:, None, None] * onto
    return np.einsum("ekc,ekc->e", off, off) <= COLLINEAR ** 2 * np.einsum("ekc,ekc->e", motion, motion)
