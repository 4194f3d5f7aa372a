"""perception: keypoint extractors as plugins, one subpackage each, over :mod:`perception.common`.

=====================  ==========================================  ==============================
subpackage             method                                      config (``perception=...``)
=====================  ==========================================  ==============================
``keygrid/``           Key-Grid, the paper's perception            keygrid
``pointnet2/``         Key-Grid without its grid heatmap           pointnet2
``skeleton_merger/``   Skeleton Merger                             skeleton_merger
``fpfh/``              FPFH descriptors, tracked (learning-free)   fpfh
``oracle/``            ground-truth material points                oracle
=====================  ==========================================  ==============================

A learned one's network size is ``perception_sizes@perception=paper|compact|fast`` (``configs/perception_sizes/``),
its trained model ``perception.model=<name>`` (``models/perception/manifest.json``).

A plugin imports :mod:`perception.common`, :mod:`perception.registry` and :mod:`dom_tasks.common` only; it
never imports another plugin, the controllers, the env or the experiment layer. Importing this package loads
neither sapien, mani_skill nor Warp's kernels.
"""

from perception import fpfh, keygrid, oracle, pointnet2, skeleton_merger  # noqa: F401  (register the built-ins)
from perception.common.extractor import KeypointExtractor
from perception.registry import EXTRACTORS, available, make, register

__all__ = ["EXTRACTORS", "KeypointExtractor", "available", "make", "register"]
