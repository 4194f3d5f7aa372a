"""Key-Grid's grid heatmap: how close each point of a fixed 3D grid lies to the keypoint skeleton.

For keypoints ``k_1..k_K`` (normalised coordinates) and edge weights ``s_ij`` in (0, 1) over the
``E = K(K-1)/2`` pairs ``i < j`` (:func:`perception.common.edges.edge_index` order), the heat of grid point ``g`` is

    heat(g) = max_ij  s_ij * exp(-d(g, [k_i, k_j])^2 / nu)

with ``d`` the distance to the segment. :class:`GridHeatmap` holds the grid and gives each grid point's
feature ``[heat, x, y, z]`` and, for any query point, the feature of its nearest grid point.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from perception.common.edges import edge_index

FEATURE_CHANNELS = 4  # heat and the grid point's coordinates


def segment_square_distances(points: torch.Tensor, starts: torch.Tensor, ends: torch.Tensor) -> torch.Tensor:
    """Squared distances ``(B, E, G)`` from ``points (G, 3)`` to the segments ``starts (B, E, 3)``–``ends (B, E, 3)``.

    Computed from dot products (batched matrix products, no ``(B, E, G, 3)`` intermediate); a degenerate
    segment (``start == end``) gives the distance to its point.
    """
    direction = ends - starts  # (B, E, 3)
    length2 = (direction * direction).sum(-1, keepdim=True)  # (B, E, 1)
    g_dot_dir = torch.einsum("gc,bec->beg", points, direction)
    start_dot_dir = (starts * direction).sum(-1, keepdim=True)
    t = ((g_dot_dir - start_dot_dir) / length2.clamp_min(1e-12)).clamp(0.0, 1.0)  # (B, E, G)
    # |g - s - t d|^2 = |g|^2 - 2 g.s + |s|^2 - 2 t (g.d - s.d) + t^2 |d|^2
    g2 = (points * points).sum(-1)  # (G,)
    g_dot_start = torch.einsum("gc,bec->beg", points, starts)
    start2 = (starts * starts).sum(-1, keepdim=True)
    d2 = g2 - 2.0 * g_dot_start + start2 - 2.0 * t * (g_dot_dir - start_dot_dir) + t * t * length2
    return d2.clamp_min(0.0)


class GridHeatmap(nn.Module):
    """A fixed regular grid in the cube ``[-1, 1]^3`` and the skeleton heat on it.

    Args:
        shape: grid points per axis ``(nx, ny, nz)``, each at least 2.
        nu: width of the heat kernel, normalised units squared.
    """

    def __init__(self, shape: Sequence[int] = (16, 16, 8), nu: float = 2.5e-3):
        super().__init__()
        if len(shape) != 3 or min(shape) < 2:
            raise ValueError(f"grid shape must be three sizes >= 2, got {shape}")
        if nu <= 0:
            raise ValueError(f"heat kernel width nu must be positive, got {nu}")
        self.shape, self.nu = tuple(int(n) for n in shape), float(nu)
        axes = [torch.linspace(-1.0, 1.0, n) for n in self.shape]
        grid = torch.stack(torch.meshgrid(*axes, indexing="ij"), dim=-1).reshape(-1, 3)
        self.register_buffer("points", grid, persistent=False)  # (G, 3), x slowest, z fastest

    def heat(self, keypoints: torch.Tensor, edge_weights: torch.Tensor) -> torch.Tensor:
        """Heat ``(B, G)`` in [0, 1] from ``keypoints (B, K, 3)`` and ``edge_weights (B, K(K-1)/2)``."""
        pairs = edge_index(keypoints.shape[1], keypoints.device)
        if edge_weights.shape != (keypoints.shape[0], pairs.shape[1]):
            raise ValueError(f"edge weights must be (B, {pairs.shape[1]}), got {tuple(edge_weights.shape)}")
        d2 = segment_square_distances(self.points, keypoints[:, pairs[0]], keypoints[:, pairs[1]])
        return (edge_weights.unsqueeze(-1) * torch.exp(-d2 / self.nu)).max(dim=1).values

    def features(self, heat: torch.Tensor) -> torch.Tensor:
        """Grid-point features ``(B, G, 4)``: ``[heat, x, y, z]``."""
        return torch.cat([heat.unsqueeze(-1), self.points.expand(heat.shape[0], -1, -1)], dim=-1)

    def nearest(self, grid_features: torch.Tensor, query: torch.Tensor) -> torch.Tensor:
        """Features ``(B, N, C)`` of the grid point nearest to each of ``query (B, N, 3)`` (clamped into the cube)."""
        sizes = torch.tensor(self.shape, device=query.device)
        cell = ((query + 1.0) * 0.5 * (sizes - 1)).round().long()
        cell = torch.minimum(cell.clamp_min(0), sizes - 1)
        flat = (cell[..., 0] * self.shape[1] + cell[..., 1]) * self.shape[2] + cell[..., 2]  # (B, N)
        return grid_features.gather(1, flat.unsqueeze(-1).expand(-1, -1, grid_features.shape[-1]))
