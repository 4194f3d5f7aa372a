"""Learned keypoint extractors: a torch network behind the :class:`KeypointExtractor` interface.

* :class:`KeypointNet` — what a learned extractor's network provides: a :class:`KeypointEncoder` and its
  self-supervised training losses, both on normalised clouds;
* :class:`LearnedExtractor` — normalises metres to ``[-1, 1]``, runs the network, returns metres; saves and
  loads the network's weights together with its full constructor config, the training set's hash and its
  :class:`~perception.common.input_contract.InputContract`: the task whose data it was trained on
  (:meth:`LearnedExtractor.check_trained_for` checks it against the task being run) and how its inputs were made
  (the experiment layer reads its clouds so); a file that is not such a checkpoint is refused with its path and
  what it holds;
* :func:`normalise` — the normalisation: centre of the bounding box to 0, largest half-extent to 1 (one scale
  for all axes, so shapes are not distorted).

A plugin subclasses :class:`LearnedExtractor`, names its network class in ``net_class`` and registers itself.
"""

from __future__ import annotations

import abc
import inspect
import pickle
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import torch
from torch import nn

from dom_tasks.common.atomic_files import write_atomically
from dom_tasks.common.plain import plain
from perception.common.extractor import KeypointExtractor
from perception.common.input_contract import InputContract
from perception.common.keypoint_encoder import KeypointEncoder
from perception.common.model_manifest import model_file
from perception.registry import EXTRACTORS

CHECKPOINT_FORMAT = "dom.learned_extractor.v2"
"""What :meth:`LearnedExtractor.save` writes: v1's keys with ``contract`` (:meth:`InputContract.as_dict`) in place
of v1's ``trained_on`` (the task)."""
V1_FORMAT = "dom.learned_extractor.v1"
"""Checkpoints written before the input contract: read, their ``trained_on`` (if any) the contract's only field."""
REQUIRED_KEYS = {CHECKPOINT_FORMAT: ("plugin", "config", "state_dict", "contract"),
                 V1_FORMAT: ("plugin", "config", "state_dict")}
FORCE_HINT = "pass perception.force_task_mismatch=true to run anyway"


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



class _MetricKeypoints(NamedTuple):
    """Keypoints ``metres (B, K, 3)`` of a batch and its normalisation ``scale (B, 1, 1)`` m."""

    metres: torch.Tensor
    scale: torch.Tensor

