"""The keypoint encoder shared by the learned extractors (Key-Grid, PointNet++, Skeleton Merger).

A PointNet++ MSG segmentation backbone on normalised coordinates gives per-point features; a per-point
``K``-channel head with a softmax over the points gives weights ``W (B, K, N)`` and keypoints ``W X``, which
therefore lie in the convex hull of the cloud; an MLP on the max-pooled deepest features gives one weight in
(0, 1) per keypoint pair (``K(K-1)/2``, :func:`perception.common.edges.edge_index` order).

Defaults are the Key-Grid / Skeleton Merger sizes for 2048-point clouds in ``[-1, 1]^3``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from perception.common.pointnet2_backbone import FeaturePropagationPath, Level, PointNet2Encoder, SharedMLP

DEFAULT_LEVELS: tuple[dict, ...] = (
    {"centroids": 1024, "radii": [0.05, 0.1], "samples": [16, 32], "mlps": [[16, 16, 32], [32, 32, 64]]},
    {"centroids": 256, "radii": [0.1, 0.2], "samples": [16, 32], "mlps": [[64, 64, 128], [64, 96, 128]]},
    {"centroids": 64, "radii": [0.2, 0.4], "samples": [16, 32], "mlps": [[128, 196, 256], [128, 196, 256]]},
    {"centroids": 16, "radii": [0.4, 0.8], "samples": [16, 32], "mlps": [[256, 256, 512], [256, 384, 512]]},
)
DEFAULT_PROPAGATION: tuple[list[int], ...] = ([256, 256], [256, 256], [256, 128], [128, 128, 128])


@dataclass
class EncodedCloud:
    """What the encoder makes of a normalised cloud ``x (B, N, 3)``.

    Attributes:
        keypoints: ``(B, K, 3)``, normalised coordinates.
        weights: ``(B, K, N)``, each row a softmax over the points.
        edge_weights: ``(B, K(K-1)/2)`` in (0, 1), or None for an encoder without the edge head.
        xyzs, feats: the PointNet++ levels' coordinates and features (level 0 = the input).
    """

    keypoints: torch.Tensor
    weights: torch.Tensor
    edge_weights: torch.Tensor | None
    xyzs: list[torch.Tensor]
    feats: list[torch.Tensor]


class KeypointEncoder(nn.Module):
    """Normalised cloud ``(B, N, 3)`` -> :class:`EncodedCloud`.

    Args:
        num_keypoints: K.
        levels: set-abstraction levels (:mod:`perception.common.pointnet2_backbone`), fine to coarse.
        propagation: feature-propagation widths back to the input, deepest first (one list per level).
        head: hidden widths of the per-point keypoint head.
        edge_mlp: hidden widths of the edge-weight MLP on the global feature; None for no edge weights.
    """

    def __init__(self, num_keypoints: int = 32, levels: Sequence[Level] = DEFAULT_LEVELS,
                 propagation: Sequence[Sequence[int]] = DEFAULT_PROPAGATION, head: Sequence[int] = (128,),
                 edge_mlp: Sequence[int] | None = (512, 256)):
        super().__init__()
        if num_keypoints < 2:
            raise ValueError(f"need at least 2 keypoints (one edge), got {num_keypoints}")
        self.num_keypoints = num_keypoints
        self.num_edges = num_keypoints * (num_keypoints - 1) // 2
        self.backbone = PointNet2Encoder(levels, in_channels=3)
        self.propagation = FeaturePropagationPath(self.backbone.channels, propagation)
        self.head = nn.Sequential(SharedMLP(self.propagation.out_channels, head), nn.Linear(head[-1], num_keypoints))
        self.edges = None if edge_mlp is None else nn.Sequential(
            SharedMLP(self.backbone.channels[-1], edge_mlp), nn.Linear(edge_mlp[-1], self.num_edges))

    def forward(self, x: torch.Tensor) -> EncodedCloud:
        xyzs, feats = self.backbone(x, x)
        logits = self.head(self.propagation(xyzs, feats))  # (B, N, K)
        weights = torch.softmax(logits.transpose(1, 2), dim=-1)  # (B, K, N)
        edge_weights = None if self.edges is None else torch.sigmoid(self.edges(feats[-1].max(dim=1).values))
        return EncodedCloud(weights @ x, weights, edge_weights, xyzs, feats)
