"""Skeleton Merger (Shi et al., CVPR 2021): keypoints learned by reconstructing the cloud as a skeleton of
segments, with the composite Chamfer loss. Selected by ``perception=skeleton_merger`` (sizes:
``perception_sizes@perception=paper|compact|fast``)."""

from perception.skeleton_merger.skeleton_merger import SkeletonMergerExtractor, SkeletonMergerNet

__all__ = ["SkeletonMergerExtractor", "SkeletonMergerNet"]
