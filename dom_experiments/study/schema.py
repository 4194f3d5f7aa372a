"""The typed schema of ``tools/study.py``'s config (``configs/study.yaml`` and a ``configs/study/`` option).

The ``study`` node is a :class:`~dom_experiments.study.grid.StudySpec` (what runs: the grid, the seeds) and an
:class:`~dom_experiments.study.execution.ExecutionOptions` (where and how wide), typed and defaulting as their
signatures say (:func:`~dom_experiments.config.plugin_schema.signature_schema`); ``study.yaml`` names the schema
first in its defaults list and holds only Hydra's settings. A wrong type (``study.workers=two``) or an unknown key
(``study.nope=1``) is refused at composition, naming the key and the value.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from dom_experiments.config.plugin_schema import SCHEMA_GROUP, signature_schema
from dom_experiments.study.execution import ExecutionOptions
from dom_experiments.study.grid import StudySpec

StudyNodeSchema = signature_schema("StudyNodeSchema", StudySpec, ExecutionOptions)
"""The ``study`` node: :class:`StudySpec`'s arguments, then :class:`ExecutionOptions`'."""


@dataclass
class StudyToolSchema:
    """``configs/study.yaml``.

    Attributes:
        study: :data:`StudyNodeSchema` (a ``configs/study/`` option sets the grid).
        resume: a study directory to resume: finished trials are kept, the others run.
    """

    study: StudyNodeSchema = field(default_factory=StudyNodeSchema)  # type: ignore[valid-type]
    resume: Optional[str] = None  # noqa: UP045  (OmegaConf reads typing.Optional)


def store_schemas() -> None:
    """Store ``schema/tool/study`` in Hydra's ConfigStore."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group=f"{SCHEMA_GROUP}/tool", name="study", node=StudyToolSchema, provider="dom")
