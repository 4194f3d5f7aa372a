"""The ground-truth ROI error split into what the sponge's shape shows and what it hides.

A material point can be off its target in two ways: off the target *surface* (the shape differs there: a
camera sees it), or on the target surface but at the wrong place along it (the material slid: a smooth,
textureless surface looks the same, so no perception from geometry alone can see it). For a material point
``p`` with target ``p*`` and ``c`` the point of the target surface nearest to ``p``:

    normal = |p - c|      (the shape's error at p: the distance to the target surface)
    along  = |c - p*|     (how far along the target surface the material is from where it belongs)

``|p - p*| <= normal + along``. Both are m, per point; :func:`surface_split` also gives the norms over the
ROI, comparable with the task's ROI error norm (``info["true_error_norm"]``).

Closest points use trimesh's point-triangle routine (Ericson's ``ClosestPtPointTriangle``; trimesh comes with
ManiSkill) over candidate triangles from a k-d tree of triangle centroids; a second, radius query makes the
candidates provably complete, so the distance is exact without trimesh's optional ``rtree``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree
from trimesh.triangles import closest_point


class SurfaceSplit(NamedTuple):
    """The ROI error of ``M`` material points split at the target surface.

    Attributes:
        normal: (M,) m, each point's distance to the target surface.
        along: (M,) m, from the surface point nearest each point to that point's target.
        total: (M,) m, each point's distance to its target.
    """

    normal: np.ndarray
    along: np.ndarray
    total: np.ndarray

    def norms(self) -> tuple[float, float, float]:
        """``(normal, along, total)`` norms over the points, m (``total`` is the ROI error norm)."""
        return float(np.linalg.norm(self.normal)), float(np.linalg.norm(self.along)), float(np.linalg.norm(self.total))


class TriangleSurface:
    """A triangle mesh's closest-point queries.

    Args:
        vertices: (V, 3) m.
        faces: (F, 3) int, indices into ``vertices``.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3 or not len(faces):
            raise ValueError(f"need vertices (V, 3) and faces (F >= 1, 3), got {vertices.shape} and {faces.shape}")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise ValueError(f"faces index vertices 0..{len(vertices) - 1}, got {faces.min()}..{faces.max()}")
        self.triangles = vertices[faces]  # (F, 3, 3)
        centroids = self.triangles.mean(axis=1)
        self._radius = float(np.linalg.norm(self.triangles - centroids[:, None], axis=2).max())
        self._tree = cKDTree(centroids)

    def closest(self, points: np.ndarray, candidates: int = 8) -> np.ndarray:
        """(M, 3) m, the point of the surface nearest to each of ``points`` (M, 3) m."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        k = min(candidates, len(self.triangles))
        _, first = self._tree.query(points, k=k)
        best = self._nearest(points, np.asarray(first).reshape(len(points), k))
        # a triangle nearer than the best so far has its centroid within that distance plus the largest radius
        reach = np.linalg.norm(points - best, axis=1) + self._radius
        for i, near in enumerate(self._tree.query_ball_point(points, reach)):
            best[i] = self._nearest(points[i : i + 1], np.asarray(near)[None])[0]
        return best

    def _nearest(self, points: np.ndarray, triangle_ids: np.ndarray) -> np.ndarray:
        """For each point (M, 3) the nearest point over its triangles ``triangle_ids`` (M, K)."""
        m, k = triangle_ids.shape
        on = closest_point(self.triangles[triangle_ids.reshape(-1)], np.repeat(points, k, axis=0)).reshape(m, k, 3)
        pick = np.linalg.norm(on - points[:, None], axis=2).argmin(axis=1)
        return on[np.arange(m), pick]


def surface_split(points: np.ndarray, target_points: np.ndarray, target_surface: TriangleSurface) -> SurfaceSplit:
    """Split the error of material points ``points`` (M, 3) m against ``target_points`` (M, 3) m at
    ``target_surface`` (the sponge's surface at the target)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    target_points = np.asarray(target_points, dtype=np.float64).reshape(-1, 3)
    if points.shape != target_points.shape:
        raise ValueError(f"points {points.shape} and target_points {target_points.shape} differ")
    nearest = target_surface.closest(points)
    return SurfaceSplit(normal=np.linalg.norm(points - nearest, axis=1),
                        along=np.linalg.norm(nearest - target_points, axis=1),
                        total=np.linalg.norm(points - target_points, axis=1))
