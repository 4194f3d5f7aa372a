"""The typed schema of ``tools/collect.py``'s config (``configs/collect.yaml``).

Its keys are the arguments of :class:`~dom_experiments.collection.datasets.CollectionConfig` (``cloud`` holds its
cloud-preparation ones), of each set's :class:`~dom_experiments.collection.datasets.SetSpec` and of
:func:`~dom_experiments.collection.datasets.collect`, typed and defaulting as those signatures say
(:func:`~dom_experiments.config.plugin_schema.signature_schema`), plus the tool's ``task``, ``out_dir`` and
``threads``. A wrong type (``num_points=many``) or an unknown key (``sets.train.nope=1``) is refused at
composition, naming the key and the value.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dom_experiments.collection.datasets import CollectionConfig, SetSpec, collect
from dom_experiments.config.plugin_schema import SCHEMA_GROUP, signature_schema
from dom_experiments.loop.schema import TaskSchema

CLOUD_KEYS = ("voxel", "radius", "min_neighbours")
"""The :class:`CollectionConfig` arguments under ``cloud``: how a camera cloud is prepared."""
CloudSchema = signature_schema("CloudSchema", CollectionConfig, only=CLOUD_KEYS)
SetSchema = signature_schema("SetSchema", SetSpec, leave_out=("name",))
"""A set of ``sets`` (its key is the set's name)."""
CollectSchema = signature_schema("CollectSchema", CollectionConfig, collect,
                                 leave_out=("env_id", "sets", "env_kwargs", *CLOUD_KEYS, "config", "out_dir"))
"""The settings of :class:`CollectionConfig` and :func:`collect` a config sets at the top level."""


@dataclass
class CollectToolSchema(CollectSchema):  # type: ignore[valid-type, misc]
    """``configs/collect.yaml``.

    Attributes:
        task: the ``configs/task`` option collected on.
        out_dir: where the sets are written (default ``data/<task>``).
        threads: torch CPU threads (farthest point sampling).
        cloud: :data:`CloudSchema`.
        sets: set name -> :data:`SetSchema`.
    """

    task: TaskSchema = field(default_factory=TaskSchema)
    out_dir: str = "???"
    threads: int = 1
    cloud: CloudSchema = field(default_factory=CloudSchema)  # type: ignore[valid-type]
    sets: dict[str, SetSchema] = field(default_factory=dict)  # type: ignore[valid-type]


def store_schemas() -> None:
    """Store ``schema/tool/collect`` in Hydra's ConfigStore."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group=f"{SCHEMA_GROUP}/tool", name="collect", node=CollectToolSchema,
                                 provider="dom")
