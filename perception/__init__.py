"""perception: keypoint extractors as plugins (see :class:`perception.extractor.KeypointExtractor`)."""

from perception import oracle  # noqa: F401  (registers the built-in plugin)
from perception.extractor import KeypointExtractor
from perception.registry import EXTRACTORS, available, make, register

__all__ = ["EXTRACTORS", "KeypointExtractor", "available", "make", "register"]
