"""Tetrahedral mesh of a soft body in its rest configuration.

:class:`TetMesh` holds the rest node positions (the material coordinates, metres), positively oriented
tetrahedra and the outward boundary triangles, plus helpers that pick node sets by region (for grasps and
regions of interest).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Faces of a positively oriented tet (a, b, c, d) whose normals (right-hand rule) point outward.
_TET_FACES = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], dtype=np.int64)


@dataclass(frozen=True)
class TetMesh:
    """A tetrahedral mesh.

    Attributes:
        vertices: (N, 3) float32 rest positions, metres (material coordinates).
        tets: (M, 4) int32 node indices, each tet positively oriented (det[b-a, c-a, d-a] > 0).
        surface: (F, 3) int32 boundary triangles, counter-clockwise seen from outside (outward normals).
    """

    vertices: np.ndarray
    tets: np.ndarray
    surface: np.ndarray = field(repr=False)

    def __post_init__(self):
        """ValueError unless the shapes fit, the vertices are finite, the indices in range and every tet
        positively oriented and not degenerate (volume above 1e-9 of the largest)."""
        vertices, tets, surface = (np.asarray(a) for a in (self.vertices, self.tets, self.surface))
        if (vertices.ndim != 2 or vertices.shape[1] != 3 or tets.ndim != 2 or tets.shape[1] != 4
                or surface.ndim != 2 or surface.shape[1] != 3):
            raise ValueError(f"need vertices (N, 3), tets (M, 4) and surface (F, 3), got {vertices.shape}, "
                             f"{tets.shape} and {surface.shape}")
        if len(tets) == 0:
            raise ValueError("a TetMesh needs at least one tetrahedron")
        if not np.all(np.isfinite(vertices)):
            raise ValueError("mesh vertices contain NaN or inf")
        for name, ids in (("tet", tets), ("surface", surface)):
            if not np.issubdtype(ids.dtype, np.integer) or (ids.size and (ids.min() < 0 or ids.max() >= len(vertices))):
                raise ValueError(f"{name} node indices must be integers in [0, {len(vertices)})")
        volumes = signed_volumes(vertices.astype(np.float64), tets)
        bad = np.flatnonzero(volumes <= 1e-9 * np.abs(volumes).max())
        if len(bad):
            raise ValueError(f"{len(bad)} of {len(tets)} tets are inverted or degenerate (tet {bad[0]}: volume "
                             f"{volumes[bad[0]]:.3g}); a TetMesh needs positively oriented tets (from_tets "
                             "orients them)")

    @classmethod
    def from_tets(cls, vertices: np.ndarray, tets: np.ndarray) -> TetMesh:
        """Build a mesh from nodes (N, 3) and tets (M, 4): re-orients tets positively, drops unused nodes
        and extracts the boundary surface. Raises ValueError on non-finite vertices, bad indices and
        degenerate (zero-volume) tets."""
        vertices = np.asarray(vertices, dtype=np.float64)
        tets = np.asarray(tets, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or tets.ndim != 2 or tets.shape[1] != 4:
            raise ValueError(f"need vertices (N, 3) and tets (M, 4), got {vertices.shape} and {tets.shape}")
        if len(tets) == 0:
            raise ValueError("a TetMesh needs at least one tetrahedron")
        if not np.all(np.isfinite(vertices)):
            raise ValueError("mesh vertices contain NaN or inf")
        if tets.min() < 0 or tets.max() >= len(vertices):
            raise ValueError("tet node index out of range")
        used, tets = np.unique(tets, return_inverse=True)
        tets = tets.reshape(-1, 4)
        vertices = vertices[used]
        volumes = signed_volumes(vertices, tets)
        scale = np.abs(volumes).max()
        if np.any(np.abs(volumes) <= 1e-9 * scale):
            raise ValueError("degenerate tetrahedron (zero volume) in the mesh")
        flip = volumes < 0
        tets[flip] = tets[flip][:, [0, 2, 1, 3]]
        return cls(vertices.astype(np.float32), tets.astype(np.int32), _boundary_faces(tets).astype(np.int32))

    @property
    def num_nodes(self) -> int:
        return len(self.vertices)

    @property
    def num_tets(self) -> int:
        return len(self.tets)

    @property
    def surface_node_ids(self) -> np.ndarray:
        """(S,) int32 sorted ids of the nodes on the boundary surface."""
        return np.unique(self.surface).astype(np.int32)

    def surface_faces_local(self) -> np.ndarray:
        """(F, 3) int32 surface triangles indexing into :attr:`surface_node_ids` (for a render mesh whose
        vertices are ``positions[:, surface_node_ids]``)."""
        return np.searchsorted(self.surface_node_ids, self.surface).astype(np.int32)

    def rest_volumes(self) -> np.ndarray:
        """(M,) float64 rest volumes of the tets, m^3 (all positive)."""
        return signed_volumes(self.vertices.astype(np.float64), self.tets)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lo (3,), hi (3,)) of the rest shape, metres."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def nodes_in_box(self, lo, hi, tol: float = 1e-6) -> np.ndarray:
        """(K,) int32 ids of the nodes whose rest position lies in the axis-aligned box [lo, hi] (metres,
        each (3,); use +-inf for an unbounded side), widened by ``tol``."""
        lo = np.asarray(lo, dtype=np.float64) - tol
        hi = np.asarray(hi, dtype=np.float64) + tol
        inside = np.all((self.vertices >= lo) & (self.vertices <= hi), axis=1)
        return np.flatnonzero(inside).astype(np.int32)

    def end_nodes(self, axis: int, side: int, width: float) -> np.ndarray:
        """(K,) int32 ids of the nodes within ``width`` metres of the mesh's min (``side=-1``) or max
        (``side=+1``) extent along ``axis`` (0, 1, 2): the natural grasp regions of a bar or sponge."""
        if side not in (-1, 1) or axis not in (0, 1, 2):
            raise ValueError(f"axis must be 0, 1 or 2 and side -1 or +1, got axis={axis}, side={side}")
        lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
        mesh_lo, mesh_hi = self.bounds()
        if side < 0:
            hi[axis] = mesh_lo[axis] + width
        else:
            lo[axis] = mesh_hi[axis] - width
        return self.nodes_in_box(lo, hi)


def signed_volumes(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """(M,) signed volumes det[b-a, c-a, d-a] / 6 of tets (M, 4) over vertices (N, 3), in the units^3."""
    a, b, c, d = (vertices[tets[:, i]] for i in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


def _boundary_faces(tets: np.ndarray) -> np.ndarray:
    """(F, 3) faces of positively oriented tets that belong to exactly one tet, outward oriented."""
    faces = tets[:, _TET_FACES].reshape(-1, 3)
    _, index, counts = np.unique(np.sort(faces, axis=1), axis=0, return_index=True, return_counts=True)
    return faces[np.sort(index[counts == 1])]
