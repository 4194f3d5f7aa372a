"""The ``skeleton_merger`` extractor (Shi et al., "Skeleton Merger", CVPR 2021): keypoints learned by
reconstructing the cloud as a skeleton of segments between keypoint pairs.

:class:`KeypointEncoder` gives keypoints and one activation per pair; the skeleton decoder puts
``samples_per_edge`` points evenly along each segment ``k_i -> k_j`` and adds a learned offset per point (one
offset table shared by all shapes); the loss is the :func:`composite_chamfer` distance of the skeleton to the
cloud, plus a small L2 penalty on the offsets so the skeleton stays tied to the keypoints.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from perception.common.edges import edge_index
from perception.common.keypoint_encoder import DEFAULT_LEVELS, DEFAULT_PROPAGATION, KeypointEncoder
from perception.common.learned import KeypointNet, LearnedExtractor
from perception.common.pointnet2_backbone import Level
from perception.registry import register
from perception.skeleton_merger.composite_chamfer import composite_chamfer


class SkeletonMergerNet(KeypointNet):
    """Encoder, skeleton decoder and composite Chamfer loss.

    Args:
        num_keypoints, levels, propagation, head, edge_mlp: the :class:`KeypointEncoder`'s.
        samples_per_edge: skeleton points per keypoint pair (P).
        uncovered_penalty: cost per unit of activation budget a cloud point cannot spend (normalised length).
        offset_penalty: weight of the L2 penalty (sum of squares) on the learned offsets.
        chunk: parts compared with the cloud at a time (memory, see :func:`composite_chamfer`).
    """

    def __init__(self, num_keypoints: int = 32, levels: Sequence[Level] = DEFAULT_LEVELS,
                 propagation: Sequence[Sequence[int]] = DEFAULT_PROPAGATION, head: Sequence[int] = (128,),
                 edge_mlp: Sequence[int] = (512, 256), samples_per_edge: int = 16, uncovered_penalty: float = 20.0,
                 offset_penalty: float = 0.01, chunk: int = 64):
        super().__init__()
        if edge_mlp is None:
            raise ValueError("skeleton_merger needs edge activations: edge_mlp must be a list of widths")
        if samples_per_edge < 2:
            raise ValueError(f"samples_per_edge must be at least 2 (the segment's ends), got {samples_per_edge}")
        self.encoder = KeypointEncoder(num_keypoints, levels, propagation, head, edge_mlp)
        self.offsets = nn.Parameter(0.002 * torch.randn(self.encoder.num_edges, samples_per_edge, 3))
        fractions = torch.linspace(0.0, 1.0, samples_per_edge).view(1, 1, -1, 1)
        self.register_buffer("fractions", fractions, persistent=False)
        self.uncovered_penalty, self.offset_penalty, self.chunk = uncovered_penalty, offset_penalty, chunk

    def skeleton(self, keypoints: torch.Tensor) -> torch.Tensor:
        """Skeleton points ``(B, E, P, 3)`` of ``keypoints (B, K, 3)``: along each segment, plus the offsets."""
        pairs = edge_index(keypoints.shape[1], keypoints.device)
        starts, ends = keypoints[:, pairs[0]].unsqueeze(2), keypoints[:, pairs[1]].unsqueeze(2)
        return starts + self.fractions * (ends - starts) + self.offsets

    def losses(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        encoded = self.encoder(x)
        chamfer = composite_chamfer(x, self.skeleton(encoded.keypoints), encoded.edge_weights,
                                    self.uncovered_penalty, self.chunk).mean()
        offsets = self.offset_penalty * (self.offsets**2).sum()
        return {"loss": chamfer + offsets, "composite_chamfer": chamfer, "offsets": offsets}


@register("skeleton_merger")
class SkeletonMergerExtractor(LearnedExtractor):
    """Skeleton Merger keypoints ``(B, N, 3) -> (B, K, 3)``, metres; config: :class:`SkeletonMergerNet`'s arguments."""

    net_class = SkeletonMergerNet
    forwarded_options = (net_class,)  # its **config: the network's arguments (schema/perception/<name>)
    plugin_name = "skeleton_merger"
