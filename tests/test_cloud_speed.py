"""The fast paths of cloud preparation give what the plain algorithms give, bit for bit: voxel thinning with one
int64 key per cube, the outlier mask with its cloud-order shortcut, farthest-point sampling that skips blocks."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

from dom_experiments.loop.clouds import inlier_mask, voxel_thin
from dom_tasks.common.point_kernels import FPS_BLOCK, SPATIAL_ORDER_MIN, spatial_order
from dom_tasks.common.point_ops import farthest_point_sample, outermost_point


def plain_voxel_thin(cloud: np.ndarray, voxel: float) -> np.ndarray:
    _, first = np.unique(np.floor(cloud / voxel).astype(np.int64), axis=0, return_index=True)
    return cloud[np.sort(first)]


def plain_inlier_mask(cloud: np.ndarray, radius: float, min_neighbours: int) -> np.ndarray:
    return cKDTree(cloud).query_ball_point(cloud, radius, return_length=True) - 1 >= min_neighbours


def plain_farthest_points(points: np.ndarray, count: int, start: int) -> np.ndarray:
    """The greedy loop over all of ``points (N, 3)`` float32: the farthest (squared, float32) from the chosen
    set next, ties to the lowest index."""
    nearest = np.full(len(points), np.inf, dtype=np.float32)
    chosen = [start]
    for _ in range(count - 1):
        offset = points - points[chosen[-1]]
        nearest = np.minimum(nearest, offset[:, 0] * offset[:, 0] + offset[:, 1] * offset[:, 1]
                             + offset[:, 2] * offset[:, 2])
        chosen.append(int(np.argmax(nearest)))
    return np.array(chosen)


def camera_like_cloud(seed: int, rows: int = 60, cols: int = 90) -> np.ndarray:
    """A wavy surface sampled in row-major pixel order (0.9 mm apart), a few flying pixels among its rows and a
    shuffled tail: ``(rows * cols + 160, 3)`` float32 m."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(0.0009 * np.arange(cols) - 0.04, 0.0009 * np.arange(rows) - 0.027)
    z = 0.004 * np.sin(60 * x) * np.cos(40 * y) + rng.normal(0, 2e-4, x.shape)
    cloud = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    flying = rng.choice(len(cloud), 60, replace=False)
    cloud[flying, 2] += rng.uniform(0.01, 0.03, 60)
    tail = rng.uniform(cloud.min(axis=0), cloud.max(axis=0), (100, 3))
    return np.concatenate([cloud, tail]).astype(np.float32)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("voxel", [0.0015, 0.004, 0.0317])
def test_voxel_thinning_keeps_the_first_point_of_each_cube_as_the_row_unique_does(seed, voxel):
    rng = np.random.default_rng(seed)
    cloud = camera_like_cloud(seed)
    shifted = (cloud - [0.5, -3.0, 0.02]).astype(np.float32)  # negative cube coordinates
    for candidate in (cloud, cloud[rng.permutation(len(cloud))], shifted):
        assert np.array_equal(voxel_thin(candidate, voxel), plain_voxel_thin(candidate, voxel))
    assert voxel_thin(np.empty((0, 3), dtype=np.float32), voxel).shape == (0, 3)


def test_voxel_thinning_refuses_more_cubes_than_an_int64_numbers():
    cloud = np.random.default_rng(0).uniform(-1e4, 1e4, (10, 3)).astype(np.float32)
    with pytest.raises(ValueError, match="too small"):
        voxel_thin(cloud, 1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_the_inlier_mask_is_the_kd_tree_count_of_every_point(seed):
    rng = np.random.default_rng(seed)
    cloud = camera_like_cloud(seed)
    for candidate in (cloud, voxel_thin(cloud, 0.0015), cloud[rng.permutation(len(cloud))]):
        for radius, min_neighbours in ((0.005, 4), (0.002, 3), (0.0015, 6)):
            expected = plain_inlier_mask(candidate, radius, min_neighbours)
            assert np.array_equal(inlier_mask(candidate, radius, min_neighbours), expected)
    outliers = ~plain_inlier_mask(cloud, 0.005, 4)
    assert 30 < outliers.sum() < 160  # the flying pixels and some of the shuffled tail


def test_the_inlier_mask_counts_points_at_exactly_the_radius_as_the_kd_tree_does():
    line = np.zeros((12, 3), dtype=np.float32)
    line[:, 0] = 0.25 * np.arange(12)  # exact in float32: neighbours at exactly the radius, 0.25
    for min_neighbours in (1, 2, 3):
        expected = plain_inlier_mask(line, 0.25, min_neighbours)
        assert np.array_equal(inlier_mask(line, 0.25, min_neighbours), expected)
    assert inlier_mask(line, 0.25, 1).all() and not inlier_mask(line, 0.25, 3).any()  # at the radius is within
    assert np.array_equal(inlier_mask(line, 0.25, 2), np.arange(12) % 11 != 0)  # the two ends have one neighbour


@pytest.mark.parametrize("n", [5, FPS_BLOCK, FPS_BLOCK + 1, 700, SPATIAL_ORDER_MIN, 3000])
def test_block_skipping_farthest_points_are_those_of_the_plain_loop(n):
    rng = np.random.default_rng(n)
    clouds = np.stack([rng.normal(size=(n, 3)), rng.uniform(-1, 1, (n, 3)) * [0.1, 0.06, 0.002],
                       np.repeat(rng.normal(size=(n // 5 + 1, 3)), 5, axis=0)[:n]]).astype(np.float32)  # duplicates
    count = min(n, 400)
    start = torch.from_numpy(rng.integers(0, n, 3))
    chosen = farthest_point_sample(torch.from_numpy(clouds), count, start).numpy()
    for cloud, index, first in zip(clouds, chosen, start.tolist(), strict=True):
        assert np.array_equal(index, plain_farthest_points(cloud, count, first))


def test_block_skipping_farthest_points_break_ties_to_the_lowest_index():
    for side in (8, 11):  # 512 points blocked in storage order, 1331 in spatial order
        grid = np.stack(np.meshgrid(*[np.arange(float(side))] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
        for cloud in (grid, grid[::-1], grid[np.random.default_rng(side).permutation(len(grid))]):
            cloud = cloud.astype(np.float32)
            points = torch.from_numpy(cloud)[None]
            for start in (0, int(outermost_point(points)[0]), len(grid) // 2):
                index = farthest_point_sample(points, 300, start)[0].numpy()
                assert np.array_equal(index, plain_farthest_points(cloud, 300, start))


def test_farthest_points_of_a_camera_cloud_are_those_of_the_plain_loop():
    cloud = voxel_thin(camera_like_cloud(5, rows=90, cols=130), 0.0015)
    index = farthest_point_sample(torch.from_numpy(cloud)[None], 1024)[0].numpy()
    assert np.array_equal(index, plain_farthest_points(cloud, 1024, 0))


def test_the_spatial_order_is_a_permutation_that_keeps_neighbours_together():
    cloud = torch.from_numpy(camera_like_cloud(1))[None]
    order = spatial_order(cloud)[0]
    assert torch.equal(order.sort().values, torch.arange(cloud.shape[1]))
    steps = (cloud[0, order[1:]] - cloud[0, order[:-1]]).norm(dim=1)
    random_steps = (cloud[0, 1:] - cloud[0, torch.randperm(cloud.shape[1])[1:]]).norm(dim=1)
    assert steps.median() < 0.2 * random_steps.median()
