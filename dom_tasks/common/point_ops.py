"""Batched point-cloud operations in PyTorch (CPU and CUDA, differentiable where that makes sense).

All functions take batched point sets ``(B, N, 3)`` (any consistent unit) and work on the tensors' device:

* :func:`square_distances` — all pairwise squared distances ``(B, N, M)`` (and an unclamped variant);
* :func:`farthest_point_sample` — indices ``(B, M)`` of a farthest-point subset, from a given start or from
  :func:`outermost_point` (then the subset does not depend on the order the points are stored in);
* :func:`gather` — pick points or features by index;
* :func:`knn` — the ``k`` nearest points of each query, sorted by distance;
* :func:`ball_query` — up to ``k`` nearest points within a radius of each query (several radii at the cost
  of one neighbour search: :func:`multi_ball_query`);
* :func:`chamfer_distance` — symmetric Chamfer distance ``(B,)``.

Farthest-point sampling and the nearest-neighbour search run on CUDA as torch operations and on the CPU as
compiled Warp kernels (:mod:`dom_tasks.common.point_kernels`: a loop of torch calls costs ~50 us of overhead per
chosen point, and a dense distance matrix plus ``topk`` dominated the encoders' CPU time; the CPU farthest-point
kernel skips blocks of points that a chosen point cannot change, with the same result). Warp is imported
when a CPU search first runs, so CUDA-only perception (training on a GPU machine) does not need it.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch


def square_distances(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Squared Euclidean distances ``(B, N, M)`` between ``a (B, N, 3)`` and ``b (B, M, 3)``, clamped at 0."""
    return unclamped_square_distances(a, b).clamp_min(0.0)


