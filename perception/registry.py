"""The perception plugin family: keypoint extractors, third-party ones via entry-point group ``dom.perception``."""

from dom_tasks.common.registry import Registry
from perception.common.extractor import KeypointExtractor

EXTRACTORS: Registry[KeypointExtractor] = Registry("perception", entry_point_group="dom.perception")
register = EXTRACTORS.register
make = EXTRACTORS.make
available = EXTRACTORS.available
