"""The ``keygrid`` extractor (Hou et al., "Key-Grid", NeurIPS 2024): keypoints learned by reconstructing the
cloud from a grid heatmap of the keypoint skeleton.

On top of :class:`ReconstructionKeypointNet`, every decoder level receives, for each of its points, the
``[heat, x, y, z]`` feature of the nearest point of a fixed grid in ``[-1, 1]^3``, with the heat computed from
the keypoints and the edge weights (:mod:`perception.keygrid.grid_heatmap`). The heatmap is the only path from the
keypoints to the reconstruction, which is what makes the keypoints describe the shape.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial

import torch

from perception.common.keypoint_encoder import DEFAULT_LEVELS, DEFAULT_PROPAGATION, EncodedCloud
from perception.common.learned import LearnedExtractor
from perception.common.pointnet2_backbone import Level
from perception.common.reconstruction_net import DEFAULT_DECODER, DEFAULT_RECONSTRUCTION_MLP, ReconstructionKeypointNet
from perception.keygrid.grid_heatmap import FEATURE_CHANNELS, GridHeatmap
from perception.registry import register


class KeyGridNet(ReconstructionKeypointNet):
    """Key-Grid's network. Args as :class:`ReconstructionKeypointNet`'s, plus the grid ``grid_shape`` (points per
    axis) and heat width ``nu`` (normalised units squared)."""

    def __init__(self, num_keypoints: int = 32, levels: Sequence[Level] = DEFAULT_LEVELS,
                 propagation: Sequence[Sequence[int]] = DEFAULT_PROPAGATION, head: Sequence[int] = (128,),
                 edge_mlp: Sequence[int] = (512, 256), decoder: Sequence[Sequence[int]] = DEFAULT_DECODER,
                 reconstruction_mlp: Sequence[int] = DEFAULT_RECONSTRUCTION_MLP, fps_ratio: float = 1.4,
                 grid_shape: Sequence[int] = (16, 16, 8), nu: float = 2.5e-3):
        if edge_mlp is None:
            raise ValueError("keygrid needs edge weights for its heatmap: edge_mlp must be a list of widths")
        super().__init__(num_keypoints, levels, propagation, head, edge_mlp, decoder, reconstruction_mlp, fps_ratio,
                         extra_channels=FEATURE_CHANNELS)
        self.grid = GridHeatmap(grid_shape, nu)

    def decoder_features(self, encoded: EncodedCloud) -> Callable[[torch.Tensor], torch.Tensor]:
        grid_features = self.grid.features(self.grid.heat(encoded.keypoints, encoded.edge_weights))
        return partial(self.grid.nearest, grid_features)


@register("keygrid")
class KeyGridExtractor(LearnedExtractor):
    """Key-Grid keypoints ``(B, N, 3) -> (B, K, 3)``, metres; config: :class:`KeyGridNet`'s arguments."""

    net_class = KeyGridNet
    forwarded_options = (net_class,)  # its **config: the network's arguments (schema/perception/<name>)
    plugin_name = "keygrid"
