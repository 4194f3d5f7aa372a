"""The two sequential point-cloud searches as compiled Warp kernels for the CPU.

On the CPU a loop of torch operations pays ~10-50 us of framework overhead per call, and a dense distance
matrix plus ``topk`` reads the whole ``(B, M, N)`` matrix several times. These kernels are what
:mod:`dom_tasks.common.point_ops` runs on CPU tensors (CUDA tensors keep the torch implementations there):

* :func:`farthest_point_sample_cpu` ``(B, N, 3) -> (B, M)`` int64: the greedy farthest-point choice (start
  point first, then the point of largest squared distance to the chosen set, ties to the lowest index), with
  the same float32 arithmetic as the torch loop;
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


def farthest_point_sample_cpu(points: torch.Tensor, num_samples: int, start: torch.Tensor) -> torch.Tensor:
    """Indices ``(B, num_samples)`` (int64) of a farthest-point subset of CPU ``points (B, N, 3)``, from the
    indices ``start (B,)`` int64.

    Arguments are checked by the caller (:func:`dom_tasks.common.point_ops.farthest_point_sample`)."""
    wp.init()
    batch, n, _ = points.shape
    chosen = torch.empty(batch, num_samples, dtype=torch.int64)
    nearest = torch.full((batch, n), float("inf"), dtype=torch.float32)
    wp.launch(_farthest_point_kernel, dim=batch, device="cpu",
              inputs=[_vec3(points), wp.from_torch(start.cpu()), wp.from_torch(nearest)],
              outputs=[wp.from_torch(chosen)])
    return chosen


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
def _farthest_point_kernel(points: wp.array2d(dtype=wp.vec3), start: wp.array(dtype=wp.int64),
                           nearest: wp.array2d(dtype=float), chosen: wp.array2d(dtype=wp.int64)):
    cloud = wp.tid()
    latest = int(start[cloud])
    for i in range(chosen.shape[1]):
        chosen[cloud, i] = wp.int64(latest)
        centre = points[cloud, latest]
        best = float(-1.0)  # noqa: UP018 (Warp: a local reassigned in a loop needs a typed constructor)
        best_index = int(0)  # noqa: UP018
        for j in range(points.shape[1]):
            d = wp.min(nearest[cloud, j], _square_distance(points[cloud, j], centre))
            nearest[cloud, j] = d
            if d > best:
                best = d
                best_index = j
        latest = best_index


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
