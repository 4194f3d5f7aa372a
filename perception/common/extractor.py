"""The keypoint-extractor interface every perception plugin implements.

An extractor maps a point set in metres to ``K`` keypoints in metres:

* unbatched: ``(N, 3) -> (K, 3)``;
* batched: ``(B, N, 3) -> (B, K, 3)``.

Inputs may be ``torch.Tensor`` (the output is a float32 tensor on the input's device) or anything numpy
converts to numbers, ``numpy.ndarray`` or nested lists of points (the output is numpy float32). Checked here,
for every plugin: the shape, finite values, at least :attr:`KeypointExtractor.min_points` points per cloud (a
``ValueError`` naming the extractor otherwise); an empty batch ``(0, N, 3)`` gives an empty batch
``(0, K, 3)`` without calling the plugin. Which observation entry an extractor reads is its ``input_key``:
the camera cloud (``"point_cloud"``) for learned extractors, the ground-truth material points for the oracle.
"""

from __future__ import annotations

import abc
from pathlib import Path

import numpy as np
import torch

from perception.common.input_contract import InputContract

Points = np.ndarray | torch.Tensor


class KeypointExtractor(abc.ABC):
    """Base class: validates shapes and values, batches, and dispatches to :meth:`extract_batch`."""

    num_keypoints: int
    input_key: str = "point_cloud"
    untrained: bool = False
    """True for a learned extractor still at its random initial weights (its keypoints mean nothing)."""
    min_points: int = 1
    """The fewest points per cloud the extractor can work with (a plugin with a larger need overrides it)."""
    contract: InputContract | None = None
    """What inputs its weights were trained to read (a learned extractor's checkpoint says); None: any."""

    def __call__(self, points: Points | list) -> Points:
        """Keypoints ``(K, 3)`` of a point set ``(N, 3)``, or ``(B, K, 3)`` of ``(B, N, 3)``; metres."""
        name = type(self).__name__
        as_numpy = not isinstance(points, torch.Tensor)
        if as_numpy:
            try:
                points = np.asarray(points, dtype=np.float32)
            except (TypeError, ValueError) as err:
                raise ValueError(f"{name}: points must be numbers shaped (N, 3) or (B, N, 3), got a "
                                 f"{type(points).__name__} numpy cannot convert: {err}") from None
        cloud = torch.from_numpy(points) if as_numpy else points.float()
        if cloud.ndim not in (2, 3) or cloud.shape[-1] != 3:
            raise ValueError(f"{name}: expected points (N, 3) or (B, N, 3), got {tuple(cloud.shape)}")
        if cloud.shape[-2] == 0:
            raise ValueError(f"{name}: empty point set {tuple(cloud.shape)}")
        if cloud.shape[-2] < self.min_points:
            raise ValueError(f"{name}: a cloud needs at least {self.min_points} points, got {cloud.shape[-2]}")
        if not torch.isfinite(cloud).all():
            raise ValueError(f"{name}: points contain NaN or inf")
        batched = cloud.ndim == 3
        if batched and cloud.shape[0] == 0:  # nothing to extract: an empty batch of keypoints
            empty = cloud.new_zeros((0, self.num_keypoints, 3))
            return empty.numpy() if as_numpy else empty
        keypoints = self.extract_batch(cloud if batched else cloud.unsqueeze(0))
        expected = (cloud.shape[0] if batched else 1, self.num_keypoints, 3)
        if tuple(keypoints.shape) != expected:
            raise RuntimeError(f"{type(self).__name__} returned {tuple(keypoints.shape)}, expected {expected}")
        keypoints = keypoints if batched else keypoints[0]
        return keypoints.detach().cpu().numpy() if as_numpy else keypoints

    @abc.abstractmethod
    def extract_batch(self, cloud: torch.Tensor) -> torch.Tensor:
        """Keypoints ``(B, K, 3)`` from a validated float32 cloud ``(B, N, 3)``, metres."""

    def start_sequence(self, cloud: Points) -> None:
        """Hook: a sequence (an episode, an evaluation sequence) begins with ``cloud (N, 3)`` m. Extractors that
        track keypoints take their reference here; stateless ones need nothing."""
        return None

    def reseed(self, seed: int) -> None:
        """Hook: a trial (an episode) with seed ``seed`` begins. Extractors that draw random numbers of their own
        (the oracle with reading noise) restart them from it, so equal seeds read alike; the others need nothing."""
        return None

    def check_trained_for(self, task_name: str, force: bool = False) -> str:
        """Check that the extractor's training data was of task ``task_name`` (``ValueError`` on a mismatch unless
        ``force``); returns what the check found. Extractors not trained on data pass any task."""
        return f"{type(self).__name__}: not trained on data, nothing to check against {task_name}"

    def save(self, path: str | Path) -> None:
        """Write trained state to ``path``. Extractors without trained state have nothing to save."""
        raise TypeError(f"{type(self).__name__} has no trained state to save")

    @classmethod
    def load(cls, path: str | Path) -> KeypointExtractor:
        """Rebuild an extractor written by :meth:`save`."""
        raise TypeError(f"{cls.__name__} has no trained state to load")
