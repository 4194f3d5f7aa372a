"""A tuning study's choice, per task and method, written beside its table: ``tuning.json`` and ``tuning.md``.

Each configuration's numbers are its table row's (:func:`~dom_experiments.study.aggregate.table_rows`: the cell's
ground-truth successes and mean true steady-state error over its trials); :func:`~dom_experiments.study.tuning.
choose` applies the study's declared rule to each method's configurations on each task. ``tuning.json`` holds the
study's grid (``study``), the rule, and one record per task and method (``records``): ``task``, ``method``,
``chosen`` (the configuration's index), ``overrides`` (the chosen configuration's), ``pending`` (trials not yet run;
an evaluation uses a choice only at 0) and ``configurations``: each one's ``index``, ``cell``, ``overrides``,
``trials``, ``ran``, ``pending``, ``crashed``, ``successes`` and ``true_error_cm`` (null where none finished).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from dom_experiments.storage.files import write_json, write_text
from dom_experiments.study.aggregate import TableRow, json_safe, task_label
from dom_experiments.study.grid import StudySpec
from dom_experiments.study.tuned import TUNING_FILE
from dom_experiments.study.tuning import METHOD_AXIS, Evaluated, choose

TUNING_TABLE = "tuning.md"
"""The readable table of a tuning study's choice, in its directory."""


@dataclass(frozen=True)
class TuningRecord:
    """One method's configurations on one task and the one the rule chose.

    Attributes:
        task: the task config; ``method``: the method's name in ``study.tune.methods``.
        evaluated: every configuration's results, in the method's order.
        chosen: the chosen configuration's index (into ``evaluated``, and the method's list).
    """

    task: str
    method: str
    evaluated: tuple[Evaluated, ...]
    chosen: int

    @property
    def overrides(self) -> tuple[str, ...]:
        """The chosen configuration's overrides."""
        return self.evaluated[self.chosen].candidate.overrides

    @property
    def pending(self) -> int:
        """Trials of the method's configurations on the task not run yet."""
        return sum(e.pending for e in self.evaluated)


def tuning_records(spec: StudySpec, rows: list[TableRow]) -> list[TuningRecord]:
    """Per task and method (tasks in the grid's order, methods in ``study.tune``'s), the rule's choice among the
    configurations' rows (``rows``: :func:`~dom_experiments.study.aggregate.table_rows` of the tuning study)."""
    candidates = {c.label: c for c in spec.tune.candidates()}
    groups: dict[tuple[str, str], list[Evaluated]] = {}
    for cell, row in zip(spec.cells(), rows, strict=True):
        candidate = candidates[cell.label(METHOD_AXIS)]
        groups.setdefault((row.task, candidate.method), []).append(Evaluated(
            candidate=candidate, cell=row.cell, trials=row.trials, ran=row.ran, pending=row.pending,
            crashed=row.crashed, successes=row.successes,
            true_error_cm=row.true_error_cm.mean if row.true_error_cm.n else math.nan))
    return [TuningRecord(task=task, method=method, evaluated=tuple(evaluated),
                         chosen=choose(evaluated, spec.tune.rule)) for (task, method), evaluated in groups.items()]


def tuning_json(spec: StudySpec, records: list[TuningRecord]) -> dict:
    """What ``tuning.json`` holds (the module docstring), as plain data (NaN as None)."""
    return json_safe({
        "study": spec.record(), "rule": spec.tune.rule, "configurations": spec.tune.configurations,
        "records": [{"task": r.task, "method": r.method, "chosen": r.chosen, "overrides": list(r.overrides),
                     "pending": r.pending, "configurations": [
                         {"index": e.candidate.index, "cell": e.cell, "overrides": list(e.candidate.overrides),
                          "trials": e.trials, "ran": e.ran, "pending": e.pending, "crashed": e.crashed,
                          "successes": e.successes, "true_error_cm": e.true_error_cm} for e in r.evaluated]}
                    for r in records]})


def markdown_tuning(spec: StudySpec, records: list[TuningRecord]) -> str:
    """A table per task: every method's configurations, their success and mean true error, the chosen ones marked
    **chosen**."""
    tune = spec.tune
    lines = [f"Tuning study {spec.name}: {len(tune.methods)} methods x {tune.configurations} configurations, seeds "
             f"{spec.seed}-{spec.seed + spec.seeds - 1}; overrides: {' '.join(spec.overrides) or 'none'}; rule: "
             f"{tune.rule} (the most ground-truth successes of the seeds, then the lowest mean true error; ties: "
             "the first listed)."]
    task = None
    for record in records:
        if record.task != task:
            task = record.task
            lines += ["", f"## {task_label(task)}", "", "| method | configuration | overrides | success | "
                      "true error (cm) | crashed | pending | chosen |", "|" + " --- |" * 8]
        for i, e in enumerate(record.evaluated):
            error = "-" if math.isnan(e.true_error_cm) else f"{e.true_error_cm:.2f}"
            mark = "**chosen**" if i == record.chosen else ""
            lines.append(f"| {record.method} | {e.candidate.label} | `{' '.join(e.candidate.overrides)}` | "
                         f"{e.successes}/{e.trials} | {error} | {e.crashed} | {e.pending} | {mark} |")
    if any(r.pending for r in records):
        lines += ["", "Trials are pending: a choice made before they ran is not used by an evaluation study."]
    return "\n".join(lines) + "\n"


def write_tuning(spec: StudySpec, study_dir: Path, rows: list[TableRow]) -> list[Path]:
    """Write ``tuning.json`` and ``tuning.md`` of a tuning study (``spec.tune`` set) into ``study_dir`` from its
    table rows; returns the two paths."""
    records = tuning_records(spec, rows)
    paths = [study_dir / TUNING_FILE, study_dir / TUNING_TABLE]
    write_json(paths[0], tuning_json(spec, records))
    write_text(paths[1], markdown_tuning(spec, records))
    return paths
