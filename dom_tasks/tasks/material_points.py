"""Material points: fixed points of the sponge's material, each a barycentric combination of one tet's nodes.

A task's material points (its features' ground truth) are chosen on the default mesh (pitch 0.01 m), where each
is a node. On a mesh of another pitch (the ``mesh_pitch`` task option) the same points of the material are
embedded in the tets that hold them, so that features, targets and errors mean the same material everywhere.
A point on a slit face is embedded on its own side of the slit (the side of the tets around its node).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dom_tasks.softbody import TetMesh

_SIDE_PROBE = 0.1  # how far towards its tets' centroid a point is moved to pick its side, of that distance


@dataclass(frozen=True)
class MaterialPoints:
    """P material points of a tet mesh of N nodes.

    Attributes:
        nodes: (P, 4) int64 node ids of the tet holding each point.
        weights: (P, 4) float64 barycentric weights (non-negative, each row sums to 1): a point's position is
            ``sum_k weights[p, k] * x[nodes[p, k]]``, m.
    """

    nodes: np.ndarray
    weights: np.ndarray

    @classmethod
    def of_nodes(cls, node_ids: np.ndarray) -> MaterialPoints:
        """The points at nodes ``node_ids`` (P,) themselves (weight 1 on the node: positions are exact copies)."""
        ids = np.asarray(node_ids, dtype=np.int64)
        nodes = np.repeat(ids[:, None], 4, axis=1)
        weights = np.zeros((len(ids), 4))
        weights[:, 0] = 1.0
        return cls(nodes, weights)

    @classmethod
    def embed(cls, mesh: TetMesh, source: TetMesh, node_ids: np.ndarray) -> MaterialPoints:
        """The points at nodes ``node_ids`` of mesh ``source``, embedded in ``mesh`` (both in one rest frame,
        m): each in the tet of ``mesh`` that holds it, on the side of the material its node's tets are on;
        a point just outside ``mesh`` (a boundary snapped to another voxel grid) gets its nearest tet's
        clamped weights."""
        ids = np.asarray(node_ids, dtype=np.int64)
        points = source.vertices[ids].astype(np.float64)
        centroids = source.vertices[source.tets].astype(np.float64).mean(axis=1)  # (M_source, 3)
        sides = np.stack([centroids[np.any(source.tets == i, axis=1)].mean(axis=0) for i in ids])
        probes = points + _SIDE_PROBE * (sides - points)
        corners = mesh.vertices[mesh.tets].astype(np.float64)  # (M, 4, 3)
        tets = np.argmax(_barycentric(corners, probes).min(axis=2), axis=0)  # (P,): the tet holding each probe
        weights = np.clip(_barycentric_each(corners[tets], points), 0.0, None)
        return cls(mesh.tets[tets].astype(np.int64), weights / weights.sum(axis=1, keepdims=True))

    @property
    def node_ids(self) -> np.ndarray:
        """(P,) the node of largest weight of each point (the point itself on the default mesh)."""
        return self.nodes[np.arange(len(self.nodes)), np.argmax(self.weights, axis=1)]

    def positions(self, x: np.ndarray) -> np.ndarray:
        """(..., P, 3) the points' positions given node positions ``x`` (..., N, 3), m."""
        return np.einsum("...pkc,pk->...pc", x[..., self.nodes, :], self.weights)

    def positions_torch(self, x: torch.Tensor) -> torch.Tensor:
        """:meth:`positions` of a torch tensor (..., N, 3), on its device and in its dtype."""
        nodes = torch.as_tensor(self.nodes, device=x.device)
        weights = torch.as_tensor(self.weights, device=x.device, dtype=x.dtype)
        return (x[..., nodes, :] * weights[..., None]).sum(dim=-2)

    def __len__(self) -> int:
        return len(self.nodes)


def _barycentric_each(corners: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(P, 4) barycentric coordinates of each point of ``points`` (P, 3) in its own tet of ``corners``
    (P, 4, 3)."""
    edges = np.swapaxes(corners[:, 1:] - corners[:, :1], 1, 2)  # (P, 3, 3)
    local = np.einsum("pij,pj->pi", np.linalg.inv(edges), points - corners[:, 0])
    return np.concatenate([1.0 - local.sum(axis=1, keepdims=True), local], axis=1)


def _barycentric(corners: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(M, P, 4) barycentric coordinates of ``points`` (P, 3) in tets of ``corners`` (M, 4, 3)."""
    edges = np.swapaxes(corners[:, 1:] - corners[:, :1], 1, 2)  # (M, 3, 3), columns v_k - v_0
    local = np.einsum("mij,mpj->mpi", np.linalg.inv(edges), points[None] - corners[:, None, 0])
    return np.concatenate([1.0 - local.sum(axis=2, keepdims=True), local], axis=2)
