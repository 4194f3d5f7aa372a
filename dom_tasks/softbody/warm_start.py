"""Warm start of a quasi-static solve: extrapolate the body's motion over the last solves.

The equilibrium positions x(g) are a smooth function of the grasps' positions g. Over a solve that moves
the grasped nodes by m, the body's displacement is to first order the linear response to m. The last solves
measured that response along their own motions m_1..m_W (newest first) as displacements d_1..d_W, so where m
is a combination of them, ``m ~ sum_w c_w m_w`` (least squares over the :data:`WINDOW` last solves), the guess is
``d = sum_w c_w d_w``. Along a steady line that is only first order: where the new motion is ``s m1`` and the
one before was along the same line too (m1 = r m2), the last two displacements measure the curvature
(Taylor's expansion about the last state gives ``d = s d1 + s (1 + s) / 2 * H[m1, m1]``, H the second
derivative of x, and ``H[m1, m1] = 2 r (d1 - r d2) / (r + 1)``), so the guess is second order,
``d = s d1 + s (1 + s) r / (r + 1) * (d1 - r d2)``: for a steady motion (r = s = 1) that is ``2 d1 - d2``.

Measured by ``tools/bench_softbody.py --parts`` (the first relative force residual of a solve, after the
guess): along the steady line of the solve bench, second order against the last solve's response alone; along
a turning motion (grasp 1 on a circle, turning as it goes), the window of four solves against the last one.
The numbers are in ``docs/softbody.md``.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from dom_tasks.softbody.launcher import HostArray
from dom_tasks.softbody.model import SoftBodyModel
from dom_tasks.softbody.node_kernels import NodeOps
from dom_tasks.softbody.potential import EnergyAt, Potential

COLLINEAR = 0.05  # a motion is along the line of another when it is off that line by at most this fraction of it
WINDOW = 4  # solves whose motions the next one is fitted to (``tools/bench_softbody.py --parts``, docs/softbody.md)
RCOND = 1e-6  # relative singular value below which a window's motions count as dependent (pinv cut-off)


class WarmStart:
    """What the last :data:`WINDOW` solves leave for the next one's initial guess, its updates launched by
    ``ops``.

    Attributes:
        model: the model whose solves it follows.
        count: how many of the last solves the window holds (0: nothing to extrapolate from; 1: the last
            solve's response only, first order).
        min_volume_ratio: (num_envs,) float64 smallest tet V / V0 after the last solve (None before one).
    """

    def __init__(self, model: SoftBodyModel, ops: NodeOps):
        self.model, self._ops = model, ops
        self.num_envs, self.num_nodes = model.num_envs, model.num_nodes
        size, device = model.num_envs * model.num_nodes, model.device
        # ring buffers, slot (newest + k) % WINDOW holds the k-th last solve's
        self._displacements = wp.zeros((WINDOW, size), dtype=wp.vec3d, device=device)  # m
        self._rows = [self._displacements[w] for w in range(WINDOW)]  # (views made once: the launcher's keys)
        self._motions = np.zeros((WINDOW, model.num_envs, model.grasps.local.shape[1], 3))  # m, zero if failed
        self._newest = 0
        self._weights = HostArray((model.num_envs, WINDOW), wp.float64, device)
        self._direction = wp.zeros(size, dtype=wp.vec3d, device=device)
        self.count = 0
        self.min_volume_ratio: np.ndarray | None = None

    def clear(self) -> None:
        """Forget the last solves: the next :meth:`apply` does nothing."""
        self.count = 0

    def memory(self) -> dict[str, np.ndarray]:
        """Copies, each (num_envs, D): ``warm_start`` the number of solves held (:attr:`count`, D = 1),
        ``warm_displacements`` (WINDOW * N * 3,) m and ``warm_motions`` (WINDOW * K * 3,) m of the last solves
        newest first, ``warm_min_volume_ratio`` (1,) (zero where not known; K: the model's grasped nodes now)."""
        envs, order = self.num_envs, self._order()
        displacements = self._displacements.numpy()[order].reshape(WINDOW, envs, -1)
        return dict(warm_start=np.full((envs, 1), float(self.count)),
                    warm_displacements=displacements.transpose(1, 0, 2).reshape(envs, -1).copy(),
                    warm_motions=self._motions[order].transpose(1, 0, 2, 3).reshape(envs, -1).copy(),
                    warm_min_volume_ratio=(self.min_volume_ratio.reshape(envs, 1).copy() if self.count
                                           else np.zeros((envs, 1))))

    def restore_memory(self, memory: dict[str, np.ndarray]) -> None:
        """Put back what :meth:`memory` returned (of a warm start of the same model)."""
        envs = self.num_envs
        displacements = np.asarray(memory["warm_displacements"], dtype=np.float64).reshape(envs, WINDOW, -1, 3)
        self._displacements.assign(wp.array(displacements.transpose(1, 0, 2, 3).reshape(WINDOW, -1, 3),
                                            dtype=wp.vec3d, device=self._displacements.device))
        motions = np.asarray(memory["warm_motions"], dtype=np.float64).reshape(envs, WINDOW, -1, 3)
        self._motions = motions.transpose(1, 0, 2, 3).copy()
        self._newest = 0
        self.count = int(np.asarray(memory["warm_start"]).reshape(-1)[0])
        self.min_volume_ratio = np.asarray(memory["warm_min_volume_ratio"], dtype=np.float64).reshape(envs).copy()

    def remember(self, x: wp.array, x_before: wp.array, motion: np.ndarray, min_ratio: np.ndarray) -> None:
        """Keep a solve's displacement ``x - x_before`` (flat vec3d, m), grasped-node ``motion`` (E, K, 3) and
        final smallest volume ratio ``min_ratio`` (E,): the newest of the window, in place of the oldest."""
        if motion.shape != self._motions.shape[1:]:  # another set of grasped nodes: the window starts again
            self._motions, self.count = np.zeros((WINDOW, *motion.shape)), 0
        self._newest = (self._newest - 1) % WINDOW
        self._ops.line_step(x, x_before, -1.0, self._rows[self._newest])
        self._motions[self._newest] = motion
        self.count = min(self.count + 1, WINDOW)
        self.min_volume_ratio = min_ratio

    def apply(self, potential: Potential, x: wp.array, motion: np.ndarray, trial: wp.array) -> EnergyAt | None:
        """Initial guess in ``x`` (in place) for grasped nodes about to move by ``motion`` (E, K, 3): the
        extrapolated displacement of the whole body by the module's rule (second order along a steady line,
        else the window's fit), unless that would more than halve the smallest tet volume ratio. The Newton
        iterations then only correct the error of the guess (only the residual decides). ``trial`` (like
        ``x``) is work space. Returns the energy at the new ``x`` where every env took the guess (the Newton
        iterations start from it), else None."""
        if self.count == 0:
            return None
        order = self._order()[:self.count]
        known = self._motions[order].reshape(self.count, self.num_envs, -1).transpose(1, 2, 0)  # (E, 3K, count)
        fit = np.linalg.pinv(known, rcond=RCOND) @ motion.reshape(self.num_envs, -1, 1)
        weights = np.zeros((self.num_envs, WINDOW))
        weights[:, order] = fit[..., 0]
        if self.count > 1:
            m1, m2 = self._motions[order[0]], self._motions[order[1]]
            scale, ratio = _projection(motion, m1), _projection(m1, m2)
            steady = (scale > 0) & (ratio > 0) & _collinear(m1, m2, ratio) & _collinear(motion, m1, scale)
            scale = np.minimum(scale, 2.0)
            curvature = scale * (1 + scale) * ratio / np.maximum(ratio + 1, 1e-300)
            weights[steady] = 0.0
            weights[steady, order[0]] = (scale + curvature)[steady]
            weights[steady, order[1]] = (-curvature * ratio)[steady]
        self._weights.write(weights)
        self._ops.mix(self._displacements, self._weights, self._direction)
        guess = potential.energy_along(x, self._direction, 1.0, trial)
        take = np.any(weights != 0.0, axis=1) & (guess.min_volume_ratio > 0.5 * self.min_volume_ratio)
        self._ops.select_envs(trial, take, x)
        return guess if take.all() else None

    def _order(self) -> np.ndarray:
        """(WINDOW,) the ring slots newest first."""
        return (self._newest + np.arange(WINDOW)) % WINDOW


def _projection(motion: np.ndarray, onto: np.ndarray) -> np.ndarray:
    """(E,) the factor s minimising |motion - s onto| per env (zero where ``onto`` is zero); (E, K, 3) each."""
    onto_sq = np.einsum("ekc,ekc->e", onto, onto)
    return np.where(onto_sq > 0, np.einsum("ekc,ekc->e", motion, onto) / np.maximum(onto_sq, 1e-300), 0.0)


def _collinear(motion: np.ndarray, onto: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """(E,) bool: ``motion`` is ``factor`` times ``onto`` to :data:`COLLINEAR` of its size."""
    off = motion - factor[:, None, None] * onto
    return np.einsum("ekc,ekc->e", off, off) <= COLLINEAR ** 2 * np.einsum("ekc,ekc->e", motion, motion)
