"""Skeleton Merger's composite Chamfer distance (Shi et al., CVPR 2021), vectorised over the parts.

A skeleton is ``E`` parts (point sets ``(P, 3)``, one per keypoint pair) with activations ``a_e`` in [0, 1].
With ``d`` the Euclidean distance:

* fidelity: every part's points lie near the cloud, weighted by activation:
  ``mean_e a_e * mean_p min_n d(part_ep, x_n)``;
* coverage: every cloud point is explained by the nearest parts within an activation budget of 1: sort the parts
  by ``D_ne = min_p d(x_n, part_ep)``, give part ``e`` (in that order) the share ``w_ne = min(a_e, budget left)``,
  add ``mean_n sum_e w_ne D_ne``, and ``penalty * mean_n (budget left at the end)`` for points the active parts
  cannot cover.
"""

from __future__ import annotations

import torch

from dom_tasks.common.point_ops import unclamped_square_distances


def composite_chamfer(cloud: torch.Tensor, parts: torch.Tensor, activations: torch.Tensor,
                      uncovered_penalty: float = 20.0, chunk: int = 64) -> torch.Tensor:
    """Composite Chamfer distance ``(B,)`` of ``cloud (B, N, 3)``, ``parts (B, E, P, 3)``, ``activations (B, E)``.

    ``chunk`` parts are compared with the cloud at a time (peak memory ``B * chunk * P * N`` floats; the backward
    pass keeps only ``O(B E (P + N))``).
    """
    batch, num_parts, per_part, _ = parts.shape
    if activations.shape != (batch, num_parts):
        raise ValueError(f"activations must be {(batch, num_parts)}, got {tuple(activations.shape)}")
    part_to_cloud, cloud_to_part = [], []
    for start in range(0, num_parts, chunk):
        block = parts[:, start:start + chunk]
        d2 = unclamped_square_distances(block.reshape(batch, -1, 3), cloud).reshape(batch, block.shape[1], per_part, -1)
        part_to_cloud.append(d2.min(dim=3).values)  # (B, e, P)
        cloud_to_part.append(d2.min(dim=2).values)  # (B, e, N)
    part_to_cloud = _distance(torch.cat(part_to_cloud, dim=1))
    cloud_to_part = _distance(torch.cat(cloud_to_part, dim=1)).transpose(1, 2)  # (B, N, E)
    fidelity = (activations * part_to_cloud.mean(-1)).mean(-1)

    nearest_first, order = cloud_to_part.sort(dim=-1)
    budget_used = activations.unsqueeze(1).expand_as(order).gather(-1, order).cumsum(-1).clamp(max=1.0)
    shares = torch.diff(budget_used, dim=-1, prepend=torch.zeros_like(budget_used[..., :1]))
    coverage = (shares * nearest_first).sum(-1).mean(-1)
    uncovered = (1.0 - budget_used[..., -1]).mean(-1)
    return fidelity + coverage + uncovered_penalty * uncovered


def _distance(d2: torch.Tensor) -> torch.Tensor:
    return (d2.clamp_min(0.0) + 1e-8).sqrt()
