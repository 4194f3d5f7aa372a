"""The grid of a study: which cells (one experiment each, as ``tools/run.py`` would run it) and which seeds.

A study is the product of its axes, each a config override key with a list of values (``task: [slit_open,
square_grab]``, ``controller: [ppc, gmlc]``, ``filter: [none, kalman]``, ``perception.noise_mm: [0, 2.8]``), in
their order (the first axis varies slowest: the table's row order), with ``overrides`` the same for every cell and
``seeds`` trials per cell (seeds ``seed`` .. ``seed + seeds - 1``). A cell's experiment is
:func:`~dom_experiments.config.compose_experiment` of those overrides: exactly what ``tools/run.py <overrides>
seed=<seed> trials=<seeds>`` runs. The study directory records the grid in ``study.yaml``; a resume with another
grid is refused naming the keys that differ.

Two kinds of study add a ``method`` axis whose values stand for lists of overrides: a tuning study
(``study.tune``, :mod:`~dom_experiments.study.tuning`) appends one value per configuration of each method after
its ``task`` axis (cells ``slit_open_ppc-c3``), and an evaluation study (``study.tuned``,
:mod:`~dom_experiments.study.tuned`) declares ``method: [ppc, gmlc]``, each value the configuration the tuning
chose for the cell's task.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, replace
from itertools import product
from pathlib import Path
from typing import Any

import yaml

from dom_experiments.config import compose_experiment
from dom_experiments.loop.runner import config_differences, flat_config
from dom_experiments.storage.files import write_text
from dom_experiments.study.tuned import TunedChoices
from dom_experiments.study.tuning import METHOD_AXIS, TuneSpec
from dom_tasks.common.checks import require, require_integer

STUDY_FILE = "study.yaml"
"""The grid of a study (:meth:`StudySpec.record`), in its directory: what a resume is checked against."""
NAMED_AXES = ("task", "perception", "controller", METHOD_AXIS)
"""Axes whose values alone name a cell's directory (others add ``<key>-<value>``)."""


