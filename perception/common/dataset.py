"""The perception dataset file: point clouds with the ground-truth material points they were made from.

A dataset is two files side by side:

* ``<name>.npz`` with ``clouds (S, N, 3)`` float32 (camera point clouds, metres), ``material_points (S, P, 3)``
  float32 (positions of P fixed material points of the same frames, metres, for metrics only) and, for
  evaluation sets, ``sequence (S,)`` int64 (the sequence each frame belongs to; a sequence's frames are
  consecutive and in time order) and ``rest_material_points (P, 3)`` float32 (the material points' rest
  positions, metres) and, optionally, ``subsets (S, K, N, 3)`` float32 (``K`` more farthest-point subsets of the
  camera cloud each frame's ``clouds`` entry was sampled from, metres: a sampling-consistency loss asks a network
  to give the same keypoints for every subset of one frame);
* ``<name>.json``: the config that generated it (task, seeds, motion parameters, ...).

:func:`file_hash` (SHA-256 of the ``.npz``) names the data a model was trained on.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dom_tasks.common.atomic_files import write_atomically
from dom_tasks.common.npz import read_arrays


@dataclass
class CloudDataset:
    """Clouds and material points of ``S`` frames (see the module docstring for shapes and units)."""

    clouds: np.ndarray
    material_points: np.ndarray
    config: dict[str, Any] = field(default_factory=dict)
    sequence: np.ndarray | None = None
    rest_material_points: np.ndarray | None = None
    subsets: np.ndarray | None = None

    def __post_init__(self):
        self.clouds = np.asarray(self.clouds, dtype=np.float32)
        self.material_points = np.asarray(self.material_points, dtype=np.float32)
        if self.clouds.ndim != 3 or self.clouds.shape[-1] != 3:
            raise ValueError(f"clouds must be (S, N, 3), got {self.clouds.shape}")
        if self.material_points.ndim != 3 or self.material_points.shape[::2] != (len(self.clouds), 3):
            raise ValueError(f"material_points must be ({len(self.clouds)}, P, 3), got {self.material_points.shape}")
        if not (np.isfinite(self.clouds).all() and np.isfinite(self.material_points).all()):
            raise ValueError("dataset contains NaN or inf")
        if self.sequence is not None:
            self.sequence = np.asarray(self.sequence, dtype=np.int64)
            if self.sequence.shape != (len(self.clouds),):
                raise ValueError(f"sequence must be ({len(self.clouds)},), got {self.sequence.shape}")
            if len(np.unique(self.sequence)) != 1 + np.count_nonzero(np.diff(self.sequence)):
                raise ValueError("each sequence's frames must be consecutive")
        if self.rest_material_points is not None:
            self.rest_material_points = np.asarray(self.rest_material_points, dtype=np.float32)
            if self.rest_material_points.shape != self.material_points.shape[1:]:
                raise ValueError(f"rest_material_points must be {self.material_points.shape[1:]}, "
                                 f"got {self.rest_material_points.shape}")
        if self.subsets is not None:
            self.subsets = np.asarray(self.subsets, dtype=np.float32)
            frames, points = self.clouds.shape[:2]
            if self.subsets.ndim != 4 or self.subsets.shape[::2] != (frames, points) or self.subsets.shape[-1] != 3 \
                    or self.subsets.shape[1] == 0:
                raise ValueError(f"subsets must be ({frames}, K, {points}, 3) with K >= 1, got {self.subsets.shape}")
            if not np.isfinite(self.subsets).all():
                raise ValueError("dataset subsets contain NaN or inf")

    def save(self, path: str | Path) -> Path:
        """Write ``<path>.npz`` and ``<path>.json``; returns the ``.npz`` path."""
        path = Path(path).with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {"clouds": self.clouds, "material_points": self.material_points}
        if self.sequence is not None:
            arrays["sequence"] = self.sequence
        if self.rest_material_points is not None:
            arrays["rest_material_points"] = self.rest_material_points
        if self.subsets is not None:
            arrays["subsets"] = self.subsets
        write_atomically(path, lambda file: np.savez(file, **arrays))
        config = json.dumps(self.config, indent=2, sort_keys=True).encode()
        write_atomically(path.with_suffix(".json"), lambda file: file.write(config))
        return path

    @classmethod
    def load(cls, path: str | Path) -> CloudDataset:
        """Read a dataset written by :meth:`save` (the ``.json`` may be missing: empty config); ``ValueError`` naming
        the file if it does not load as plain arrays (``allow_pickle=False``) or lacks clouds or material_points."""
        path = Path(path).with_suffix(".npz")
        arrays = read_arrays(path, ("clouds", "material_points"), "a dataset written by CloudDataset.save")
        meta = path.with_suffix(".json")
        config = json.loads(meta.read_text()) if meta.exists() else {}
        return cls(config=config, **arrays)

    def sequences(self) -> list[slice]:
        """The frames of each sequence, in order, as slices; raises ``ValueError`` without ``sequence``."""
        if self.sequence is None:
            raise ValueError("dataset has no 'sequence' labels: not an evaluation set")
        starts = np.flatnonzero(np.diff(self.sequence, prepend=self.sequence[0] - 1))
        ends = np.append(starts[1:], len(self.sequence))
        return [slice(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]

    def episodes(self) -> np.ndarray:
        """Each frame's episode ``(S,)`` int64 (an episode's frames consecutive, in time order): ``sequence`` when
        labelled, else from the collection's layout (``tools/collect.py``: ``S = episodes x steps``, episode after
        episode, ``steps`` in the config's ``generating_config.set``); raises ``ValueError`` when neither is
        known."""
        if self.sequence is not None:
            return self.sequence
        steps = self.config.get("generating_config", {}).get("set", {}).get("steps")
        if not steps or len(self.clouds) % steps:
            raise ValueError(f"the dataset has no 'sequence' labels and no collection layout that divides its "
                             f"{len(self.clouds)} frames into episodes (generating_config.set.steps = {steps})")
        return np.repeat(np.arange(len(self.clouds) // steps), steps)


def file_hash(path: str | Path) -> str:
    """SHA-256 (hex) of a dataset's ``.npz`` file."""
    digest = hashlib.sha256()
    with Path(path).with_suffix(".npz").open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
