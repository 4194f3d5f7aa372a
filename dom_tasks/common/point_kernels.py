"""The two sequential point-cloud searches as compiled Warp kernels for the CPU.

On the CPU a loop of torch operations pays ~10-50 us of framework overhead per call, and a dense distance
matrix plus ``topk`` reads the whole ``(B, M, N)`` matrix several times. These kernels are what
:mod:`dom_tasks.common.point_ops` runs on CPU tensors (CUDA tensors keep the torch implementations there):

* :func:`farthest_point_sample_cpu` ``(B, N, 3) -> (B, M)`` int64: the greedy farthest-point choice (start
  point first, then the point of largest squared distance to the chosen set, ties to the lowest index), with
  the same float32 arithmetic as the torch loop, skipping the blocks of points that a chosen point cannot
  bring nearer (9641 camera points to 2048: ~9 ms of one core, 61 ms with the plain loop);
* :func:`knn_cpu` ``(B, N, 3), (B, M, 3) -> (B, M, k), (B, M, k)``: squared distances in ascending order and
  their indices (ties to the lowest index), by one pass over the points per query with an insertion-sorted
  list of the ``k`` best.

Neither is differentiable (they return indices; distances for the callers' weights are recomputed in torch
where gradients are needed).
"""

from __future__ import annotations

import torch
import warp as wp

wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)  # no kernel-module load lines

FPS_BLOCK = 64
"""Points per block of :func:`farthest_point_sample_cpu`'s skip test."""

SPATIAL_ORDER_MIN = 1024
"""Clouds of fewer points are blocked in storage order by :func:`farthest_point_sample_cpu`: sorting them costs more
than the skipped blocks save."""


def farthest_point_sample_cpu(points: torch.Tensor, num_samples: int, start: torch.Tensor) -> torch.Tensor:
    """Indices ``(B, num_samples)`` (int64) of a farthest-point subset of CPU ``points (B, N, 3)``, from the
    indices ``start (B,)`` int64.

    The greedy choice of the plain loop over all points, the same float32 squared distances and ties, so the
    same indices; but each chosen point updates only the blocks of :data:`FPS_BLOCK` points (consecutive in
    :func:`spatial_order`) whose bounding box lies nearer to it than their farthest point lies to the chosen
    set: the others cannot change (see :func:`_farthest_point_kernel`). Arguments are checked by the caller
    (:func:`dom_tasks.common.point_ops.farthest_point_sample`)."""
    wp.init()
    points = points.detach().to(torch.float32).contiguous()
    batch, n, _ = points.shape
    if n >= SPATIAL_ORDER_MIN:
        order = spatial_order(points)
        ordered = points.gather(1, order[..., None].expand(-1, -1, 3))
    else:
        order, ordered = torch.arange(n).expand(batch, n).contiguous(), points
    lows, highs = _block_boxes(ordered)
    chosen = torch.empty(batch, num_samples, dtype=torch.int64)
    nearest = torch.full((batch, n), float("inf"), dtype=torch.float32)
    block_best = torch.empty(lows.shape[:2], dtype=torch.float32)  # the first point sets them
    block_arg = torch.empty(lows.shape[:2], dtype=torch.int64)
    wp.launch(_farthest_point_kernel, dim=batch, device="cpu",
              inputs=[_vec3(points), _vec3(ordered), wp.from_torch(order), wp.from_torch(start.cpu()), _vec3(lows),
                      _vec3(highs), FPS_BLOCK],
              outputs=[wp.from_torch(nearest), wp.from_torch(block_best), wp.from_torch(block_arg),
                       wp.from_torch(chosen)])
    return chosen


