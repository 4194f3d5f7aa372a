"""Key-Grid's grid heatmap against a direct numpy computation."""

import itertools

import numpy as np
import pytest
import torch

from perception.common.edges import edge_index
from perception.keygrid.grid_heatmap import GridHeatmap, segment_square_distances


def point_segment_d2(p, a, b):
    """Squared distance from p to segment ab by dense sampling + exact projection (independent formula)."""
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-300), 0.0, 1.0)
    return float(np.sum((a + t * ab - p) ** 2))


def test_edge_index_lists_pairs_i_less_than_j_in_order():
    assert edge_index(4).T.tolist() == [list(p) for p in itertools.combinations(range(4), 2)]
    assert edge_index(32).shape == (2, 496)


def test_segment_distances_match_projection_including_degenerate_segments():
    rng = np.random.default_rng(0)
    points = rng.uniform(-1, 1, size=(30, 3))
    starts = rng.uniform(-1, 1, size=(2, 5, 3))
    ends = rng.uniform(-1, 1, size=(2, 5, 3))
    ends[1, 2] = starts[1, 2]  # a degenerate segment
    got = segment_square_distances(*(torch.from_numpy(v) for v in (points, starts, ends))).numpy()
    expected = np.array([[[point_segment_d2(p, starts[b, e], ends[b, e]) for p in points] for e in range(5)]
                         for b in range(2)])
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)


def test_heat_on_a_tiny_grid_matches_the_definition():
    grid = GridHeatmap((3, 2, 2), nu=0.05)
    rng = np.random.default_rng(1)
    keypoints = rng.uniform(-1, 1, size=(2, 4, 3)).astype(np.float32)
    weights = rng.uniform(0, 1, size=(2, 6)).astype(np.float32)
    axes = [np.linspace(-1, 1, n) for n in (3, 2, 2)]
    grid_points = np.array(list(itertools.product(*axes)))  # x slowest, z fastest
    expected = np.array([[max(w[e] * np.exp(-point_segment_d2(g, kp[i], kp[j]) / 0.05)
                              for e, (i, j) in enumerate(itertools.combinations(range(4), 2)))
                          for g in grid_points] for kp, w in zip(keypoints, weights, strict=True)])
    heat = grid.heat(torch.from_numpy(keypoints), torch.from_numpy(weights))
    np.testing.assert_allclose(heat.numpy(), expected, rtol=1e-4, atol=1e-6)
    features = grid.features(heat)
    np.testing.assert_allclose(features[0, :, 1:].numpy(), grid_points, atol=1e-6)


def test_nearest_grid_point_matches_brute_force():
    grid = GridHeatmap((5, 4, 3))
    features = torch.randn(2, 60, 4)
    query = torch.rand(2, 50, 3) * 2.2 - 1.1  # a little outside the cube too
    nearest = torch.cdist(query.clamp(-1, 1), grid.points.expand(2, -1, -1)).argmin(-1)
    expected = torch.stack([features[b, nearest[b]] for b in range(2)])
    torch.testing.assert_close(grid.nearest(features, query), expected)


def test_bad_grid_is_rejected():
    with pytest.raises(ValueError, match="three sizes"):
        GridHeatmap((16, 16))
    with pytest.raises(ValueError, match="edge weights"):
        GridHeatmap((2, 2, 2)).heat(torch.zeros(1, 4, 3), torch.zeros(1, 5))
