"""The committed learned-perception models by name: ``models/perception/manifest.json``.

A model is one network and training recipe, trained once per task: ``keygrid_fast_fixed_pixels`` is three files,
``keygrid_fast_fixed_pixels_<task>.pt``. The manifest says of each model its family (plugin), encoder size, the
inputs it reads (:class:`~perception.common.input_contract.InputContract` less the task), the perception config
whose network it fits, how it was trained, and per task its file and its held-out metrics where they were measured.
``perception.model=<name>`` in an experiment selects the file of the task being run (:func:`model_file`).

The manifest's format (JSON)::

    {"format": "dom.perception_models.v1",
     "models": {"<name>": {"family": "keygrid", "size": "fast",
                           "input": {"sampling": "farthest_point", "points": 2048, "resamples": 1},
                           "config": "perception=keygrid perception_sizes@perception=fast",
                           "trained": "<command or description>",
                           "tasks": {"<task>": {"file": "<name>_<task>.pt",
                                                "held_out": {"data": "data/<task>/eval.npz", "drift_mm": 7.88, ...}}}}}}

``held_out`` (optional) holds ``data`` (the held-out set, a path as docs/perception.md gives it) and any of
:data:`METRICS`: drift and jitter in mm (jitter per frame), PCK at 5/10/20 mm and coverage as fractions in [0, 1].
Every file and value is checked on loading (``ValueError`` naming the manifest, the model and the key).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from dom_tasks.common.checks import is_finite, require
from perception.common.input_contract import READ_FIELDS, SIZES, InputContract

MODELS_DIR = Path(__file__).resolve().parents[2] / "models" / "perception"
"""Where the committed models and their manifest live."""
MANIFEST = MODELS_DIR / "manifest.json"
MANIFEST_FORMAT = "dom.perception_models.v1"
METRICS = ("drift_mm", "pck_5mm", "pck_10mm", "pck_20mm", "jitter_mm", "roughness_mm", "coverage")
"""The held-out metrics a manifest entry may give (``tools/eval_perception.py``'s, in mm or fractions)."""
MODEL_KEYS = ("family", "size", "input", "config", "trained", "tasks")


@dataclass(frozen=True)
class ModelFile:
    """One task's file of a model.

    Attributes:
        task: the ``configs/task`` option it was trained for; path: the file (beside the manifest).
        held_out: its held-out metrics (:data:`METRICS`, with ``data``, the set they were measured on); empty if
            none were measured.
    """

    task: str
    path: Path
    held_out: Mapping[str, Any]


@dataclass(frozen=True)
class ModelEntry:
    """A model of the manifest: one network and training recipe, a file per task.

    Attributes:
        name: the model's name (``perception.model=<name>``).
        family, size: its plugin and encoder size (:data:`~perception.common.input_contract.SIZES`).
        sampling, points, resamples: the inputs it reads (:class:`~perception.common.input_contract.InputContract`).
        config: the experiment overrides that build the network it fits (its family and size: ``perception=keygrid
            perception_sizes@perception=fast``; add ``perception.model=<name>`` for its weights).
        trained: how it was trained (a command, or a short description).
        files: its file of each task, by task name.
    """

    name: str
    family: str
    size: str
    sampling: str
    points: int
    resamples: int
    config: str
    trained: str
    files: Mapping[str, ModelFile]

    def contract(self, task: str) -> InputContract:
        """The input contract its file of ``task`` records."""
        return InputContract(family=self.family, task=task, sampling=self.sampling, points=self.points,
                             resamples=self.resamples, size=self.size)


@cache
def load_manifest(path: Path = MANIFEST) -> dict[str, ModelEntry]:
    """The models of the manifest at ``path``, by name (read once per process)."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"{path}: cannot read the perception models' manifest: {err}") from None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT or not isinstance(data.get("models"), dict):
        raise ValueError(f"{path}: not a perception models' manifest (expected {{\"format\": \"{MANIFEST_FORMAT}\", "
                         "\"models\": {...}}})")
    return {name: _entry(path, name, entry) for name, entry in data["models"].items()}


def model_file(name: str, task: str, path: Path = MANIFEST) -> Path:
    """The file of model ``name`` for ``task``; ``ValueError`` naming the models, or the tasks, there are."""
    models = load_manifest(path)
    if name not in models:
        raise ValueError(f"perception.model={name} is not in {path}; its models: {', '.join(sorted(models))}")
    files = models[name].files
    if task not in files:
        raise ValueError(f"perception.model={name} has no file for task {task} in {path}; it has: "
                         f"{', '.join(sorted(files))}")
    return files[task].path


def _entry(path: Path, name: str, entry: Any) -> ModelEntry:
    where = f"{path}: model {name}"
    if not isinstance(entry, dict) or sorted(entry) != sorted(MODEL_KEYS):
        found = sorted(entry) if isinstance(entry, dict) else type(entry).__name__
        raise ValueError(f"{where}: must have exactly the keys {list(MODEL_KEYS)}, has {found}")
    inputs = entry["input"]
    if not isinstance(inputs, dict) or sorted(inputs) != sorted(READ_FIELDS):
        raise ValueError(f"{where}: input must have exactly the keys {list(READ_FIELDS)}, got {inputs!r}")
    if entry["size"] not in SIZES:  # InputContract allows None; a manifest entry says
        raise ValueError(f"{where}: size must be one of {SIZES}, got {entry['size']!r}")
    for key in ("config", "trained"):
        if not (isinstance(entry[key], str) and entry[key]):
            raise ValueError(f"{where}: {key} must be a non-empty string, got {entry[key]!r}")
    if not isinstance(entry["tasks"], dict) or not entry["tasks"]:
        raise ValueError(f"{where}: tasks must map task names to their files, got {entry['tasks']!r}")
    files = {task: _file(f"{where}, task {task}", Path(path).parent, task, spec)
             for task, spec in entry["tasks"].items()}
    model = ModelEntry(name=name, family=entry["family"], size=entry["size"], config=entry["config"],
                       trained=entry["trained"], files=files, **inputs)
    for task in files:
        try:
            model.contract(task)
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None
    return model


def _file(where: str, folder: Path, task: str, spec: Any) -> ModelFile:
    if not isinstance(spec, dict) or "file" not in spec or set(spec) - {"file", "held_out"}:
        raise ValueError(f"{where}: must be {{\"file\": ..., \"held_out\": {{...}}}} (held_out optional), got {spec!r}")
    file = spec["file"]
    if not isinstance(file, str) or Path(file).name != file or not file.endswith(".pt"):
        raise ValueError(f"{where}: file must be the name of a .pt file beside the manifest, got {file!r}")
    held_out = spec.get("held_out", {})
    if not isinstance(held_out, dict) or set(held_out) - {"data", *METRICS} or (held_out and "data" not in held_out):
        raise ValueError(f"{where}: held_out must give data (the held-out set) and any of {list(METRICS)}, got "
                         f"{held_out!r}")
    for metric in set(held_out) - {"data"}:
        value = held_out[metric]
        fraction = metric.startswith("pck") or metric == "coverage"
        require(f"held_out {metric}", value, is_finite(value) and value >= 0 and not (fraction and value > 1),
                f"a number {'in [0, 1]' if fraction else '>= 0'}", where)
    return ModelFile(task=task, path=folder / file, held_out=held_out)