def unclamped_square_distances(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """:func:`square_distances` without the clamp (rounding may leave tiny negatives).

    For reductions (``min``) followed by a clamp: autograd then keeps no ``(B, N, M)`` tensor for the backward
    pass, only the inputs and the reduction's indices.
    """
    _check_points(a, "a")
    _check_points(b, "b")
    return (a * a).sum(-1, keepdim=True) - 2.0 * a @ b.transpose(1, 2) + (b * b).sum(-1).unsqueeze(1)


def farthest_point_sample(points: torch.Tensor, num_samples: int, start: int | torch.Tensor = 0) -> torch.Tensor:
    """Indices ``(B, num_samples)`` (int64) of a farthest-point subset of ``points (B, N, 3)``.

    The first index is ``start`` (one for all clouds, or one per cloud ``(B,)``, e.g. :func:`outermost_point`);
    each following one is the point farthest (Euclidean) from those chosen so far (ties go to the lowest index).
    Deterministic, so the same cloud always gives the same subset.
    """
    _check_points(points, "points")
    batch, n, _ = points.shape
    if not 0 < num_samples <= n:
        raise ValueError(f"farthest_point_sample: num_samples must be in [1, {n}], got {num_samples}")
    start = torch.as_tensor(start, dtype=torch.long, device=points.device).expand(batch).contiguous()
    if not bool(((start >= 0) & (start < n)).all()):
        raise ValueError(f"farthest_point_sample: start must be in [0, {n}), got {start.tolist()}")
    if points.device.type == "cpu":
        from dom_tasks.common.point_kernels import farthest_point_sample_cpu

        return farthest_point_sample_cpu(points, num_samples, start)
    chosen = torch.empty(batch, num_samples, dtype=torch.long, device=points.device)
    nearest = torch.full((batch, n), float("inf"), dtype=points.dtype, device=points.device)
    latest = start
    rows = torch.arange(batch, device=points.device)
    with torch.no_grad():
        for i in range(num_samples):
            chosen[:, i] = latest
            centre = points[rows, latest].unsqueeze(1)  # (B, 1, 3)
            nearest = torch.minimum(nearest, ((points - centre) ** 2).sum(-1))
            latest = nearest.argmax(-1)
    return chosen


def outermost_point(points: torch.Tensor) -> torch.Tensor:
    """Index ``(B,)`` (int64) of each cloud's point farthest from its centroid, ``points (B, N, 3)``.

    A farthest-point-sampling start fixed by the shape, not by the storage order (ties to the lowest index).
    """
    _check_points(points, "points")
    with torch.no_grad():
        return ((points - points.mean(dim=1, keepdim=True)) ** 2).sum(-1).argmax(dim=-1)


def gather(values: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``values (B, N, C)`` picked by ``index (B, ...)`` of ints in ``[0, N)``: result ``(B, ..., C)``."""
    if values.ndim != 3 or index.shape[0] != values.shape[0]:
        raise ValueError(f"gather: expected values (B, N, C) and index (B, ...), got {values.shape}, {index.shape}")
    flat = index.reshape(index.shape[0], -1, 1).expand(-1, -1, values.shape[-1])
    return values.gather(1, flat).reshape(*index.shape, values.shape[-1])


def knn(points: torch.Tensor, queries: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The ``k`` nearest ``points (B, N, 3)`` of each of ``queries (B, M, 3)``.

    Returns squared distances ``(B, M, k)`` in ascending order and their indices ``(B, M, k)`` into ``points``.
    The distances carry gradients when an input requires them (then the dense torch path runs on the CPU too).
    """
    if not 0 < k <= points.shape[1]:
        raise ValueError(f"knn: k must be in [1, {points.shape[1]}], got {k}")
    _check_points(points, "points")
    _check_points(queries, "queries")
    if points.device.type == "cpu" and not (points.requires_grad or queries.requires_grad):
        from dom_tasks.common.point_kernels import knn_cpu

        return knn_cpu(points, queries, k)
    d2, index = square_distances(queries, points).topk(k, dim=-1, largest=False, sorted=True)
    return d2, index


def ball_query(points: torch.Tensor, queries: torch.Tensor, radius: float, k: int) -> torch.Tensor:
    """Indices ``(B, M, k)`` of the (up to) ``k`` nearest ``points (B, N, 3)`` within ``radius`` of each query.

    Slots left empty because fewer than ``k`` points lie inside the ball repeat the nearest point, so every
    query gets ``k`` valid indices (the nearest point even when none lies inside the ball). Taking the nearest
    points rather than the first ones in storage order makes the result independent of the points' order.
    """
    return multi_ball_query(points, queries, [radius], [k])[0]


def multi_ball_query(points: torch.Tensor, queries: torch.Tensor, radii: Sequence[float],
                     ks: Sequence[int]) -> list[torch.Tensor]:
    """:func:`ball_query` for each ``(radius, k)`` pair, from one search of the ``max(ks)`` nearest points."""
    if len(radii) != len(ks) or not radii:
        raise ValueError(f"multi_ball_query: need one k per radius, got radii {radii} and ks {ks}")
    if min(radii) <= 0:
        raise ValueError(f"ball_query: radius must be positive, got {min(radii)}")
    d2_all, index_all = knn(points, queries, min(max(ks), points.shape[1]))
    out = []
    for radius, k in zip(radii, ks, strict=True):
        d2, index = d2_all[..., :k], index_all[..., :k]
        index = torch.where(d2 <= radius * radius, index, index[..., :1])
        if index.shape[-1] < k:
            index = torch.cat([index, index[..., :1].expand(-1, -1, k - index.shape[-1])], dim=-1)
        out.append(index)
    return out


def chamfer_distance(a: torch.Tensor, b: torch.Tensor, squared: bool = True) -> torch.Tensor:
    """Symmetric Chamfer distance ``(B,)`` between ``a (B, N, 3)`` and ``b (B, M, 3)``.

    ``mean_i min_j d(a_i, b_j) + mean_j min_i d(a_i, b_j)`` with ``d`` the squared distance (``squared=True``,
    units squared) or the distance (``squared=False``; a ``1e-8`` floor on the squared distance keeps its
    gradient finite). Memory for the backward pass is ``O(B (N + M))``.
    """
    d2 = unclamped_square_distances(a, b)
    a_to_b, b_to_a = d2.min(dim=2).values.clamp_min(0.0), d2.min(dim=1).values.clamp_min(0.0)
    if not squared:
        a_to_b, b_to_a = (a_to_b + 1e-8).sqrt(), (b_to_a + 1e-8).sqrt()
    return a_to_b.mean(-1) + b_to_a.mean(-1)


def _check_points(points: torch.Tensor, name: str) -> None:
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(f"expected {name} of shape (B, N, 3), got {tuple(points.shape)}")
