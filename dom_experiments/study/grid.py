"""The grid of a study: which cells (one experiment each, as ``tools/run.py`` would run it) and which seeds.

A study is the product of its axes, each a config override key with a list of values (``task: [slit_open,
square_grab]``, ``controller: [ppc, gmlc]``, ``filter: [none, kalman]``, ``perception.noise_mm: [0, 2.8]``), in
their order (the first axis varies slowest: the table's row order), with ``overrides`` the same for every cell and
``seeds`` trials per cell (seeds ``seed`` .. ``seed + seeds - 1``). A cell's experiment is
:func:`~dom_experiments.config.compose_experiment` of those overrides: exactly what ``tools/run.py <overrides>
seed=<seed> trials=<seeds>`` runs. The study directory records the grid in ``study.yaml``; a resume with another
grid is refused naming the keys that differ.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from itertools import product
from pathlib import Path
from typing import Any

import yaml

from dom_experiments.config import compose_experiment
from dom_experiments.loop.runner import config_differences
from dom_experiments.storage.files import write_text
from dom_tasks.common.checks import require_integer

STUDY_FILE = "study.yaml"
"""The grid of a study (:meth:`StudySpec.record`), in its directory: what a resume is checked against."""
NAMED_AXES = ("task", "perception", "controller")
"""Axes whose values alone name a cell's directory (others add ``<key>-<value>``)."""


@dataclass(frozen=True)
class Cell:
    """One experiment of a study.

    Attributes:
        name: its run directory's name inside the study directory (values of the axes, ``_``-joined).
        labels: axis key -> value, in the study's axis order.
    """

    name: str
    labels: tuple[tuple[str, str], ...]

    @property
    def overrides(self) -> list[str]:
        """The cell's axis values as Hydra overrides (``key=value``)."""
        return [f"{key}={value}" for key, value in self.labels]

    def label(self, key: str) -> str | None:
        """The cell's value of axis ``key`` (None if the study has no such axis)."""
        return dict(self.labels).get(key)


@dataclass(frozen=True)
class StudySpec:
    """What a study runs (``configs/study/<name>.yaml``).

    Attributes:
        name: the study's name (in its directory's name and the table's title).
        axes: (override key, values) pairs; the grid is their product, the first axis varying slowest.
        seeds: trials per cell (>= 1).
        seed: the first trial's seed (>= 0): trial ``i`` of every cell uses ``seed + i``.
        overrides: Hydra overrides of the experiment config applied to every cell (before the axes').
    """

    name: str
    axes: tuple[tuple[str, tuple[str, ...]], ...]
    seeds: int
    seed: int = 0
    overrides: tuple[str, ...] = ()

    def __post_init__(self):
        if not isinstance(self.name, str) or not re.fullmatch(r"[A-Za-z0-9._-]+", self.name):
            raise ValueError(f"study.name must be letters, digits, '.', '_' or '-', got {self.name!r}")
        for name, minimum in (("seeds", 1), ("seed", 0)):
            value = getattr(self, name)
            require_integer(f"study.{name}", value, minimum)
        if not self.axes:
            raise ValueError("study.axes is empty: give at least one axis, e.g. controller: [ppc]")
        for key, values in self.axes:
            if not values:
                raise ValueError(f"study.axes.{key} has no values")
            if len(set(values)) != len(values):
                raise ValueError(f"study.axes.{key} repeats a value: {list(values)}")
        fixed = {o.partition("=")[0] for o in self.overrides}
        clash = sorted(fixed & {key for key, _ in self.axes} | fixed & {"seed", "trials", "resume"})
        if clash:
            raise ValueError(f"study.overrides sets {clash}: an axis of the study, or what the study sets itself "
                             "(seed, trials: study.seed, study.seeds); drop it from the overrides")

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any]) -> StudySpec:
        """From a resolved ``study`` config node (``name``, ``axes`` mapping of key -> list of scalars,
        ``seeds``, ``seed``, ``overrides`` list); other keys (the execution options) are ignored."""
        axes = []
        for key, values in (cfg.get("axes") or {}).items():
            values = values if isinstance(values, list | tuple) else [values]
            for value in values:
                if value is not None and not isinstance(value, str | int | float | bool):
                    raise ValueError(f"study.axes.{key}: values must be scalars, got {value!r}")
            axes.append((str(key), tuple(_override_value(v) for v in values)))
        return cls(name=cfg["name"], axes=tuple(axes), seeds=cfg["seeds"], seed=cfg.get("seed", 0),
                   overrides=tuple(str(o) for o in cfg.get("overrides") or ()))

    def cells(self) -> list[Cell]:
        """Every cell of the grid, the first axis varying slowest; their names are unique."""
        keys = [key for key, _ in self.axes]
        cells = [Cell(name=_cell_name(keys, values), labels=tuple(zip(keys, values, strict=True)))
                 for values in product(*(values for _, values in self.axes))]
        names = [cell.name for cell in cells]
        if len(set(names)) != len(names):
            raise ValueError(f"study {self.name}: two cells would share a directory name ({names}); "
                             "rename the axis values")
        return cells

    def experiment(self, cell: Cell) -> dict:
        """The resolved experiment config of ``cell``: what ``tools/run.py`` composes for the same overrides
        (``seed``, ``trials`` from the study); Hydra's composition errors name a bad option or key."""
        experiment = compose_experiment([*self.overrides, *cell.overrides, f"seed={self.seed}",
                                         f"trials={self.seeds}"])
        experiment.pop("resume")
        return experiment

    def record(self) -> dict:
        """The grid as plain data: what ``study.yaml`` holds."""
        return {"name": self.name, "axes": {key: list(values) for key, values in self.axes}, "seeds": self.seeds,
                "seed": self.seed, "overrides": list(self.overrides)}


