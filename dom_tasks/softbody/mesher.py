"""Voxel mesher for box-shaped sponges with cut features.

:func:`voxel_sponge` fills a box on a voxel grid, splits each voxel into 6 tetrahedra around its main
diagonal (the Freudenthal split: every voxel uses the same diagonals, so neighbouring faces conform) and
applies composable cuts: a :class:`Slit` (a planar cut whose nodes are duplicated so its faces separate) and
:class:`RemoveBox` (voxels removed: a :func:`square_hole`, an L-shape). Presets build the three task
sponges. Frame of every mesh: x along the length, y along the width, z up; centred in x and y with the
bottom face at z = 0. All sizes are metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import permutations

import numpy as np

from dom_tasks.common.checks import is_finite, is_positive, require
from dom_tasks.softbody.mesh import TetMesh


@dataclass(frozen=True)
class Slit:
    """A planar cut in the plane x = ``x`` from one long edge (y = -width/2 if ``from_side`` is -1, else
    y = +width/2) inward over ``length`` metres, from the top face down ``depth`` metres (None: through the
    whole thickness). Snapped to the nearest voxel grid lines."""

    x: float = 0.0
    length: float = 0.06
    depth: float | None = None
    from_side: int = -1

    def __post_init__(self):
        require("Slit.x", self.x, is_finite(self.x), "a finite number (m)")
        _check_lengths(**{"Slit.length": self.length})
        if self.depth is not None:
            _check_lengths(**{"Slit.depth": self.depth})
        require("Slit.from_side", self.from_side, self.from_side in (-1, 1), "-1 or +1")


@dataclass(frozen=True)
class RemoveBox:
    """Remove the voxels inside the axis-aligned box [lo, hi] (each (3,), metres; +-inf for unbounded),
    after snapping each finite face to the nearest voxel grid line (a tie goes to the larger coordinate)."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    def __post_init__(self):
        lo, hi = (np.asarray(bound, dtype=np.float64) for bound in (self.lo, self.hi))
        if lo.shape != (3,) or hi.shape != (3,) or np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
            raise ValueError(f"RemoveBox lo and hi must be 3 numbers each (m; +-inf allowed, not NaN), "
                             f"got lo={self.lo!r}, hi={self.hi!r}")
        if np.any(lo >= hi):
            raise ValueError(f"RemoveBox needs lo < hi on every axis, got lo={self.lo!r}, hi={self.hi!r}")


Cut = Slit | RemoveBox


def square_hole(center_xy: tuple[float, float] = (0.0, 0.0), side: float = 0.05) -> RemoveBox:
    """A square through-hole (through the whole thickness) of ``side`` metres centred at ``center_xy``."""
    _check_lengths(side=side)
    require("center_xy", center_xy, len(center_xy) == 2 and all(map(is_finite, center_xy)), "2 finite numbers (m)")
    half = side / 2.0
    return RemoveBox((center_xy[0] - half, center_xy[1] - half, -np.inf),
                     (center_xy[0] + half, center_xy[1] + half, np.inf))


def voxel_sponge(size: Sequence[float] = (0.20, 0.12, 0.04), pitch: float = 0.01,
                 cuts: Sequence[Cut] = ()) -> TetMesh:
    """Tetrahedralise a box of ``size`` (lx, ly, lz) metres on a voxel grid of about ``pitch`` metres.

    Each axis gets round(l / pitch) voxels (at least one), so the box size is exact and the pitch per axis
    is l / n. Cuts are applied in order: voxel removals first, then slits. ValueError unless every size is
    finite and > 0 and the pitch finite and in (0, min(size)], or if a cut removes no voxel or every voxel.
    """
    size = np.asarray(size, dtype=np.float64)
    if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
        raise ValueError(f"size must be 3 finite lengths > 0 (m), got {size.tolist()}")
    require("pitch", pitch, is_finite(pitch) and 0 < pitch <= size.min(),
            f"finite and in (0, {size.min():g}] m (the smallest size)")
    counts = np.maximum(1, np.rint(size / pitch).astype(int))
    steps = size / counts
    origin = np.array([-size[0] / 2, -size[1] / 2, 0.0])
    axes = [origin[i] + steps[i] * np.arange(counts[i] + 1) for i in range(3)]

    filled = np.ones(counts, dtype=bool)
    centres = np.meshgrid(*[(a[:-1] + a[1:]) / 2 for a in axes], indexing="ij")
    for cut in cuts:
        if isinstance(cut, RemoveBox):
            inside = np.ones(counts, dtype=bool)
            for i in range(3):
                lo, hi = (_snap(bound, origin[i], steps[i]) for bound in (cut.lo[i], cut.hi[i]))
                inside &= (centres[i] > lo) & (centres[i] < hi)
            if not (inside & filled).any():
                raise ValueError(f"{cut!r} removes no voxel (its faces snap to the {steps.round(6).tolist()} m "
                                 "voxel grid)")
            filled &= ~inside
        elif not isinstance(cut, Slit):
            raise ValueError(f"unknown cut {cut!r}")
    if not filled.any():
        raise ValueError("the cuts removed every voxel")

    vertices = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    tets = _freudenthal_tets(np.argwhere(filled), counts + 1)
    for cut in cuts:
        if isinstance(cut, Slit):
            vertices, tets = _apply_slit(cut, vertices, tets, axes)
    return TetMesh.from_tets(vertices, tets)