class LearnedExtractor(KeypointExtractor):
    """A :class:`KeypointNet` as an extractor of keypoints in metres.

    What its weights were trained to read: :attr:`contract`, the input contract its checkpoint records (None for
    an untrained network; a checkpoint written before the contract existed gives one of its task alone, or of
    nothing). Which task's data it was trained on: :attr:`trained_on`, the contract's task;
    :meth:`check_trained_for` compares it with the task being run.

    Args:
        weights: a checkpoint written by :meth:`save` to start from (its config must match), or None for an
            untrained network.
        device: where the network runs (``"cpu"``, ``"cuda"``); inputs may live anywhere.
        model: the name in ``models/perception/manifest.json`` of the model ``weights`` is a file of (the perception
            configs set ``weights`` to its file of the task), or None (``weights`` named by path). Checked: a file
            that is not the model's file of the task it records is refused.
        **config: the network's constructor arguments (``net_class``); missing ones take its defaults.
    """

    net_class: ClassVar[type[KeypointNet]]
    plugin_name: ClassVar[str]

    def __init__(self, weights: str | Path | None = None, device: str = "cpu", model: str | None = None,
                 **config: Any):
        bound = inspect.signature(self.net_class).bind(**config)
        bound.apply_defaults()
        self.config = plain(dict(bound.arguments))
        self.net = self.net_class(**self.config).to(device)
        self.num_keypoints = self.net.num_keypoints
        self.dataset_hash: str | None = None
        self.contract: InputContract | None = None
        """What the weights were trained to read, as their checkpoint records it (None: untrained)."""
        self.checkpoint_path: Path | None = None if weights is None else Path(weights)
        self.untrained = weights is None
        if weights is not None:
            if not Path(weights).is_file():
                raise FileNotFoundError(f"{self.plugin_name}: no checkpoint at {weights} (tools/train_perception.py "
                                        "writes one; models/perception/ holds the committed ones)")
            checkpoint = _read_checkpoint(weights, self.plugin_name)
            if checkpoint["config"] != self.config:
                raise ValueError(f"{weights}: trained with config {checkpoint['config']}, asked for {self.config}")
            self.net.load_state_dict(checkpoint["state_dict"])
            self.dataset_hash = checkpoint.get("dataset_hash")
            self.contract = _contract(checkpoint, weights)
        if model is not None:
            self._check_model(model)

    @property
    def trained_on(self) -> str | None:
        """The task whose data the weights were trained on, as their checkpoint records it (None: not recorded)."""
        return None if self.contract is None else self.contract.task

    def _check_model(self, model: str) -> None:
        """Refuse weights that are not the file of manifest model ``model`` for the task they record."""
        if self.checkpoint_path is None:
            raise ValueError(f"{self.plugin_name}: perception.model={model} but weights is null: a perception config "
                             "sets weights to the model's file of the task; where weights is set to null (training), "
                             "pass perception.weights=<file> instead")
        if self.trained_on is None:
            raise ValueError(f"{self.checkpoint_path} records no task, so it cannot be checked against "
                             f"perception.model={model}: leave perception.model out (null)")
        expected = model_file(model, self.trained_on)
        if expected.resolve() != self.checkpoint_path.resolve():
            raise ValueError(f"perception.weights={self.checkpoint_path} is not perception.model={model}, whose "
                             f"{self.trained_on} file is {expected}: give one of them, not both")

    def check_trained_for(self, task_name: str, force: bool = False) -> str:
        """Check that the weights were trained on ``task_name``'s data; returns what the check found (to log).

        The task recorded in the checkpoint decides. A checkpoint that records none is judged by its file name
        where that follows the ``models/perception/`` convention ``<config>_<task>.pt`` (a name that starts with
        the plugin name): it matches if the name ends in ``_<task_name>``. Any other name (a run directory's
        ``extractor.pt``) leaves the task unknown, which passes. A mismatch raises ``ValueError`` unless
        ``force``.
        """
        if self.untrained:
            return f"{self.plugin_name}: untrained (no checkpoint), no task to check"
        source = self.checkpoint_path if self.checkpoint_path is not None else "(in memory)"
        if self.trained_on is not None:
            if self.trained_on == task_name:
                return f"{source}: trained on {task_name} data (recorded in the checkpoint)"
            problem = f"{source}: trained on {self.trained_on} data, running {task_name}"
        elif self.checkpoint_path is None or not self.checkpoint_path.stem.startswith(f"{self.plugin_name}_"):
            return (f"{source}: trained-on task unknown (the checkpoint records none and its name does not follow "
                    f"<config>_<task>.pt); not checked against {task_name}")
        elif self.checkpoint_path.stem.endswith(f"_{task_name}"):
            return f"{source}: trained on {task_name} data (by its file name; the checkpoint records no task)"
        else:
            problem = (f"{source}: {self.checkpoint_path.name} records no task; by the models/perception naming "
                       f"<config>_<task>.pt it was not trained for {task_name}, the task running (its name does "
                       f"not end in _{task_name})")
        if not force:
            raise ValueError(f"{problem}; {FORCE_HINT}")
        return f"{problem}: running anyway (forced)"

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

    def consistency_loss(self, cloud: torch.Tensor, other: torch.Tensor) -> torch.Tensor:
        """Mean distance between the keypoints of two point samplings ``cloud, other (B, N, 3)`` m of the same
        ``B`` frames, in ``cloud``'s normalised units: the sampling-consistency training term (both batches go
        through the encoder together, so BatchNorm sees one batch). The network's mode is left to the caller."""
        first, second = self._keypoints_together(cloud, other)
        return ((first.metres - second.metres) / first.scale).norm(dim=-1).mean()

    def smoothness_loss(self, previous: torch.Tensor, current: torch.Tensor, following: torch.Tensor) -> torch.Tensor:
        """Mean norm of the keypoints' second difference over three consecutive frames ``(B, N, 3)`` m each of
        ``B`` smooth motions, in ``current``'s normalised units: the temporal-smoothness training term (a material
        point moving smoothly has a second difference near zero; keypoints that jump between frames do not).
        The norm, not its square, so that the rare true accelerations of the motions cost little. All three go
        through the encoder together; the network's mode is left to the caller."""
        before, now, after = self._keypoints_together(previous, current, following)
        return ((after.metres - 2 * now.metres + before.metres) / now.scale).norm(dim=-1).mean()

    def _keypoints_together(self, *clouds: torch.Tensor) -> list[_MetricKeypoints]:
        """Keypoints in metres of several equally shaped batches ``(B, N, 3)`` m, one encoder pass (training)."""
        if len({tuple(c.shape) for c in clouds}) != 1:
            raise ValueError(f"the batches must have one shape, got {[tuple(c.shape) for c in clouds]}")
        normalised = [normalise(c.to(self.device)) for c in clouds]
        keypoints = self.net.encoder(torch.cat([x for x, _, _ in normalised])).keypoints.split(len(clouds[0]))
        return [_MetricKeypoints(k * scale + centre, scale) for k, (_, centre, scale) in zip(keypoints, normalised,
                                                                                          strict=True)]

    def save(self, path: str | Path, dataset_hash: str | None = None, contract: InputContract | None = None) -> None:
        """Write weights, full config, plugin name, training-set hash and input contract (these two default to the
        ones loaded; no contract at all: one of the family alone) to ``path``. A contract of another family than
        this plugin raises ``ValueError``."""
        contract = contract or self.contract or InputContract(family=self.plugin_name)
        if contract.family != self.plugin_name:
            raise ValueError(f"{path}: a {self.plugin_name} network cannot record the input contract of a "
                             f"{contract.family} one")
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        checkpoint = {
            "format": CHECKPOINT_FORMAT,
            "plugin": self.plugin_name,
            "config": self.config,
            "state_dict": {k: v.detach().cpu() for k, v in self.net.state_dict().items()},
            "dataset_hash": dataset_hash if dataset_hash is not None else self.dataset_hash,
            "contract": contract.as_dict(),
        }
        write_atomically(path, lambda file: torch.save(checkpoint, file))

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu") -> LearnedExtractor:
        """The extractor saved at ``path``; called on :class:`LearnedExtractor` itself, the plugin named in it."""
        checkpoint = _read_checkpoint(path, None if cls is LearnedExtractor else cls.plugin_name)
        target = EXTRACTORS.get(checkpoint["plugin"]) if cls is LearnedExtractor else cls
        return target(weights=path, device=device, **checkpoint["config"])