@dataclass(frozen=True)
class Cell:
    """One experiment of a study.

    Attributes:
        name: its run directory's name inside the study directory (values of the axes, ``_``-joined).
        labels: axis key -> value, in the study's axis order.
        method_overrides: what its ``method`` label stands for (a tuning configuration, or the configuration
            chosen for a tuned method on the cell's task); empty where the study has no such axis.
    """

    name: str
    labels: tuple[tuple[str, str], ...]
    method_overrides: tuple[str, ...] = ()

    @property
    def overrides(self) -> list[str]:
        """The cell's axis values as Hydra overrides (``key=value``; the ``method`` label's own overrides in its
        place)."""
        return [override for key, value in self.labels
                for override in (self.method_overrides if key == METHOD_AXIS else (f"{key}={value}",))]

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
        tune: a tuning study's search space and rule (its only axis is then ``task``; the ``method`` axis of
            every configuration is appended), else None.
        tuned: an evaluation study's tuned methods (its ``method`` axis' values, resolved per task), else None:
            ``study.tuned=<tuning study dir>`` reads them from its ``tuning.json``.
    """

    name: str
    axes: tuple[tuple[str, tuple[str, ...]], ...]
    seeds: int
    seed: int = 0
    overrides: tuple[str, ...] = ()
    tune: TuneSpec | None = None
    tuned: TunedChoices | None = None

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
        self._check_methods(fixed)

    def _check_methods(self, fixed: set[str]) -> None:
        """The ``method`` axis: declared by ``tuned`` alone (each value chosen for each task), made by ``tune``
        alone; neither without a task."""
        keys = [key for key, _ in self.axes]
        if self.tune is not None and self.tuned is not None:
            raise ValueError("study.tune and study.tuned are both set: a study tunes (study.tune) or evaluates a "
                             "tuning's choice (study.tuned), not both")
        if (METHOD_AXIS in keys) != (self.tuned is not None):
            raise ValueError(f"study.axes.{METHOD_AXIS} must be given with study.tuned=<tuning study dir>, and only "
                             "then: its values are tuned methods (a tuning study, study.tune, makes the axis itself); "
                             f"got study.axes.{METHOD_AXIS}={dict(self.axes).get(METHOD_AXIS)}, study.tuned="
                             f"{None if self.tuned is None else self.tuned.source}")
        if self.tune is not None:
            require("study.axes (of a tuning study)", keys, keys == ["task"], "task alone (the choice is per "
                    "task): put other settings in study.overrides")
            set_by_methods = {o.partition("=")[0] for c in self.tune.candidates() for o in c.overrides}
            clash = sorted(set_by_methods & (fixed | {"task", "seed", "trials", "resume"}))
            require("study.tune.methods", clash, not clash, "overrides of keys the study's overrides, its task "
                    "axis or the study itself (seed, trials) do not set")
        if self.tuned is not None:
            tasks = dict(self.axes).get("task") or (self._fixed("task"),)
            require("study.axes.task (or a task= override)", None, tasks != (None,),
                    "given: the tuned choice is per task")
            for task in tasks:  # refused at the door, naming what the record lacks
                for method in dict(self.axes)[METHOD_AXIS]:
                    self.tuned.overrides(task, method)
            last = self.seed + self.seeds - 1
            tuned_last = self.tuned.seed + self.tuned.seeds - 1
            require("study.seed, study.seeds", f"seeds {self.seed}-{last}", last < self.tuned.seed or
                    self.seed > tuned_last, f"seeds the tuning did not use (it ran {self.tuned.seed}-{tuned_last}: "
                    f"{self.tuned.source})")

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
        tune = cfg.get("tune")
        return cls(name=cfg["name"], axes=tuple(axes), seeds=cfg["seeds"], seed=cfg.get("seed", 0),
                   overrides=tuple(str(o) for o in cfg.get("overrides") or ()),
                   tune=None if tune is None else TuneSpec.from_mapping(tune),
                   tuned=TunedChoices.from_value(cfg.get("tuned")))

    def cells(self) -> list[Cell]:
        """Every cell of the grid, the first axis varying slowest; their names are unique. A tuned method's
        cell holds its choice for the cell's task (ValueError naming the task and method the record lacks)."""
        axes = list(self.axes)
        if self.tune is not None:
            candidates = {c.label: c.overrides for c in self.tune.candidates()}
            axes.append((METHOD_AXIS, tuple(candidates)))
        keys = [key for key, _ in axes]
        cells = []
        for values in product(*(values for _, values in axes)):
            cell = Cell(name=_cell_name(keys, values), labels=tuple(zip(keys, values, strict=True)))
            method = cell.label(METHOD_AXIS)
            if self.tune is not None:
                cell = replace(cell, method_overrides=candidates[method])
            elif self.tuned is not None:
                cell = replace(cell, method_overrides=self.tuned.overrides(self.value(cell, "task"), method))
            cells.append(cell)
        names = [cell.name for cell in cells]
        if len(set(names)) != len(names):
            raise ValueError(f"study {self.name}: two cells would share a directory name ({names}); "
                             "rename the axis values")
        return cells

    def value(self, cell: Cell, key: str) -> str | None:
        """``cell``'s value of axis ``key``, else the study's override of ``key`` (``task=...``), else None."""
        label = cell.label(key)
        return label if label is not None else self._fixed(key)

    def _fixed(self, key: str) -> str | None:
        """The study's override of ``key`` (``task=...``), else None."""
        return next((value for name, _, value in (o.partition("=") for o in self.overrides) if name == key), None)

    def experiment(self, cell: Cell) -> dict:
        """The resolved experiment config of ``cell``: what ``tools/run.py`` composes for the same overrides
        (``seed``, ``trials`` from the study); Hydra's composition errors name a bad option or key."""
        experiment = compose_experiment([*self.overrides, *cell.overrides, f"seed={self.seed}",
                                         f"trials={self.seeds}"])
        experiment.pop("resume")
        return experiment

    def record(self) -> dict:
        """The grid as plain data: what ``study.yaml`` holds."""
        record = {"name": self.name, "axes": {key: list(values) for key, values in self.axes}, "seeds": self.seeds,
                  "seed": self.seed, "overrides": list(self.overrides)}
        if self.tune is not None:
            record["tune"] = self.tune.record()
        if self.tuned is not None:
            record["tuned"] = self.tuned.record()
        return record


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
        flat_recorded, flat_asked = flat_config(recorded), flat_config(asked)
        listed = "; ".join(f"{key}: {flat_recorded.get(key, '(absent)')!r} -> {flat_asked.get(key, '(absent)')!r}"
                           for key in differences)
        raise ValueError(f"resume={study_dir} refused: it holds a different study grid ({study_dir / STUDY_FILE}); "
                         f"differing keys: {listed}. Resume with the same study and overrides, or start a new study.")


def record_study(spec: StudySpec, study_dir: Path) -> None:
    """Record ``spec`` in a new study directory (made), or check a resumed one holds the same grid."""
    if (study_dir / STUDY_FILE).exists():
        check_same_study(spec, study_dir)
        return
    study_dir.mkdir(parents=True, exist_ok=True)
    write_text(study_dir / STUDY_FILE, yaml.safe_dump(spec.record(), sort_keys=False))
