"""Grasps: sets of mesh nodes held rigidly by grasp frames (kinematic nodes), part of a
:class:`~dom_tasks.softbody.model.SoftBodyModel`.

Grasp g holds nodes ``node_ids[g]``; the K grasped nodes of all grasps, concatenated in grasp order, are
"the grasped nodes" of the (num_envs, K, 3) arrays below. Poses are (num_envs, G, 7): metres and a unit
quaternion in wxyz order.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from dom_tasks.softbody.poses import quat_conjugate, quat_rotate, quat_to_matrix, validate_poses


class GraspSet:
    """The grasps of a model: which nodes each holds, where they sit in its frame and its initial pose.

    Attributes:
        node_ids: per grasp, its (K_g,) int32 node ids (the grasps' sets are disjoint).
        local: (num_envs, K, 3) float64 grasped nodes' positions in their grasp frame, metres.
        initial_poses: (num_envs, G, 7) float64 grasp frame poses when the grasps were added (what a
            state's reset restores).
        fixed: (N,) int32 Warp array, 1 on grasped nodes (the same for every env).
        node, owner: (K,) int32 Warp arrays: the grasped nodes' ids and the index of their grasp.
        local_warp: (num_envs * K,) vec3d Warp array of ``local``.
    """

    def __init__(self, num_envs: int, num_nodes: int, device):
        self.num_envs, self.num_nodes, self.device = num_envs, num_nodes, device
        self.node_ids: list[np.ndarray] = []
        self.local = np.zeros((num_envs, 0, 3))
        self.initial_poses = np.zeros((num_envs, 0, 7))
        self._fixed = np.zeros(num_nodes, dtype=np.int32)
        self._owner = np.zeros(0, dtype=np.int32)
        self._upload()

    def __len__(self) -> int:
        return len(self.node_ids)

    def add(self, node_ids, frame_pose, positions: np.ndarray) -> int:
        """Attach nodes ``node_ids`` (K_g,) rigidly to a grasp frame now at ``frame_pose`` ((7,) for every env,
        or (num_envs, 7); numpy or torch), the nodes at ``positions`` (num_envs, N, 3) metres keeping their
        offsets in the frame. Returns the new grasp's index."""
        ids = np.asarray(node_ids)
        if ids.ndim != 1 or len(ids) == 0 or not np.issubdtype(ids.dtype, np.integer):
            raise ValueError("node_ids must be a non-empty 1-D integer array")
        if ids.min() < 0 or ids.max() >= self.num_nodes or len(np.unique(ids)) != len(ids):
            raise ValueError(f"node_ids must be unique ids in [0, {self.num_nodes})")
        if np.any(self._fixed[ids]):
            raise ValueError("some nodes already belong to another grasp")
        pose = np.asarray(frame_pose.detach().cpu() if hasattr(frame_pose, "detach") else frame_pose)
        pose = validate_poses(np.broadcast_to(pose, (self.num_envs, 7)), (self.num_envs,))
        x = positions[:, ids]  # (E, K_g, 3)
        local = quat_rotate(quat_conjugate(pose[:, None, 3:]), x - pose[:, None, :3])
        self.node_ids.append(ids.astype(np.int32))
        self.local = np.concatenate([self.local, local], axis=1)
        self.initial_poses = np.concatenate([self.initial_poses, pose[:, None]], axis=1)
        self._owner = np.concatenate([self._owner, np.full(len(ids), len(self) - 1, np.int32)])
        self._fixed[ids] = 1
        self._upload()
        return len(self) - 1

    def node_positions(self, poses: np.ndarray) -> np.ndarray:
        """(num_envs, K, 3) positions of the grasped nodes, metres, with the frames at ``poses`` (E, G, 7)
        (each grasp's rotation matrix applied to its block of nodes: a tenth of the time of rotating every
        node by its quaternion, which the solver paid four times a solve)."""
        out = np.empty_like(self.local)
        start = 0
        for g, ids in enumerate(self.node_ids):
            stop = start + len(ids)
            rotation = quat_to_matrix(poses[:, g, 3:])  # (E, 3, 3)
            out[:, start:stop] = poses[:, g, None, :3] + np.matmul(self.local[:, start:stop],
                                                                    rotation.transpose(0, 2, 1))
            start = stop
        return out

    def _upload(self) -> None:
        nodes = np.concatenate(self.node_ids) if self.node_ids else np.zeros(0, np.int32)
        self.fixed = wp.array(self._fixed, dtype=wp.int32, device=self.device)
        self.node = wp.array(nodes, dtype=wp.int32, device=self.device)
        self.owner = wp.array(self._owner, dtype=wp.int32, device=self.device)
        self.local_warp = wp.array(self.local.reshape(-1, 3), dtype=wp.vec3d, device=self.device)
