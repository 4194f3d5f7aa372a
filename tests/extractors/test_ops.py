"""Point-cloud ops against brute-force numpy."""

import numpy as np
import pytest
import torch

from dom_tasks.common.point_ops import (
    ball_query,
    chamfer_distance,
    farthest_point_sample,
    gather,
    knn,
    multi_ball_query,
    outermost_point,
    square_distances,
)
from perception.common.pointnet2_backbone import SharedMLP

RNG = np.random.default_rng(3)
A = RNG.normal(size=(2, 40, 3)).astype(np.float32)
B = RNG.normal(size=(2, 25, 3)).astype(np.float32)


def brute_d2(a, b):
    return ((a[:, :, None, :] - b[:, None, :, :]) ** 2).sum(-1)


def test_square_distances():
    np.testing.assert_allclose(square_distances(torch.from_numpy(A), torch.from_numpy(B)).numpy(), brute_d2(A, B),
                               rtol=1e-5, atol=1e-5)


def test_farthest_point_sample_picks_the_farthest_point_each_step():
    index = farthest_point_sample(torch.from_numpy(A), 10, start=4).numpy()
    for cloud, chosen in zip(A, index, strict=True):
        expected = [4]
        for _ in range(9):
            gaps = np.min(((cloud[:, None] - cloud[expected][None]) ** 2).sum(-1), axis=1)
            expected.append(int(np.argmax(gaps)))
        assert chosen.tolist() == expected


def test_farthest_point_sample_takes_one_start_per_cloud_and_outermost_ignores_the_order():
    points = torch.from_numpy(A)
    start = outermost_point(points)
    expected = [int(np.argmax(((c - c.mean(0)) ** 2).sum(-1))) for c in A]
    assert start.tolist() == expected
    per_cloud = farthest_point_sample(points, 10, start)
    for b, s in enumerate(expected):
        assert torch.equal(per_cloud[b], farthest_point_sample(points[b:b + 1], 10, start=s)[0])
    order = torch.from_numpy(np.random.default_rng(4).permutation(A.shape[1]))
    shuffled = points[:, order]
    chosen = order[farthest_point_sample(shuffled, 10, outermost_point(shuffled))]
    assert torch.equal(chosen, per_cloud)
    with pytest.raises(ValueError, match="start"):
        farthest_point_sample(points, 10, torch.tensor([0, 40]))


def test_farthest_point_sample_and_knn_break_ties_to_the_lowest_index():
    grid = np.stack(np.meshgrid(*[np.arange(4.0)] * 3, indexing="ij"), -1).reshape(1, -1, 3).astype(np.float32)
    index = farthest_point_sample(torch.from_numpy(grid), 12).numpy()[0]
    expected = [0]
    for _ in range(11):
        gaps = np.min(((grid[0][:, None] - grid[0][expected][None]) ** 2).sum(-1), axis=1)
        expected.append(int(np.argmax(gaps)))  # numpy: the first maximum
    assert index.tolist() == expected
    _, neighbours = knn(torch.from_numpy(grid), torch.from_numpy(grid[:, :5]), 7)
    order = np.argsort(brute_d2(grid[:, :5], grid), axis=-1, kind="stable")[..., :7]
    np.testing.assert_array_equal(neighbours.numpy(), order)


def test_knn_with_gradients_matches_the_kernel_and_differentiates():
    points, queries = torch.from_numpy(A), torch.from_numpy(B).requires_grad_()
    d2, index = knn(points, queries, 4)
    d2_kernel, index_kernel = knn(points, queries.detach(), 4)
    assert torch.equal(index, index_kernel)
    torch.testing.assert_close(d2.detach(), d2_kernel, rtol=1e-5, atol=1e-5)
    d2.sum().backward()
    expected = 2 * (queries.detach()[:, :, None] - gather(points, index)).sum(2)
    torch.testing.assert_close(queries.grad, expected, rtol=1e-4, atol=1e-4)


