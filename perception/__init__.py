"""perception: keypoint extractors as plugins (see :class:`perception.extractor.KeypointExtractor`)."""

from perception import fpfh, keygrid, oracle, pointnet2_keypoints, skeleton_merger  # noqa: F401  (register the built-ins)
from perception.extractor import KeypointExtractor
from perception.registry import EXTRACTORS, available, make, register

__all__ = ["EXTRACTORS", "KeypointExtractor", "available", "make", "register"]
