"""The typed schema of ``tools/train_perception.py``'s config (``configs/train_perception.yaml``).

``train`` is a :class:`perception.common.training.TrainConfig` (its ``seed`` is the tool's), typed and defaulting
as its signature says (:func:`~dom_experiments.config.plugin_schema.signature_schema`); ``perception`` is typed by
its plugin's schema. A wrong type (``train.steps=many``) or an unknown key (``train.nope=1``) is refused at
composition, naming the key and the value. (Here, not in a room above, because what it types lives below the
experiment layer, in ``perception``.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from dom_experiments.config.plugin_schema import SCHEMA_GROUP, signature_schema
from perception.common.training import TrainConfig

TrainSchema = signature_schema("TrainSchema", TrainConfig, leave_out=("seed",))


@dataclass
class TrainPerceptionToolSchema:
    """``configs/train_perception.yaml``.

    Attributes:
        perception: the ``configs/perception`` option trained (its ``weights``: a checkpoint fine-tunes it).
        dataset: path to ``<name>.npz`` (with ``<name>.json`` beside it).
        seed: seeds the initial weights and the batch order.
        cloud_resamples: how the loop is to read the model (network inputs averaged per camera cloud): recorded in
            ``extractor.pt``'s input contract, with the dataset's task, sampling and points per cloud.
        train: :data:`TrainSchema`.
    """

    perception: Any = "???"
    dataset: str = "???"
    seed: int = 0
    cloud_resamples: int = 1
    train: TrainSchema = field(default_factory=TrainSchema)  # type: ignore[valid-type]


def store_schemas() -> None:
    """Store ``schema/tool/train_perception`` in Hydra's ConfigStore."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group=f"{SCHEMA_GROUP}/tool", name="train_perception",
                                 node=TrainPerceptionToolSchema, provider="dom")
