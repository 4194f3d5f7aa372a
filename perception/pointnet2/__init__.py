"""The ``pointnet2`` ablation: Key-Grid's PointNet++ encoder and loss with a plain decoder (no grid heatmap).
Selected by ``perception=pointnet2`` (or ``pointnet2_compact`` / ``pointnet2_fast``)."""

from perception.pointnet2.pointnet2 import PointNet2Extractor, PointNet2KeypointNet

__all__ = ["PointNet2Extractor", "PointNet2KeypointNet"]