def _override_value(value: Any) -> str:
    """A YAML scalar as it is written on a Hydra command line (``None`` -> ``null``, ``True`` -> ``true``)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    return str(value)


def _cell_name(keys: list[str], values: tuple[str, ...]) -> str:
    parts = [value if key in NAMED_AXES else f"{key}-{value}" for key, value in zip(keys, values, strict=True)]
    return re.sub(r"[^A-Za-z0-9._-]", "-", "_".join(parts))


def read_study(study_dir: Path) -> StudySpec:
    """The grid recorded in a study directory; FileNotFoundError naming it if it holds none."""
    path = study_dir / STUDY_FILE
    if not path.is_file():
        what = "does not exist" if not study_dir.exists() else f"has no {STUDY_FILE}"
        raise FileNotFoundError(f"{study_dir} {what}: it is not a study directory (tools/study.py makes them, "
                                "under runs/studies/)")
    return StudySpec.from_mapping(yaml.safe_load(path.read_text()))


def check_same_study(spec: StudySpec, study_dir: Path) -> None:
    """Check that ``study_dir`` holds the grid ``spec`` (reads only): FileNotFoundError if it is not a study
    directory, ValueError naming each key that differs (recorded -> asked)."""
    recorded = read_study(study_dir).record()
    asked = spec.record()
    differences = config_differences(recorded, asked)
    if differences:
        flat_recorded, flat_asked = _flat(recorded), _flat(asked)
        listed = "; ".join(f"{key}: {flat_recorded.get(key, '(absent)')!r} -> {flat_asked.get(key, '(absent)')!r}"
                           for key in differences)
        raise ValueError(f"resume={study_dir} refused: it holds a different study grid ({study_dir / STUDY_FILE}); "
                         f"differing keys: {listed}. Resume with the same study and overrides, or start a new study.")


def _flat(record: dict) -> dict[str, Any]:
    return {**{k: v for k, v in record.items() if k != "axes"},
            **{f"axes.{key}": values for key, values in record["axes"].items()}}


def record_study(spec: StudySpec, study_dir: Path) -> None:
    """Record ``spec`` in a new study directory (made), or check a resumed one holds the same grid."""
    if (study_dir / STUDY_FILE).exists():
        check_same_study(spec, study_dir)
        return
    study_dir.mkdir(parents=True, exist_ok=True)
    write_text(study_dir / STUDY_FILE, yaml.safe_dump(spec.record(), sort_keys=False))
