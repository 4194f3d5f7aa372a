"""Camera clouds to fixed-size network inputs: voxel thinning, radius outlier removal, farthest points.

The paper filters outliers and farthest-point samples every cloud to 2048 points. The camera gives ~30k sponge
points (about one per 0.9 mm); farthest-point sampling all of them costs ~2 s per cloud on one CPU core, so the
cloud is first thinned to one point per ``voxel`` cube (the first camera point in each; with 1.5 mm voxels,
well below the ~4 mm spacing of 2048 points on the sponge, 3-6x fewer points). The outlier filter uses
the cloud alone (no ground truth), so the same function serves at run time: radius outlier removal drops a
point with fewer than ``min_neighbours`` other points within ``radius`` m (isolated returns, e.g. depth noise or
flying pixels at the silhouette). The statistical filter (mean kNN distance beyond mean + k std) was rejected:
on these noise-free clouds it drops ~5 % genuine points, the side walls that the top camera sees at a grazing
angle and so more sparsely. The simulated camera has no sensor noise, so here the filter drops (almost) nothing.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

from dom_tasks.common.point_ops import farthest_point_sample


def prepare_cloud(cloud: np.ndarray, num_points: int, voxel: float = 0.0015, radius: float = 0.005,
                  min_neighbours: int = 4) -> np.ndarray:
    """``(num_points, 3)`` float32: ``cloud (M, 3)`` (metres) thinned to ``voxel`` m cubes, cleared of radius
    outliers, farthest-point sampled from its first point (deterministic)."""
    inliers = clean_cloud(cloud, num_points, voxel, radius, min_neighbours)
    index = farthest_point_sample(torch.from_numpy(inliers)[None], num_points)[0].numpy()
    return inliers[index]


def resampled_clouds(cloud: np.ndarray, num_points: int, count: int, rng: np.random.Generator,
                     voxel: float = 0.0015, radius: float = 0.005, min_neighbours: int = 4) -> np.ndarray:
    """``(count, num_points, 3)`` float32: ``count`` farthest-point subsets of ``cloud (M, 3)`` (metres), prepared
    as :func:`prepare_cloud` does but each started at a different random point.

    For averaging a network's output over the choice of points: which ~2048 of the ~9000 cleaned points a
    network sees moves learned keypoints by ~2 mm. The subsets keep the even coverage of farthest-point
    sampling that the training clouds have (random subsets would not, and shift the keypoints); they cost
    ~90 ms each here (one batch).
    """
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    inliers = clean_cloud(cloud, num_points, voxel, radius, min_neighbours)
    starts = torch.from_numpy(rng.choice(len(inliers), count, replace=count > len(inliers)))
    copies = torch.from_numpy(inliers)[None].expand(count, -1, -1).contiguous()
    return inliers[farthest_point_sample(copies, num_points, starts).numpy()]


def clean_cloud(cloud: np.ndarray, num_points: int, voxel: float = 0.0015, radius: float = 0.005,
                min_neighbours: int = 4) -> np.ndarray:
    """``(M', 3)`` float32: ``cloud (M, 3)`` thinned to ``voxel`` m cubes and cleared of radius outliers; raises
    ``ValueError`` if fewer than ``num_points`` points are left."""
    thinned = voxel_thin(cloud, voxel)
    inliers = thinned[inlier_mask(thinned, radius, min_neighbours)]
    if len(inliers) < num_points:
        raise ValueError(f"cloud has {len(inliers)} points left of {len(cloud)} after voxel thinning and outlier "
                         f"removal, fewer than {num_points}: use a smaller voxel")
    return inliers


def voxel_thin(cloud: np.ndarray, voxel: float) -> np.ndarray:
    """The first point of ``cloud (M, 3)`` in each occupied cube of side ``voxel`` m, in cloud order."""
    cloud = _check_cloud(cloud)
    if not voxel > 0:
        raise ValueError(f"voxel must be > 0 m, got {voxel}")
    _, first = np.unique(np.floor(cloud / voxel).astype(np.int64), axis=0, return_index=True)
    return cloud[np.sort(first)]


def inlier_mask(cloud: np.ndarray, radius: float = 0.005, min_neighbours: int = 4) -> np.ndarray:
    """Boolean mask ``(M,)`` of the points of ``cloud (M, 3)`` with at least ``min_neighbours`` other points
    within ``radius`` m."""
    cloud = _check_cloud(cloud)
    if not radius > 0 or min_neighbours < 1:
        raise ValueError(f"need radius > 0 m and min_neighbours >= 1; got {radius}, {min_neighbours}")
    counts = cKDTree(cloud).query_ball_point(cloud, radius, return_length=True) - 1  # minus the point itself
    return counts >= min_neighbours


def _check_cloud(cloud: np.ndarray) -> np.ndarray:
    cloud = np.asarray(cloud, dtype=np.float32)
    if cloud.ndim != 2 or cloud.shape[1] != 3 or not np.isfinite(cloud).all():
        raise ValueError(f"cloud must be a finite (M, 3) array, got shape {cloud.shape}")
    return cloud
