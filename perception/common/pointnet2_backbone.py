"""PointNet++ building blocks (Qi et al., 2017) in pure PyTorch: multi-scale-grouping set abstraction and
feature propagation, channel-last.

* :class:`SetAbstractionMSG` — farthest-point centroids, ball-query groups at several radii, a shared MLP and
  max-pool per radius: ``(B, N, 3), (B, N, C) -> (B, M, 3), (B, M, C')``;
* :class:`PointNet2Encoder` — a stack of set abstractions: the coordinates and features of every level;
* :class:`FeaturePropagationPath` — from the deepest level back to the input resolution, interpolating
  (3 nearest, inverse squared distance) and concatenating each level's skip features and optional extra features;
* :class:`SharedMLP` — a per-point MLP (Linear, BatchNorm, ReLU per layer).

A level is configured by a mapping ``{"centroids": M, "radii": [r...], "samples": [k...], "mlps": [[c...]...]}``
(one sample count and MLP per radius; radii in the coordinates' unit).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import torch
from torch import nn

from dom_tasks.common.point_ops import farthest_point_sample, gather, knn, multi_ball_query, outermost_point

Level = Mapping[str, object]


class SharedMLP(nn.Module):
    """Per-point MLP ``(..., in_channels) -> (..., widths[-1])``: Linear, BatchNorm over channels, ReLU per layer.

    In eval mode each BatchNorm is folded into its Linear layer (one affine map per layer, same result).
    """

    def __init__(self, in_channels: int, widths: Sequence[int]):
        super().__init__()
        if not widths:
            raise ValueError("SharedMLP needs at least one layer width")
        layers: list[nn.Module] = []
        for width in widths:
            layers += [nn.Linear(in_channels, width), _ChannelBatchNorm(width), nn.ReLU()]
            in_channels = width
        self.layers = nn.Sequential(*layers)
        self.out_channels = in_channels

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.training:
            return self.layers(x)
        for linear, norm in zip(self.layers[0::3], self.layers[1::3], strict=True):
            scale = norm.weight * torch.rsqrt(norm.running_var + norm.eps)
            bias = (linear.bias - norm.running_mean) * scale + norm.bias
            x = torch.relu(nn.functional.linear(x, linear.weight * scale[:, None], bias))
        return x


class SetAbstractionMSG(nn.Module):
    """Multi-scale-grouping set abstraction.

    Args:
        centroids: number of farthest-point centroids M.
        radii: ball radii, one per scale.
        samples: points grouped per ball, one per scale.
        mlps: MLP widths, one list per scale.
        in_channels: feature channels C of the input points (0 for coordinates only).
    """

    def __init__(self, centroids: int, radii: Sequence[float], samples: Sequence[int],
                 mlps: Sequence[Sequence[int]], in_channels: int):
        super().__init__()
        if not len(radii) == len(samples) == len(mlps):
            raise ValueError(f"set abstraction: radii {radii}, samples {samples} and mlps need one entry per scale")
        self.centroids, self.radii, self.samples = int(centroids), [float(r) for r in radii], [int(s) for s in samples]
        self.mlps = nn.ModuleList(SharedMLP(in_channels + 3, widths) for widths in mlps)
        self.out_channels = sum(mlp.out_channels for mlp in self.mlps)

    def forward(self, xyz: torch.Tensor, features: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """Centroids ``(B, M, 3)`` and their features ``(B, M, C')`` from ``xyz (B, N, 3)``, ``features (B, N, C)``."""
        if xyz.shape[1] < self.centroids:
            raise ValueError(f"set abstraction needs at least {self.centroids} points, got {xyz.shape[1]}")
        centres = gather(xyz, farthest_point_sample(xyz, self.centroids, outermost_point(xyz)))
        pooled = []
        for index, mlp in zip(multi_ball_query(xyz, centres, self.radii, self.samples), self.mlps, strict=True):
            # index: (B, M, k) per scale
            grouped = gather(xyz, index) - centres.unsqueeze(2)
            if features is not None:
                grouped = torch.cat([grouped, gather(features, index)], dim=-1)
            pooled.append(mlp(grouped).max(dim=2).values)
        return centres, torch.cat(pooled, dim=-1)


class PointNet2Encoder(nn.Module):
    """A stack of :class:`SetAbstractionMSG` levels.

    Args:
        levels: one mapping per level (see the module docstring), from fine to coarse.
        in_channels: feature channels of the input points.
    """

    def __init__(self, levels: Sequence[Level], in_channels: int):
        super().__init__()
        self.levels = nn.ModuleList()
        self.channels = [in_channels]
        for level in levels:
            sa = SetAbstractionMSG(level["centroids"], level["radii"], level["samples"], level["mlps"],
                                   self.channels[-1])
            self.levels.append(sa)
            self.channels.append(sa.out_channels)

    def forward(self, xyz: torch.Tensor, features: torch.Tensor) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """Coordinates ``[(B, N_l, 3)]`` and features ``[(B, N_l, C_l)]`` of levels ``0..L`` (0 = the input)."""
        xyzs, feats = [xyz], [features]
        for sa in self.levels:
            xyz, features = sa(xyz, features)
            xyzs.append(xyz)
            feats.append(features)
        return xyzs, feats


def interpolate(xyz: torch.Tensor, source_xyz: torch.Tensor, source_features: torch.Tensor) -> torch.Tensor:
    """Features ``(B, N, C)`` at ``xyz (B, N, 3)``: mean over the 3 nearest of ``source_xyz (B, S, 3)`` weighted
    by inverse squared distance.

    With a single source point its features are broadcast.
    """
    if source_xyz.shape[1] == 1:
        return source_features.expand(-1, xyz.shape[1], -1)
    d2, index = knn(source_xyz, xyz, min(3, source_xyz.shape[1]))
    weight = 1.0 / (d2 + 1e-8)
    weight = weight / weight.sum(-1, keepdim=True)
    return (gather(source_features, index) * weight.unsqueeze(-1)).sum(dim=2)


class FeaturePropagationPath(nn.Module):
    """Feature propagation from the deepest encoder level back to level 0.

    At level ``l = L-1, ..., 0`` the features of level ``l+1`` (the encoder's at the start, then the path's own)
    are interpolated to the level's points and concatenated with the encoder's skip features of that level
    (none at level 0, whose inputs are coordinates, not learned features) and, if given, extra per-point
    features; a :class:`SharedMLP` follows.

    Args:
        encoder_channels: feature channels of encoder levels ``0..L`` (:attr:`PointNet2Encoder.channels`).
        widths: MLP widths per step, deepest first (``L`` lists).
        extra_channels: channels of the extra features added at every level.
    """

    def __init__(self, encoder_channels: Sequence[int], widths: Sequence[Sequence[int]], extra_channels: int = 0):
        super().__init__()
        depth = len(encoder_channels) - 1
        if len(widths) != depth:
            raise ValueError(f"feature propagation needs {depth} width lists (one per level), got {len(widths)}")
        self.steps = nn.ModuleList()
        coarse = encoder_channels[-1]
        for level, step_widths in zip(range(depth - 1, -1, -1), widths, strict=True):
            skip = encoder_channels[level] if level > 0 else 0
            self.steps.append(SharedMLP(coarse + skip + extra_channels, step_widths))
            coarse = self.steps[-1].out_channels
        self.out_channels = coarse

    def forward(self, xyzs: Sequence[torch.Tensor], feats: Sequence[torch.Tensor],
                extra: Callable[[torch.Tensor], torch.Tensor] | None = None) -> torch.Tensor:
        """Per-point features ``(B, N_0, C)`` at level 0.

        Args:
            xyzs, feats: the encoder's per-level coordinates and features.
            extra: maps a level's coordinates ``(B, N_l, 3)`` to extra features ``(B, N_l, extra_channels)``.
        """
        current = feats[-1]
        for step, level in zip(self.steps, range(len(xyzs) - 2, -1, -1), strict=True):
            parts = [interpolate(xyzs[level], xyzs[level + 1], current)]
            if level > 0:
                parts.append(feats[level])
            if extra is not None:
                parts.append(extra(xyzs[level]))
            current = step(torch.cat(parts, dim=-1))
        return current


class _ChannelBatchNorm(nn.BatchNorm1d):
    """BatchNorm1d over the last (channel) dimension of a tensor of any rank."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return super().forward(x.reshape(-1, x.shape[-1])).reshape(x.shape)
