"""The state of a soft-body simulation: what a solve changes.

A :class:`SoftBodyState` is made by :meth:`SoftBodyModel.state <dom_tasks.softbody.model.SoftBodyModel.state>`
and belongs to that model. It can be copied (:meth:`~SoftBodyState.copy`, :meth:`~SoftBodyState.assign`) and
put back to rest env by env (:meth:`~SoftBodyState.reset`), e.g. to branch or restart some envs of a batch.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import warp as wp

if TYPE_CHECKING:
    from dom_tasks.softbody.model import SoftBodyModel


@dataclass(eq=False)
class SoftBodyState:
    """Node positions and grasp poses of ``model.num_envs`` envs.

    Attributes:
        model: the model this state belongs to (its rest shape and initial grasp poses are what
            :meth:`reset` restores).
        node_positions: (num_envs * N,) vec3d Warp array on the model's device, metres; env e's node i is
            entry e * N + i. Updated in place, so views of it stay live.
        grasp_poses: (num_envs, G, 7) float64 grasp frame poses: metres, then a unit quaternion (w, x, y, z).
    """

    model: SoftBodyModel = field(repr=False)
    node_positions: wp.array
    grasp_poses: np.ndarray

    def positions(self) -> np.ndarray:
        """(num_envs, N, 3) float64 node positions, metres (a numpy copy)."""
        return self.node_positions.numpy().reshape(self.model.num_envs, self.model.num_nodes, 3).copy()

    def set_positions(self, positions) -> None:
        """Overwrite the node positions with ``positions`` (num_envs, N, 3), metres. Grasped nodes keep their
        frame-relative offsets, so move them consistently."""
        positions = np.asarray(positions, dtype=np.float64)
        shape = (self.model.num_envs, self.model.num_nodes, 3)
        if positions.shape != shape or not np.all(np.isfinite(positions)):
            raise ValueError(f"positions must be finite with shape {shape}")
        self.node_positions.assign(wp.array(positions.reshape(-1, 3), dtype=wp.vec3d, device=self.model.device))

    def copy(self) -> SoftBodyState:
        """An independent copy (new arrays) of this state, of the same model."""
        return SoftBodyState(self.model, wp.clone(self.node_positions), self.grasp_poses.copy())

    def assign(self, other: SoftBodyState) -> None:
        """Overwrite this state with the values of ``other``, a state of the same model (in place)."""
        if other.model is not self.model:
            raise ValueError("can only assign a state of the same model")
        wp.copy(self.node_positions, other.node_positions)
        self.grasp_poses = other.grasp_poses.copy()

    def reset(self, env_ids=None) -> None:
        """Put envs ``env_ids`` (default all) back to the rest positions with the grasps at their initial
        poses; the other envs keep their state."""
        envs = np.arange(self.model.num_envs) if env_ids is None else np.asarray(env_ids, dtype=np.int64)
        x = self.positions()
        x[envs] = self.model.rest_positions
        self.grasp_poses[envs] = self.model.grasps.initial_poses[envs]
        self.set_positions(x)
