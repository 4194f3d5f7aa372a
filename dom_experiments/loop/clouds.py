"""Camera clouds to fixed-size network inputs: voxel thinning, radius outlier removal, farthest points.

The paper filters outliers and farthest-point samples every cloud to 2048 points. The camera gives ~30k sponge
points (about one per 0.9 mm); farthest-point sampling all of them with the plain loop cost ~2 s per cloud on one
CPU core, so the cloud is first thinned to one point per ``voxel`` cube (the first camera point in each; with
1.5 mm voxels, well below the ~4 mm spacing of 2048 points on the sponge, 3-6x fewer points). The training data
were prepared so, and every step here gives the same points as the plain algorithms (``tests/test_cloud_speed.py``):
:func:`prepare_cloud` costs ~18 ms of one core for a Task A camera cloud (voxel key ~3, outliers ~6, farthest
points ~9), 114 ms before the faster paths. The outlier filter uses
the cloud alone (no ground truth), so the same function serves at run time: radius outlier removal drops a
point with fewer than ``min_neighbours`` other points within ``radius`` m (isolated returns, e.g. depth noise or
flying pixels at the silhouette). The statistical filter (mean kNN distance beyond mean + k std) was rejected:
on these noise-free clouds it drops ~5 % genuine points, the side walls that the top camera sees at a grazing
angle and so more sparsely. The simulated camera has no sensor noise, so here the filter drops (almost) nothing.

Farthest points are the paper's, but as a function of the sponge's shape they are rough: a small deformation
changes which voxel keeps which point and then the whole farthest-point cascade, and the networks' bounding-box
normalisation follows the subset's extreme points (``tools/bench_cloud_roughness.py``: along a smooth motion the
raw camera points' centroid is 0.16 mm rough per frame, the farthest-point subset's 0.9-1.1 mm, and Key-Grid's
keypoints on it 1.9 mm). :func:`ranked_pixel_clouds` is the smoother alternative: the points of the best-ranked
pixels in fixed random rankings of the camera's pixels (from frame to frame the subset changes only where the
sponge's silhouette does).

The preparations report their steps to an optional ``phase`` hook (``voxel``, ``outliers``, ``fps``:
:mod:`dom_experiments.loop.phases`), which is how the loop's callbacks time them.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

from dom_experiments.loop.phases import PhaseHook, no_phase
from dom_tasks.common.checks import is_positive, require, require_integer
from dom_tasks.common.point_ops import farthest_point_sample
from perception.common.input_contract import SAMPLINGS  # noqa: F401  (the samplings made here: re-exported)

# SAMPLINGS: how network inputs are made of a camera cloud: prepare_cloud / resampled_clouds ("farthest_point"),
# or ranked_pixel_clouds of fixed pixel_rankings ("fixed_pixels"); the collection's and the loop's sampling, and
# what a checkpoint's input contract records.


def prepare_cloud(cloud: np.ndarray, num_points: int, voxel: float = 0.0015, radius: float = 0.005,
                  min_neighbours: int = 4, *, phase: PhaseHook = no_phase) -> np.ndarray:
    """``(num_points, 3)`` float32: ``cloud (M, 3)`` (metres) thinned to ``voxel`` m cubes, cleared of radius
    outliers, farthest-point sampled from its first point (deterministic); phases ``voxel``, ``outliers``,
    ``fps``."""
    inliers = clean_cloud(cloud, num_points, voxel, radius, min_neighbours, phase=phase)
    with phase("fps"):
        index = farthest_point_sample(torch.from_numpy(inliers)[None], num_points)[0].numpy()
    return inliers[index]


def resampled_clouds(cloud: np.ndarray, num_points: int, count: int, rng: np.random.Generator,
                     voxel: float = 0.0015, radius: float = 0.005, min_neighbours: int = 4, *,
                     phase: PhaseHook = no_phase) -> np.ndarray:
    """``(count, num_points, 3)`` float32: ``count`` farthest-point subsets of ``cloud (M, 3)`` (metres), prepared
    as :func:`prepare_cloud` does but each started at a different random point.

    For averaging a network's output over the choice of points: which ~2048 of the ~9000 cleaned points a
    network sees moves learned keypoints by ~2 mm. The subsets keep the even coverage of farthest-point
    sampling that the training clouds have (random subsets would not, and shift the keypoints); they cost
    ~8 ms each here (one batch). Phases ``voxel``, ``outliers``, ``fps``.
    """
    require_integer("count", count, 1)
    inliers = clean_cloud(cloud, num_points, voxel, radius, min_neighbours, phase=phase)
    starts = torch.from_numpy(rng.choice(len(inliers), count, replace=count > len(inliers)))
    copies = torch.from_numpy(inliers)[None].expand(count, -1, -1).contiguous()
    with phase("fps"):
        index = farthest_point_sample(copies, num_points, starts).numpy()
    return inliers[index]


def pixel_rankings(count: int, num_pixels: int, seed: int = 0) -> np.ndarray:
    """``(count, num_pixels)`` int64: ``count`` fixed random rankings of a camera's pixels (each row the rank of
    every pixel, row-major pixel order), the same for the same ``seed``."""
    for name, value in (("count", count), ("num_pixels", num_pixels)):
        require_integer(name, value, 1)
    rng = np.random.default_rng(seed)
    return np.stack([rng.permutation(num_pixels) for _ in range(count)])


def ranked_pixel_clouds(cloud: np.ndarray, pixels: np.ndarray, num_points: int, rankings: np.ndarray,
                        radius: float = 0.005, min_neighbours: int = 4, *, phase: PhaseHook = no_phase) -> np.ndarray:
    """``(K, num_points, 3)`` float32: per ranking of ``rankings (K, P)`` (:func:`pixel_rankings`), the points of
    ``cloud (M, 3)`` m seen by its best-ranked pixels (in rank order), ``pixels (M,)`` being each point's pixel
    index; radius outliers removed first (:func:`inlier_mask`, phase ``outliers``). No voxels, no farthest points
    (see the module). ``ValueError`` if fewer than ``num_points`` points are left.

    The cloud's extreme points are not forced in: that would make the subset's bounding box (the networks'
    normalisation) the whole cloud's, but the extreme points, which hop between the sponge's corners from frame
    to frame, also start the networks' own farthest-point sampling
    (:func:`~dom_tasks.common.point_ops.outermost_point`): with them Key-Grid's keypoints were rougher (1.71 against
    1.20 mm per frame, Task A, 40 smooth steps)."""
    cloud = _check_cloud(cloud)
    pixels = np.asarray(pixels)
    if pixels.shape != (len(cloud),):
        raise ValueError(f"pixels must give one pixel index per point ({len(cloud)},), got {pixels.shape}")
    rankings = np.asarray(rankings)
    if rankings.ndim != 2 or len(cloud) and not 0 <= pixels.min() <= pixels.max() < rankings.shape[1]:
        raise ValueError(f"rankings must be (K, P) with every pixel index in [0, P); got {rankings.shape}")
    with phase("outliers"):
        keep = np.flatnonzero(inlier_mask(cloud, radius, min_neighbours))
    if len(keep) < num_points:
        raise ValueError(f"cloud has {len(keep)} points left of {len(cloud)} after outlier removal, fewer than "
                         f"{num_points}")
    chosen = []
    for ranking in rankings:
        ranks = ranking[pixels[keep]]
        best = np.argpartition(ranks, num_points - 1)[:num_points]  # the num_points lowest ranks, unordered
        chosen.append(best[np.argsort(ranks[best], kind="stable")])
    return cloud[keep][np.stack(chosen)]


def clean_cloud(cloud: np.ndarray, num_points: int, voxel: float = 0.0015, radius: float = 0.005,
                min_neighbours: int = 4, *, phase: PhaseHook = no_phase) -> np.ndarray:
    """``(M', 3)`` float32: ``cloud (M, 3)`` thinned to ``voxel`` m cubes (phase ``voxel``) and cleared of radius
    outliers (phase ``outliers``); raises ``ValueError`` if fewer than ``num_points`` points are left."""
    with phase("voxel"):
        thinned = voxel_thin(cloud, voxel)
    with phase("outliers"):
        inliers = thinned[inlier_mask(thinned, radius, min_neighbours)]
    if len(inliers) < num_points:
        raise ValueError(f"cloud has {len(inliers)} points left of {len(cloud)} after voxel thinning and outlier "
                         f"removal, fewer than {num_points}: use a smaller voxel")
    return inliers


def voxel_thin(cloud: np.ndarray, voxel: float) -> np.ndarray:
    """The first point of ``cloud (M, 3)`` in each occupied cube of side ``voxel`` m, in cloud order.

    Each cube's three integer coordinates are numbered as one int64 (so ``np.unique`` sorts numbers, not rows);
    ``ValueError`` if the cloud spans more cubes than an int64 numbers."""
    cloud = _check_cloud(cloud)
    if not voxel > 0:
        raise ValueError(f"voxel must be > 0 m, got {voxel}")
    if len(cloud) == 0:
        return cloud
    cells = np.floor(cloud / voxel).astype(np.int64)
    cells -= cells.min(axis=0)
    shape = cells.max(axis=0) + 1
    if np.prod(shape.astype(np.float64)) >= 2.0**63:
        raise ValueError(f"voxel {voxel} m is too small for this cloud: {shape.tolist()} cubes per axis")
    _, first = np.unique(np.ravel_multi_index(tuple(cells.T), tuple(shape)), return_index=True)
    return cloud[np.sort(first)]


def inlier_mask(cloud: np.ndarray, radius: float = 0.005, min_neighbours: int = 4) -> np.ndarray:
    """Boolean mask ``(M,)`` of the points of ``cloud (M, 3)`` with at least ``min_neighbours`` other points
    within ``radius`` m.

    Most points of a camera cloud have that many among their :data:`ORDER_REACH` neighbours on either side in
    cloud order (along the camera's rows): those are inliers at once (counted with a 1e-9 margin on the squared
    radius, so rounding cannot make one that the kd-tree would not count); a kd-tree counts the neighbours of
    the others only (:func:`_neighbour_counts`). The mask is the one of counting every point's neighbours with a
    kd-tree over the whole cloud."""
    cloud = _check_cloud(cloud)
    require("radius", radius, is_positive(radius), "a positive finite number (m)")
    require_integer("min_neighbours", min_neighbours, 1)
    inliers = _close_in_order(cloud, radius * radius * (1 - 1e-9)) >= min_neighbours
    doubtful = np.flatnonzero(~inliers)
    if len(doubtful):
        inliers[doubtful] = _neighbour_counts(cloud, doubtful, radius) >= min_neighbours
    return inliers


ORDER_REACH = 4
"""Neighbours in cloud order on either side that :func:`inlier_mask` checks before its kd-tree."""


def _close_in_order(cloud: np.ndarray, square_radius: float) -> np.ndarray:
    """Per point of ``cloud (M, 3)``, how many of its :data:`ORDER_REACH` neighbours on either side in cloud order
    lie within ``sqrt(square_radius)`` (float64 distances): ``(M,)`` int. Coordinates as rows (``(3, M)``), so
    each squared distance is three contiguous products (4x faster than a sum over the points' last axis)."""
    x, y, z = cloud.T.astype(np.float64)
    counts = np.zeros(len(cloud), dtype=np.int64)
    for offset in range(1, ORDER_REACH + 1):
        dx, dy, dz = x[offset:] - x[:-offset], y[offset:] - y[:-offset], z[offset:] - z[:-offset]
        close = dx * dx + dy * dy + dz * dz <= square_radius
        counts[offset:] += close
        counts[:-offset] += close
    return counts


_AROUND = np.stack(np.meshgrid(*[[-1, 0, 1]] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
"""``(27, 3)``: a cube's offsets to itself and its 26 neighbours."""


def _neighbour_counts(cloud: np.ndarray, queries: np.ndarray, radius: float) -> np.ndarray:
    """``(Q,)`` int: how many other points of ``cloud (M, 3)`` lie within ``radius`` m of each point
    ``cloud[queries]`` (``queries (Q,)`` indices), counted as a kd-tree over the whole cloud counts them.

    The tree holds only the points in the cubes (of side just over ``radius``) around the queried points' cubes,
    which hold every point within ``radius`` of them: for a 32k-point camera cloud with a few hundred queries it
    costs 2-5 ms, a tree over the whole cloud 8-9 ms."""
    cells = np.floor(cloud.astype(np.float64) / (radius * (1 + 1e-6))).astype(np.int64)
    cells -= cells.min(axis=0) - 1  # a margin of one cube on every side
    shape = tuple(cells.max(axis=0) + 2)
    keys = np.ravel_multi_index(tuple(cells.T), shape)
    around = np.ravel_multi_index(tuple((cells[queries][:, None] + _AROUND).reshape(-1, 3).T), shape)
    near = np.flatnonzero(np.isin(keys, around))
    return cKDTree(cloud[near]).query_ball_point(cloud[queries], radius, return_length=True) - 1  # minus itself


def _check_cloud(cloud: np.ndarray) -> np.ndarray:
    cloud = np.asarray(cloud, dtype=np.float32)
    if cloud.ndim != 2 or cloud.shape[1] != 3 or not np.isfinite(cloud).all():
        raise ValueError(f"cloud must be a finite (M, 3) array, got shape {cloud.shape}")
    return cloud
