"""What a learned extractor's network was trained to read: the input contract its checkpoint records.

A network trained on farthest-point clouds reads fixed-pixel clouds badly, and the other way round, and nothing in
its output says so. :class:`InputContract` is what a checkpoint (:meth:`LearnedExtractor.save
<perception.common.learned.LearnedExtractor.save>`) says of the inputs it was made for, so that whoever reads it
(the experiment's feature reader) can take its settings from it and refuse ones that contradict it.

Every field but ``family`` may be ``None``: not recorded (a checkpoint written before the field existed, a dataset
that does not say how it was made). A field that is not recorded constrains nothing.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

from dom_tasks.common.checks import is_integer, require

SAMPLINGS = ("farthest_point", "fixed_pixels")
"""How a network input is made of a camera cloud: voxel thinning, outlier removal and farthest points
(``"farthest_point"``, the paper's), or the points of the best-ranked pixels of fixed pixel rankings
(``"fixed_pixels"``)."""
SIZES = ("fast", "compact", "paper", "custom")
"""The encoder's size: ``configs/perception_sizes/fast.yaml`` or ``compact.yaml``, the network's own defaults (the
paper's, ``"paper"``), or anything else (``"custom"``)."""
READ_FIELDS = ("sampling", "points", "resamples")
"""The fields that say how the network's inputs are to be made (the others say what the network is)."""


@dataclass(frozen=True)
class InputContract:
    """The inputs a learned extractor's weights were trained (and evaluated) to read.

    Attributes:
        family: the perception plugin whose network it is (``"keygrid"``, ``"pointnet2"``, ...).
        task: the ``configs/task`` option whose data it was trained on (``"slit_open"``); None: not recorded.
        sampling: how each network input was made of a camera cloud, one of :data:`SAMPLINGS`; None: not recorded.
        points: points per network input ``N`` (the paper: 2048); None: not recorded.
        resamples: how many network inputs of one camera cloud the loop averages the keypoints over (the experiment's
            ``cloud_resamples``; 1: one input a reading); None: not recorded.
        size: the encoder's size, one of :data:`SIZES`; None: not recorded.

    Checked at construction: ``ValueError`` naming the field, its value and what is allowed.
    """

    family: str
    task: str | None = None
    sampling: str | None = None
    points: int | None = None
    resamples: int | None = None
    size: str | None = None

    def __post_init__(self) -> None:
        owner = "input contract"
        require("family", self.family, isinstance(self.family, str) and self.family != "",
                "a plugin name (a non-empty string)", owner)
        require("task", self.task, self.task is None or (isinstance(self.task, str) and self.task != ""),
                "a task name (a non-empty string) or None", owner)
        for name, allowed in (("sampling", SAMPLINGS), ("size", SIZES)):
            value = getattr(self, name)
            require(name, value, value is None or value in allowed, f"one of {allowed} or None", owner)
        for name in ("points", "resamples"):
            value = getattr(self, name)
            require(name, value, value is None or (is_integer(value) and value >= 1), "a positive integer or None",
                    owner)

    def as_dict(self) -> dict[str, Any]:
        """The contract as plain values (what a checkpoint holds: ``torch.load(weights_only=True)`` reads it)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str) -> InputContract:
        """The contract of :meth:`as_dict`'s mapping; ``ValueError`` naming ``source`` (the file it came from) for a
        mapping with unknown or missing keys or a bad value."""
        known = {f.name for f in fields(cls)}
        if not isinstance(data, Mapping) or set(data) - known or "family" not in data:
            keys = sorted(map(str, data)) if isinstance(data, Mapping) else type(data).__name__
            raise ValueError(f"{source}: the input contract must be a mapping of {sorted(known)} with family, got "
                             f"{keys}")
        try:
            return cls(**data)
        except ValueError as err:
            raise ValueError(f"{source}: {err}") from None