def _read_checkpoint(path: str | Path, plugin: str | None) -> dict:
    """The checkpoint at ``path``; anything else raises ``ValueError("not a dom checkpoint: <path>: <found>")``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")

    def refuse(found: str) -> ValueError:
        return ValueError(f"not a dom checkpoint: {path}: {found} (expected a {CHECKPOINT_FORMAT} file written by "
                          "LearnedExtractor.save)")

    size = path.stat().st_size
    if size == 0:
        raise refuse("an empty file (0 bytes)")
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        if str(err).startswith("Weights only load failed"):
            raise refuse("a torch file holding objects other than tensors and plain containers") from None
        raise refuse(f"{size} bytes that torch.load cannot read (UnpicklingError), starting {_head(path)}") from None
    except Exception as err:  # torch raises many kinds on a file that is not its own
        raise refuse(f"{size} bytes that torch.load cannot read ({type(err).__name__}), starting {_head(path)}") \
            from None
    if not isinstance(checkpoint, dict):
        raise refuse(f"a {type(checkpoint).__name__}")
    if "format" not in checkpoint:
        keys = sorted(map(str, checkpoint))
        if {"identity", "net", "optimiser"} <= set(checkpoint):
            raise refuse(f"a training run's checkpoint.pt (keys {keys}); the trained extractor is the extractor.pt "
                         "beside it")
        raise refuse(f"a dict with keys {keys} and no format")
    if checkpoint["format"] not in REQUIRED_KEYS:
        raise refuse(f"format {checkpoint['format']!r}")
    missing = [key for key in REQUIRED_KEYS[checkpoint["format"]] if key not in checkpoint]
    if missing:
        raise refuse(f"a {checkpoint['format']} file that lacks {missing}")
    if plugin is not None and checkpoint["plugin"] != plugin:
        raise ValueError(f"{path} holds a {checkpoint['plugin']!r} extractor, not {plugin!r}")
    return checkpoint


def _contract(checkpoint: dict, path: str | Path) -> InputContract:
    """The input contract of a read checkpoint (:func:`_read_checkpoint`): its own, or a v1 file's task alone;
    ``ValueError`` naming ``path`` for one that is malformed or of another family than the checkpoint's plugin."""
    if checkpoint["format"] == V1_FORMAT:
        return InputContract(family=checkpoint["plugin"], task=checkpoint.get("trained_on"))
    contract = InputContract.from_dict(checkpoint["contract"], str(path))
    if contract.family != checkpoint["plugin"]:
        raise ValueError(f"{path}: holds a {checkpoint['plugin']!r} network whose input contract is of family "
                         f"{contract.family!r}")
    return contract


def _head(path: Path, count: int = 16) -> str:
    with path.open("rb") as f:
        return repr(f.read(count))