def sponge_slit(size: Sequence[float] = (0.20, 0.12, 0.04), slit_length: float = 0.06,
                pitch: float = 0.01) -> TetMesh:
    """Task A sponge: 20 x 12 x 4 cm with a 6 cm through-thickness slit at mid-length from one long edge."""
    return voxel_sponge(size, pitch, [Slit(x=0.0, length=slit_length)])


def sponge_square_hole(size: Sequence[float] = (0.20, 0.15, 0.04), hole_side: float = 0.05,
                       pitch: float = 0.01) -> TetMesh:
    """Task B sponge: 20 x 15 x 4 cm with a 5 cm square through-hole at the centre (snapped to the voxel
    grid: with 1 cm voxels it spans x in [-2, 3] cm)."""
    return voxel_sponge(size, pitch, [square_hole((0.0, 0.0), hole_side)])


def sponge_l(long_arm: float = 0.20, short_arm: float = 0.12, arm_width: float = 0.05,
             thickness: float = 0.04, pitch: float = 0.01) -> TetMesh:
    """Task C sponge: an L of a ``long_arm`` arm along x and a ``short_arm`` arm along y (outer lengths),
    both ``arm_width`` wide, joined at the x-min / y-min corner."""
    _check_lengths(long_arm=long_arm, short_arm=short_arm, arm_width=arm_width, thickness=thickness)
    if not arm_width < min(long_arm, short_arm):
        raise ValueError(f"arm_width {arm_width} must be positive and shorter than both arms")
    lo_x, lo_y = -long_arm / 2, -short_arm / 2
    notch = RemoveBox((lo_x + arm_width, lo_y + arm_width, -np.inf), (np.inf, np.inf, np.inf))
    return voxel_sponge((long_arm, short_arm, thickness), pitch, [notch])


def _check_lengths(**lengths) -> None:
    """ValueError naming the first of ``lengths`` (name: value, metres) that is not finite and > 0."""
    for name, value in lengths.items():
        require(name, value, is_positive(value), "a finite length > 0 (m)")


def _snap(value: float, origin: float, step: float) -> float:
    """``value`` moved to the nearest grid line origin + k step (ties up); infinities unchanged."""
    return value if not np.isfinite(value) else origin + step * np.floor((value - origin) / step + 0.5)


def _freudenthal_tets(voxels: np.ndarray, node_counts: np.ndarray) -> np.ndarray:
    """(6 V, 4) node ids of the 6-tet split of voxels (V, 3) (integer corner indices) on a node grid of
    ``node_counts`` (3,) nodes per axis, flattened in C order. Orientation is fixed later."""
    strides = np.array([node_counts[1] * node_counts[2], node_counts[2], 1])
    unit = np.eye(3, dtype=int)
    paths = []
    for perm in permutations(range(3)):
        corner = np.zeros(3, dtype=int)
        path = [corner.copy()]
        for axis in perm:
            corner = corner + unit[axis]
            path.append(corner.copy())
        paths.append(path)
    offsets = np.array(paths) @ strides  # (6, 4)
    base = voxels @ strides  # (V,)
    return (base[:, None, None] + offsets[None]).reshape(-1, 4)


def _apply_slit(slit: Slit, vertices: np.ndarray, tets: np.ndarray, axes: list[np.ndarray]):
    """Duplicate the nodes on the slit's faces and give the duplicates to the tets on its +x side."""
    ix = int(np.argmin(np.abs(axes[0] - slit.x)))
    if ix in (0, len(axes[0]) - 1):
        raise ValueError(f"slit plane x={slit.x} must lie strictly inside the sponge")
    y, z = axes[1], axes[2]
    n_len = int(np.rint(slit.length / (y[1] - y[0])))
    if not 0 < n_len < len(y) - 1:
        raise ValueError(f"slit length {slit.length} must be positive and shorter than the width")
    n_depth = len(z) - 1 if slit.depth is None else int(np.rint(slit.depth / (z[1] - z[0])))
    if not 0 < n_depth <= len(z) - 1:
        raise ValueError(f"slit depth {slit.depth} must be positive and at most the thickness")
    tol = 1e-9
    x_plane = axes[0][ix]
    if slit.from_side < 0:
        on_cut_y = vertices[:, 1] < y[n_len] - tol
    else:
        on_cut_y = vertices[:, 1] > y[len(y) - 1 - n_len] + tol
    z_floor = z[len(z) - 1 - n_depth]
    on_cut_z = vertices[:, 2] > z_floor + tol if n_depth < len(z) - 1 else np.ones(len(vertices), bool)
    cut_nodes = np.flatnonzero((np.abs(vertices[:, 0] - x_plane) < tol) & on_cut_y & on_cut_z)
    duplicate = np.full(len(vertices), -1)
    duplicate[cut_nodes] = len(vertices) + np.arange(len(cut_nodes))
    plus_side = vertices[tets].mean(axis=1)[:, 0] > x_plane
    moved = tets[plus_side]
    tets = tets.copy()
    tets[plus_side] = np.where(duplicate[moved] >= 0, duplicate[moved], moved)
    return np.concatenate([vertices, vertices[cut_nodes]]), tets
