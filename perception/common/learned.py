"""Learned keypoint extractors: a torch network behind the :class:`KeypointExtractor` interface.

* :class:`KeypointNet` — what a learned extractor's network provides: a :class:`KeypointEncoder` and its
  self-supervised training losses, both on normalised clouds;
* :class:`LearnedExtractor` — normalises metres to ``[-1, 1]``, runs the network, returns metres; saves and
  loads the network's weights together with its full constructor config (and the training set's hash);
* :func:`normalise` — the normalisation: centre of the bounding box to 0, largest half-extent to 1 (one scale
  for all axes, so shapes are not distorted).

A plugin subclasses :class:`LearnedExtractor`, names its network class in ``net_class`` and registers itself.
"""

from __future__ import annotations

import abc
import inspect
from pathlib import Path
from typing import Any, ClassVar

import torch
from torch import nn

from dom_tasks.common.plain import plain
from perception.common.extractor import KeypointExtractor
from perception.common.keypoint_encoder import KeypointEncoder
from perception.registry import EXTRACTORS

CHECKPOINT_FORMAT = "dom.learned_extractor.v1"


def normalise(cloud: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``cloud (B, N, 3)`` mapped into ``[-1, 1]^3``: ``(x, centre (B, 1, 3), scale (B, 1, 1))``.

    ``x = (cloud - centre) / scale``.

    A cloud with zero extent raises ``ValueError``.
    """
    low, high = cloud.min(dim=1, keepdim=True).values, cloud.max(dim=1, keepdim=True).values
    centre = 0.5 * (low + high)
    scale = 0.5 * (high - low).amax(dim=-1, keepdim=True)
    if not bool((scale > 0).all()):
        raise ValueError("cannot normalise a point cloud of zero extent (all points coincide)")
    return (cloud - centre) / scale, centre, scale


class KeypointNet(nn.Module, abc.ABC):
    """A network with ``encoder`` (:class:`KeypointEncoder`) and self-supervised losses on normalised clouds."""

    encoder: KeypointEncoder

    @property
    def num_keypoints(self) -> int:
        return self.encoder.num_keypoints

    @abc.abstractmethod
    def losses(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """Scalar training losses of a normalised batch ``x (B, N, 3)``; ``"loss"`` is the total to minimise."""


class LearnedExtractor(KeypointExtractor):
    """A :class:`KeypointNet` as an extractor of keypoints in metres.

    Args:
        weights: a checkpoint written by :meth:`save` to start from (its config must match), or None for an
            untrained network.
        device: where the network runs (``"cpu"``, ``"cuda"``); inputs may live anywhere.
        **config: the network's constructor arguments (``net_class``); missing ones take its defaults.
    """

    net_class: ClassVar[type[KeypointNet]]
    plugin_name: ClassVar[str]

    def __init__(self, weights: str | Path | None = None, device: str = "cpu", **config: Any):
        bound = inspect.signature(self.net_class).bind(**config)
        bound.apply_defaults()
        self.config = plain(dict(bound.arguments))
        self.net = self.net_class(**self.config).to(device)
        self.num_keypoints = self.net.num_keypoints
        self.dataset_hash: str | None = None
        self.untrained = weights is None
        if weights is not None:
            if not Path(weights).is_file():
                raise FileNotFoundError(f"{self.plugin_name}: no checkpoint at {weights} (tools/train_perception.py "
                                        "writes one; models/perception/ holds the committed ones)")
            checkpoint = _read_checkpoint(weights, self.plugin_name)
            if checkpoint["config"] != self.config:
                raise ValueError(f"{weights}: trained with config {checkpoint['config']}, asked for {self.config}")
            self.net.load_state_dict(checkpoint["state_dict"])
            self.dataset_hash = checkpoint["dataset_hash"]

    @property
    def min_points(self) -> int:
        """Points per cloud the network needs: the centroids its set-abstraction levels sample."""
        return max(level.centroids for level in self.net.encoder.backbone.levels)

    @property
    def device(self) -> torch.device:
        return next(self.net.parameters()).device

    def extract_batch(self, cloud: torch.Tensor) -> torch.Tensor:
        self.net.eval()
        with torch.no_grad():
            x, centre, scale = normalise(cloud.to(self.device))
            keypoints = self.net.encoder(x).keypoints * scale + centre
        return keypoints.to(cloud.device)

    def losses(self, cloud: torch.Tensor) -> dict[str, torch.Tensor]:
        """Training losses (normalised units) of a batch ``cloud (B, N, 3)`` in metres.

        The network's train/eval mode is left to the caller.
        """
        x, _, _ = normalise(cloud.to(self.device))
        return self.net.losses(x)

    def save(self, path: str | Path, dataset_hash: str | None = None) -> None:
        """Write weights, full config, plugin name and training-set hash (default: the one loaded) to ``path``."""
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        torch.save({
            "format": CHECKPOINT_FORMAT,
            "plugin": self.plugin_name,
            "config": self.config,
            "state_dict": {k: v.detach().cpu() for k, v in self.net.state_dict().items()},
            "dataset_hash": dataset_hash if dataset_hash is not None else self.dataset_hash,
        }, path)

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu") -> LearnedExtractor:
        """The extractor saved at ``path``; called on :class:`LearnedExtractor` itself, the plugin named in it."""
        checkpoint = _read_checkpoint(path, None if cls is LearnedExtractor else cls.plugin_name)
        target = EXTRACTORS.get(checkpoint["plugin"]) if cls is LearnedExtractor else cls
        return target(weights=path, device=device, **checkpoint["config"])


def _read_checkpoint(path: str | Path, plugin: str | None) -> dict:
    checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a learned-extractor checkpoint ({CHECKPOINT_FORMAT})")
    if plugin is not None and checkpoint["plugin"] != plugin:
        raise ValueError(f"{path} holds a {checkpoint['plugin']!r} extractor, not {plugin!r}")
    return checkpoint
