"""Place a sponge between two facing clamps: its grasped node sets centred on the TCPs."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dom_tasks.softbody import TetMesh


def place_between_clamps(mesh: TetMesh, left_ids: np.ndarray, right_ids: np.ndarray,
                         height: float) -> tuple[TetMesh, float, Callable[[np.ndarray], np.ndarray]]:
    """Rigidly move ``mesh`` so the centroids of ``left_ids`` and ``right_ids`` lie on the world x axis
    at ``height`` m, symmetric about the origin, left at -x.

    Returns the placed mesh (its vertices are the material coordinates from now on), the distance between
    the two centroids, m (the TCP separation the arms must hold), and the map of rest-frame points
    ``(..., 3)`` to the world.
    """
    rest = mesh.vertices.astype(np.float64)
    left, right = rest[left_ids].mean(axis=0), rest[right_ids].mean(axis=0)
    span = right - left
    yaw = -np.arctan2(span[1], span[0])
    rotation = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    middle = rotation @ ((left + right) / 2)

    def to_world(points: np.ndarray) -> np.ndarray:
        return np.asarray(points, dtype=np.float64) @ rotation.T - middle + [0.0, 0.0, height]

    moved = TetMesh(vertices=to_world(rest).astype(np.float32), tets=mesh.tets, surface=mesh.surface)
    return moved, float(np.linalg.norm(span[:2])), to_world
