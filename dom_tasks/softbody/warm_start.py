"""Warm start of a quasi-static solve: extrapolate the body's motion over the last solve."""

from __future__ import annotations

import numpy as np
import warp as wp

from dom_tasks.softbody import node_kernels as nk
from dom_tasks.softbody.model import SoftBodyModel
from dom_tasks.softbody.potential import Potential


class WarmStart:
    """What one solve leaves for the next one's initial guess.

    Attributes:
        model: the model whose solves it follows.
        displacement: (num_envs * N,) vec3d Warp array, the body's displacement over the last solve, m.
        motion: (num_envs, K, 3) float64 the grasped nodes' motion over the last solve, m (zero in envs that
            did not converge); None: nothing to extrapolate from.
        min_volume_ratio: (num_envs,) float64 smallest tet V / V0 after the last solve.
    """

    def __init__(self, model: SoftBodyModel):
        self.model = model
        self.num_envs, self.num_nodes = model.num_envs, model.num_nodes
        self.displacement = wp.zeros(model.num_envs * model.num_nodes, dtype=wp.vec3d, device=model.device)
        self.motion: np.ndarray | None = None
        self.min_volume_ratio: np.ndarray | None = None

    def clear(self) -> None:
        """Forget the last solve: the next :meth:`apply` does nothing."""
        self.motion = None

    def memory(self) -> dict[str, np.ndarray]:
        """Copies, each (num_envs, D): ``warm_start`` 1.0 where there is a last solve to extrapolate from,
        ``warm_displacement`` (N * 3,) m, ``warm_motion`` (K * 3,) m and ``warm_min_volume_ratio`` (1,) (zero
        without a last solve; K: the model's grasped nodes now)."""
        envs, grasped = self.num_envs, self.model.grasps.local.shape[1]
        known = self.motion is not None
        return dict(warm_start=np.full((envs, 1), float(known)),
                    warm_displacement=self.displacement.numpy().reshape(envs, -1).copy(),
                    warm_motion=self.motion.reshape(envs, -1).copy() if known else np.zeros((envs, grasped * 3)),
                    warm_min_volume_ratio=self.min_volume_ratio.reshape(envs, 1).copy() if known
                    else np.zeros((envs, 1)))

    def restore_memory(self, memory: dict[str, np.ndarray]) -> None:
        """Put back what :meth:`memory` returned (of a warm start of the same model)."""
        envs = self.num_envs
        displacement = np.asarray(memory["warm_displacement"], dtype=np.float64).reshape(-1, 3)
        self.displacement.assign(wp.array(displacement, dtype=wp.vec3d, device=self.displacement.device))
        if not float(np.asarray(memory["warm_start"]).reshape(-1)[0]):
            self.clear()
            return
        self.motion = np.asarray(memory["warm_motion"], dtype=np.float64).reshape(envs, -1, 3).copy()
        self.min_volume_ratio = np.asarray(memory["warm_min_volume_ratio"], dtype=np.float64).reshape(envs).copy()

    def remember(self, x: wp.array, x_before: wp.array, motion: np.ndarray, min_ratio: np.ndarray) -> None:
        """Keep a solve's displacement ``x - x_before`` (flat vec3d, m), grasped-node ``motion`` (E, K, 3) and
        final smallest volume ratio ``min_ratio`` (E,)."""
        nk.line_step(x, x_before, np.full(self.num_envs, -1.0), self.num_nodes, self.displacement)
        self.motion, self.min_volume_ratio = motion, min_ratio

    def apply(self, potential: Potential, x: wp.array, motion: np.ndarray, trial: wp.array) -> None:
        """Initial guess in ``x`` (in place) for grasped nodes about to move by ``motion`` (E, K, 3): where the
        last solve moved them along a similar direction, add its displacement of the whole body, scaled by the
        projection of the new motion on the old (at most 2x), unless that would more than halve the smallest
        tet volume ratio. The Newton iterations then only correct the change of the motion (only the
        residual decides). ``trial`` (like ``x``) is work space."""
        if self.motion is None:
            return
        old = self.motion
        old_sq = np.einsum("ekc,ekc->e", old, old)
        scale = np.where(old_sq > 0, np.einsum("ekc,ekc->e", motion, old) / np.maximum(old_sq, 1e-300), 0.0)
        scale = np.clip(scale, 0.0, 2.0)
        if not np.any(scale > 0):
            return
        _, ratio = potential.energy_along(x, self.displacement, scale, trial)
        take = (scale > 0) & (ratio > 0.5 * self.min_volume_ratio)
        nk.select_envs(trial, take, self.num_nodes, x)
