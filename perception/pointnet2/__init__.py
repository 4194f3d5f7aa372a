"""The ``pointnet2`` ablation: Key-Grid's PointNet++ encoder and loss with a plain decoder (no grid heatmap).
Selected by ``perception=pointnet2`` (sizes: ``perception_sizes@perception=paper|compact|fast``)."""

from perception.pointnet2.pointnet2 import PointNet2Extractor, PointNet2KeypointNet

__all__ = ["PointNet2Extractor", "PointNet2KeypointNet"]