def test_multi_ball_query_matches_one_query_per_radius():
    radii, ks = [0.5, 1.0, 2.0], [3, 6, 12]
    got = multi_ball_query(torch.from_numpy(A), torch.from_numpy(B), radii, ks)
    for index, radius, k in zip(got, radii, ks, strict=True):
        assert torch.equal(index, ball_query(torch.from_numpy(A), torch.from_numpy(B), radius, k))
    with pytest.raises(ValueError, match="one k per radius"):
        multi_ball_query(torch.from_numpy(A), torch.from_numpy(B), radii, ks[:2])


def test_shared_mlp_in_eval_mode_equals_its_batchnorm_layers():
    torch.manual_seed(0)
    mlp = SharedMLP(3, [8, 5])
    with torch.no_grad():
        mlp(torch.randn(64, 10, 3) * 3)  # training mode: updates the running statistics
    mlp.eval()
    x = torch.randn(4, 7, 3)
    torch.testing.assert_close(mlp(x), mlp.layers(x), rtol=1e-5, atol=1e-6)


def test_farthest_point_sample_rejects_bad_counts():
    with pytest.raises(ValueError, match="num_samples"):
        farthest_point_sample(torch.from_numpy(A), 41)


def test_gather_matches_fancy_indexing():
    index = RNG.integers(0, 40, size=(2, 5, 4))
    got = gather(torch.from_numpy(A), torch.from_numpy(index)).numpy()
    np.testing.assert_array_equal(got, np.stack([A[b][index[b]] for b in range(2)]))


def test_knn_matches_argsort():
    d2, index = knn(torch.from_numpy(A), torch.from_numpy(B), 5)
    brute = brute_d2(B, A)
    order = np.argsort(brute, axis=-1)[..., :5]
    np.testing.assert_array_equal(index.numpy(), order)
    np.testing.assert_allclose(d2.numpy(), np.take_along_axis(brute, order, -1), rtol=1e-5, atol=1e-5)


def test_ball_query_takes_nearest_inside_radius_and_pads_with_the_nearest():
    radius, k = 1.0, 6
    index = ball_query(torch.from_numpy(A), torch.from_numpy(B), radius, k).numpy()
    d = np.sqrt(brute_d2(B, A))
    for b in range(2):
        for m in range(25):
            inside = [int(i) for i in np.argsort(d[b, m]) if d[b, m, i] <= radius][:k]
            nearest = int(np.argmin(d[b, m]))
            assert index[b, m].tolist() == inside + [nearest] * (k - len(inside))


def test_chamfer_distance():
    d2 = brute_d2(A, B)
    expected = d2.min(2).mean(1) + d2.min(1).mean(1)
    expected_sqrt = np.sqrt(d2.min(2)).mean(1) + np.sqrt(d2.min(1)).mean(1)
    a, b = torch.from_numpy(A), torch.from_numpy(B)
    np.testing.assert_allclose(chamfer_distance(a, b).numpy(), expected, rtol=1e-5)
    np.testing.assert_allclose(chamfer_distance(a, b, squared=False).numpy(), expected_sqrt, rtol=1e-4)
    assert chamfer_distance(a, a).abs().max() < 1e-5


def test_chamfer_gradient_matches_finite_differences():
    a = torch.from_numpy(A[:1, :6]).double().requires_grad_()
    b = torch.from_numpy(B[:1, :5]).double()
    assert torch.autograd.gradcheck(lambda x: chamfer_distance(x, b, squared=False), (a,))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_ops_agree_on_cuda():
    a, b = torch.from_numpy(A), torch.from_numpy(B)
    assert torch.equal(farthest_point_sample(a.cuda(), 10).cpu(), farthest_point_sample(a, 10))
    start = outermost_point(a)
    assert torch.equal(farthest_point_sample(a.cuda(), 10, start.cuda()).cpu(), farthest_point_sample(a, 10, start))
    assert torch.equal(ball_query(a.cuda(), b.cuda(), 1.0, 6).cpu(), ball_query(a, b, 1.0, 6))
    torch.testing.assert_close(chamfer_distance(a.cuda(), b.cuda()).cpu(), chamfer_distance(a, b))
