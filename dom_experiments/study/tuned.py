"""What a tuning study chose, as an evaluation study uses it (``study.tuned=<tuning study dir>``).

An evaluation study with an axis ``method: [ppc, gmlc, gdoom]`` and ``study.tuned`` runs, in each cell, the
configuration the tuning study chose for the cell's task and method: the overrides of its ``tuning.json``
(:mod:`~dom_experiments.study.tuning_record` writes it). The choices are copied into the evaluation study's own
``study.yaml``, so that its resume runs what it started with (and a tuning record changed since is refused as a
differing grid). A method or task the record lacks, or a choice made with trials still pending, is refused naming
it; so are evaluation seeds that overlap the tuning's.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dom_tasks.common.checks import require, require_integer

TUNING_FILE = "tuning.json"
"""A tuning study's record of its choice, in its directory."""


@dataclass(frozen=True)
class Choice:
    """The configuration chosen for one task and method.

    Attributes:
        task: the task config; ``method``: the method's name in ``study.tune.methods``.
        index: the chosen configuration's place in the method's list; ``overrides``: its overrides.
        pending: trials of the method's configurations on the task still to run when the choice was made (a
            choice is used only at 0).
    """

    task: str
    method: str
    index: int
    overrides: tuple[str, ...]
    pending: int = 0


@dataclass(frozen=True)
class TunedChoices:
    """A tuning study's choices.

    Attributes:
        source: the tuning study's directory (as given).
        seed, seeds: its seeds (``seed`` .. ``seed + seeds - 1``), which an evaluation may not use.
        choices: one per task and method.
    """

    source: str
    seed: int
    seeds: int
    choices: tuple[Choice, ...]

    def __post_init__(self):
        require_integer("study.tuned.seed", self.seed, 0)
        require_integer("study.tuned.seeds", self.seeds, 1)
        pairs = [(c.task, c.method) for c in self.choices]
        require("study.tuned.choices", pairs, len(set(pairs)) == len(pairs), "one choice per task and method")

    @classmethod
    def read(cls, study_dir: Path) -> TunedChoices:
        """The choices recorded in a tuning study's directory (its :data:`TUNING_FILE`); FileNotFoundError naming
        the file if it has none."""
        path = Path(study_dir) / TUNING_FILE
        if not path.is_file():
            raise FileNotFoundError(f"study.tuned={study_dir}: no {TUNING_FILE} there (a tuning study writes it with "
                                    "its table; `python tools/study.py aggregate=<its dir>` writes it again)")
        record = json.loads(path.read_text())
        try:
            study = record["study"]
            return cls(source=str(study_dir), seed=study["seed"], seeds=study["seeds"], choices=tuple(
                Choice(task=r["task"], method=r["method"], index=r["chosen"], overrides=tuple(r["overrides"]),
                       pending=sum(c["pending"] for c in r["configurations"])) for r in record["records"]))
        except (KeyError, TypeError) as err:
            raise ValueError(f"study.tuned={study_dir}: {path} is not a tuning record (no {err} where "
                             "tools/study.py writes one)") from None

    @classmethod
    def from_value(cls, value: str | Mapping[str, Any] | None) -> TunedChoices | None:
        """``study.tuned`` as configured: None; a tuning study's directory (read); or the choices as
        :meth:`record` wrote them (an evaluation study's ``study.yaml``)."""
        if value is None:
            return None
        if isinstance(value, str | Path):
            return cls.read(Path(value))
        require("study.tuned", value, isinstance(value, Mapping), "a tuning study's directory")
        return cls(source=value["source"], seed=value["seed"], seeds=value["seeds"], choices=tuple(
            Choice(task=c["task"], method=c["method"], index=c["index"], overrides=tuple(c["overrides"]),
                   pending=c.get("pending", 0)) for c in value["choices"]))

    def overrides(self, task: str, method: str) -> tuple[str, ...]:
        """The chosen overrides of ``method`` on ``task``; ValueError naming what is missing or unfinished."""
        for choice in self.choices:
            if (choice.task, choice.method) == (task, method):
                if choice.pending:
                    raise ValueError(f"study.tuned={self.source}: the choice for task {task!r} and method "
                                     f"{method!r} was made with {choice.pending} trials pending; resume the "
                                     "tuning study first")
                return choice.overrides
        held = sorted({(c.task, c.method) for c in self.choices})
        raise ValueError(f"study.tuned={self.source} has no choice for task {task!r} and method {method!r}; it "
                         f"holds (task, method): {held}")

    def record(self) -> dict:
        """As plain data (in the evaluation study's ``study.yaml``)."""
        return {"source": self.source, "seed": self.seed, "seeds": self.seeds,
                "choices": [{"task": c.task, "method": c.method, "index": c.index, "overrides": list(c.overrides),
                             "pending": c.pending} for c in self.choices]}