def _block_boxes(ordered: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The low and high corners ``(B, blocks, 3)`` of the bounding boxes of ``ordered (B, N, 3)``'s consecutive
    blocks of :data:`FPS_BLOCK` points (the last one possibly shorter)."""
    batch, n, _ = ordered.shape
    blocks = -(-n // FPS_BLOCK)
    padded = torch.cat([ordered, ordered[:, -1:].expand(-1, blocks * FPS_BLOCK - n, -1)], dim=1)
    padded = padded.view(batch, blocks, FPS_BLOCK, 3)
    return padded.amin(dim=2), padded.amax(dim=2)


def spatial_order(points: torch.Tensor) -> torch.Tensor:
    """A permutation ``(B, N)`` int64 of each cloud of ``points (B, N, 3)`` into Morton (Z-curve) order on a
    1024^3 grid over its bounding box: consecutive points in it lie close together."""
    low = points.amin(dim=1, keepdim=True)
    span = (points.amax(dim=1, keepdim=True) - low).clamp_min(torch.finfo(torch.float32).tiny)
    cells = ((points - low) / span * 1023).nan_to_num(0.0).to(torch.int64).clamp_(0, 1023)
    code = _spread_bits(cells[..., 0]) | (_spread_bits(cells[..., 1]) << 1) | (_spread_bits(cells[..., 2]) << 2)
    return code.argsort(dim=1)


def _spread_bits(value: torch.Tensor) -> torch.Tensor:
    """10-bit integers with two zero bits put between their bits (the Morton code of one axis)."""
    for shift, mask in ((16, 0x030000FF), (8, 0x0300F00F), (4, 0x030C30C3), (2, 0x09249249)):
        value = (value | (value << shift)) & mask
    return value


def knn_cpu(points: torch.Tensor, queries: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The ``k`` nearest of CPU ``points (B, N, 3)`` for each of ``queries (B, M, 3)``: squared distances
    ``(B, M, k)`` float32 ascending and indices ``(B, M, k)`` int64. Arguments are checked by the caller."""
    wp.init()
    batch, m, _ = queries.shape
    d2 = torch.full((batch, m, k), float("inf"), dtype=torch.float32)
    index = torch.zeros(batch, m, k, dtype=torch.int64)
    wp.launch(_knn_kernel, dim=(batch, m), device="cpu", inputs=[_vec3(points), _vec3(queries)],
              outputs=[wp.from_torch(d2), wp.from_torch(index)])
    return d2, index


def _vec3(points: torch.Tensor) -> wp.array:
    return wp.from_torch(points.detach().to(torch.float32).contiguous(), dtype=wp.vec3)


@wp.func
def _square_distance(a: wp.vec3, b: wp.vec3) -> float:
    offset = a - b
    return offset[0] * offset[0] + offset[1] * offset[1] + offset[2] * offset[2]


@wp.kernel
def _farthest_point_kernel(points: wp.array2d(dtype=wp.vec3), ordered: wp.array2d(dtype=wp.vec3),
                           order: wp.array2d(dtype=wp.int64), start: wp.array(dtype=wp.int64),
                           lows: wp.array2d(dtype=wp.vec3), highs: wp.array2d(dtype=wp.vec3), block: int,
                           nearest: wp.array2d(dtype=float), block_best: wp.array2d(dtype=float),
                           block_arg: wp.array2d(dtype=wp.int64), chosen: wp.array2d(dtype=wp.int64)):
    """``ordered[c, s] = points[c, order[c, s]]``, in blocks of ``block`` with bounding boxes ``lows``, ``highs``;
    ``nearest`` (by position in ``ordered``) the squared distance to the chosen set; per block, its largest
    ``nearest`` (``block_best``) and the index of that point (``block_arg``, the lowest of equals).

    A block is skipped when its box is at least as far (squared, less a 1e-5 margin) from the chosen point as its
    best is from the chosen set: every point of it is then at least as far (the box's squared distance is the
    points' expression on a smaller offset, and float32 rounding is monotonic), its ``min`` keeps ``nearest`` and
    the block keeps its best. The first point updates every block. The next point is the best of the blocks'
    bests, ties to the lowest index: what the loop over all the points picks."""
    cloud = wp.tid()
    n = ordered.shape[1]
    latest = int(start[cloud])
    for i in range(chosen.shape[1]):
        chosen[cloud, i] = wp.int64(latest)
        centre = points[cloud, latest]
        best = float(-1.0)  # noqa: UP018 (Warp: a local reassigned in a loop needs a typed constructor)
        best_index = wp.int64(0)
        for b in range(block_best.shape[1]):
            gap = wp.max(wp.max(lows[cloud, b] - centre, centre - highs[cloud, b]), wp.vec3(0.0))
            if i == 0 or _square_distance(gap, wp.vec3(0.0)) * 0.99999 < block_best[cloud, b]:
                block_max = float(-1.0)  # noqa: UP018
                block_index = wp.int64(0)
                for s in range(b * block, wp.min(n, (b + 1) * block)):
                    d = wp.min(nearest[cloud, s], _square_distance(ordered[cloud, s], centre))
                    nearest[cloud, s] = d
                    if d > block_max or (d == block_max and order[cloud, s] < block_index):
                        block_max = d
                        block_index = order[cloud, s]
                block_best[cloud, b] = block_max
                block_arg[cloud, b] = block_index
            if block_best[cloud, b] > best or (block_best[cloud, b] == best and block_arg[cloud, b] < best_index):
                best = block_best[cloud, b]
                best_index = block_arg[cloud, b]
        latest = int(best_index)


@wp.kernel
def _knn_kernel(points: wp.array2d(dtype=wp.vec3), queries: wp.array2d(dtype=wp.vec3),
                d2: wp.array3d(dtype=float), index: wp.array3d(dtype=wp.int64)):
    cloud, query = wp.tid()
    k = d2.shape[2]
    q = queries[cloud, query]
    for j in range(points.shape[1]):
        d = _square_distance(points[cloud, j], q)
        if d < d2[cloud, query, k - 1]:
            slot = k - 1
            while slot > 0 and d2[cloud, query, slot - 1] > d:  # equal distances keep the lower index first
                d2[cloud, query, slot] = d2[cloud, query, slot - 1]
                index[cloud, query, slot] = index[cloud, query, slot - 1]
                slot -= 1
            d2[cloud, query, slot] = d
            index[cloud, query, slot] = wp.int64(j)
