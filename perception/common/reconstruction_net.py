"""Keypoints learned by reconstructing the cloud: the network shared by ``keygrid`` and ``pointnet2``.

:class:`KeypointEncoder` gives keypoints; a feature-propagation decoder over the encoder's levels (its skip
features, plus whatever per-point features a subclass adds, e.g. Key-Grid's grid heatmap) ends in a per-point
MLP that predicts xyz at the input's resolution. The loss (Key-Grid, eq. 5), on normalised clouds ``X``::

    Chamfer(reconstruction, X) + Chamfer(keypoints, FPS_M(X)),   M = round(fps_ratio * K)

with Chamfer on distances (not squared), so both terms are in normalised length units.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import nn

from dom_tasks.common.point_ops import chamfer_distance, farthest_point_sample, gather, outermost_point
from perception.common.keypoint_encoder import DEFAULT_LEVELS, DEFAULT_PROPAGATION, EncodedCloud, KeypointEncoder
from perception.common.learned import KeypointNet
from perception.common.pointnet2_backbone import FeaturePropagationPath, Level, SharedMLP

DEFAULT_DECODER: tuple[list[int], ...] = ([256, 256], [256, 256], [256, 128], [128, 128, 128])
DEFAULT_RECONSTRUCTION_MLP: tuple[int, ...] = (128, 128, 128, 64, 32, 16)


class ReconstructionKeypointNet(KeypointNet):
    """Encoder, decoder and loss; subclasses may add per-point decoder features (:meth:`decoder_features`).

    Args:
        num_keypoints, levels, propagation, head, edge_mlp: the :class:`KeypointEncoder`'s.
        decoder: decoder feature-propagation widths, deepest first (one list per level).
        reconstruction_mlp: hidden widths of the final per-point MLP (a linear layer to xyz follows).
        fps_ratio: M / K, the size of the farthest-point target set relative to the keypoints.
        extra_channels: channels of the subclass's decoder features.
    """

    def __init__(self, num_keypoints: int = 32, levels: Sequence[Level] = DEFAULT_LEVELS,
                 propagation: Sequence[Sequence[int]] = DEFAULT_PROPAGATION, head: Sequence[int] = (128,),
                 edge_mlp: Sequence[int] | None = (512, 256), decoder: Sequence[Sequence[int]] = DEFAULT_DECODER,
                 reconstruction_mlp: Sequence[int] = DEFAULT_RECONSTRUCTION_MLP, fps_ratio: float = 1.4,
                 extra_channels: int = 0):
        super().__init__()
        if fps_ratio < 1.0:
            raise ValueError(f"fps_ratio must be at least 1 (M >= K), got {fps_ratio}")
        self.encoder = KeypointEncoder(num_keypoints, levels, propagation, head, edge_mlp)
        self.decoder = FeaturePropagationPath(self.encoder.backbone.channels, decoder, extra_channels)
        self.to_xyz = nn.Sequential(SharedMLP(self.decoder.out_channels, reconstruction_mlp),
                                    nn.Linear(reconstruction_mlp[-1], 3))
        self.num_targets = round(fps_ratio * num_keypoints)

    def decoder_features(self, encoded: EncodedCloud) -> Callable[[torch.Tensor], torch.Tensor] | None:
        """Per-point extra decoder features as a function of a level's points ``(B, N_l, 3)``; None for none."""
        return None

    def forward(self, x: torch.Tensor) -> tuple[EncodedCloud, torch.Tensor]:
        """The encoding of ``x (B, N, 3)`` and the reconstruction ``(B, N, 3)`` (normalised coordinates)."""
        encoded = self.encoder(x)
        features = self.decoder(encoded.xyzs, encoded.feats, self.decoder_features(encoded))
        return encoded, self.to_xyz(features)

    def losses(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        encoded, reconstruction = self(x)
        if x.shape[1] < self.num_targets:
            raise ValueError(f"need at least {self.num_targets} points for the keypoint target, got {x.shape[1]}")
        targets = gather(x, farthest_point_sample(x, self.num_targets, outermost_point(x)))
        reconstruction_loss = chamfer_distance(reconstruction, x, squared=False).mean()
        keypoint_loss = chamfer_distance(encoded.keypoints, targets, squared=False).mean()
        return {"loss": reconstruction_loss + keypoint_loss, "reconstruction": reconstruction_loss,
                "keypoints": keypoint_loss}
