"""The ``pointnet2`` extractor: Key-Grid's encoder and loss with a plain decoder (no grid heatmap).

The ablation that isolates the heatmap: the decoder sees only the encoder's features, so the keypoints are
shaped by the keypoint-to-farthest-points term alone (and by the backbone they share with the decoder).
"""

from __future__ import annotations

from collections.abc import Sequence

from perception.common.keypoint_encoder import DEFAULT_LEVELS, DEFAULT_PROPAGATION
from perception.common.learned import LearnedExtractor
from perception.common.pointnet2_backbone import Level
from perception.common.reconstruction_net import DEFAULT_DECODER, DEFAULT_RECONSTRUCTION_MLP, ReconstructionKeypointNet
from perception.registry import register


class PointNet2KeypointNet(ReconstructionKeypointNet):
    """:class:`ReconstructionKeypointNet` without decoder features and without edge weights (nothing would use
    them); args as its, less ``edge_mlp`` and ``extra_channels``."""

    def __init__(self, num_keypoints: int = 32, levels: Sequence[Level] = DEFAULT_LEVELS,
                 propagation: Sequence[Sequence[int]] = DEFAULT_PROPAGATION, head: Sequence[int] = (128,),
                 decoder: Sequence[Sequence[int]] = DEFAULT_DECODER,
                 reconstruction_mlp: Sequence[int] = DEFAULT_RECONSTRUCTION_MLP, fps_ratio: float = 1.4):
        super().__init__(num_keypoints, levels, propagation, head, None, decoder, reconstruction_mlp, fps_ratio)


@register("pointnet2")
class PointNet2Extractor(LearnedExtractor):
    """PointNet++ keypoints ``(B, N, 3) -> (B, K, 3)``, metres; config: :class:`PointNet2KeypointNet`'s arguments."""

    net_class = PointNet2KeypointNet
    forwarded_options = (net_class,)  # its **config: the network's arguments (schema/perception/<name>)
    plugin_name = "pointnet2"
