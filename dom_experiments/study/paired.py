"""Two methods of a study on the same seeds: paired tests of their successes and of their true errors.

Every cell of a study runs the same seeds (``seed`` .. ``seed + seeds - 1``), so on one task two methods meet the
same targets and calibration motions seed by seed. :func:`paired_comparisons` pairs the trials of each two rows
of a task by seed (a seed counts where both trials ran: neither crashed nor pending) and tests:

* the successes (ground truth) with McNemar's exact test: of the seeds where one method succeeded and the other
  did not (``only_first``, ``only_second``), a two-sided binomial test of an even split (SciPy's ``binomtest``);
  1 where no seed tells them apart;
* the true steady-state errors with the Wilcoxon signed-rank test (SciPy's ``wilcoxon``, two-sided) over the
  seeds where both finished (a FEM-failed trial has no error), beside the median of the differences, cm; NaN where
  fewer than two seeds differ.

Small p says the two methods differ on these seeds; a large one says these seeds cannot tell them apart (with 5
seeds a cell, McNemar's test cannot reach p < 0.05: 5 discordant seeds all one way give p = 0.0625).
"""

from __future__ import annotations

import math
from itertools import combinations
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.stats import binomtest, wilcoxon

from dom_experiments.study.aggregate import TableRow, cell_results, method_label, task_label
from dom_experiments.study.grid import StudySpec

ERROR_KEY = "true_steady_state_error_cm"


class PairedComparison(NamedTuple):
    """Two rows of one task, paired by seed (see the module docstring)."""

    task: str
    first: str
    second: str
    seeds: int
    only_first: int
    only_second: int
    success_p: float
    error_seeds: int
    error_difference_cm: float
    error_p: float


def paired_comparisons(spec: StudySpec, study_dir: Path, rows: list[TableRow]) -> list[PairedComparison]:
    """Every two rows of each task of ``rows`` (:func:`~dom_experiments.study.aggregate.table_rows`' of the study),
    their trials paired by seed."""
    cells = {cell.name: cell for cell in spec.cells()}
    trials = {row.cell: _by_seed(cell_results(spec, study_dir, cells[row.cell])[0]) for row in rows}
    comparisons = []
    for first, second in combinations(rows, 2):
        if first.task != second.task:
            continue
        a, b = trials[first.cell], trials[second.cell]
        seeds = sorted(set(a) & set(b))
        only_first = sum(bool(a[s].get("success")) and not b[s].get("success") for s in seeds)
        only_second = sum(bool(b[s].get("success")) and not a[s].get("success") for s in seeds)
        discordant = only_first + only_second
        success_p = binomtest(only_first, discordant).pvalue if discordant else 1.0
        both = [s for s in seeds if _finite(a[s].get(ERROR_KEY)) and _finite(b[s].get(ERROR_KEY))]
        differences = np.array([a[s][ERROR_KEY] - b[s][ERROR_KEY] for s in both])
        error_p = float(wilcoxon(differences).pvalue) if np.count_nonzero(differences) >= 2 else math.nan
        comparisons.append(PairedComparison(
            task=first.task, first=method_label(first), second=method_label(second), seeds=len(seeds),
            only_first=only_first, only_second=only_second, success_p=float(success_p), error_seeds=len(both),
            error_difference_cm=float(np.median(differences)) if len(both) else math.nan, error_p=error_p))
    return comparisons


def markdown_pairs(comparisons: list[PairedComparison]) -> str:
    """The comparisons as a markdown table (appended to ``table.md``)."""
    lines = ["## Paired by seed", "",
             "| task | first | second | seeds | successes only first / only second | McNemar p | true error, "
             "median first - second (cm) | Wilcoxon p (seeds) |", "|" + " --- |" * 8]
    for c in comparisons:
        error = "-" if math.isnan(c.error_difference_cm) else f"{c.error_difference_cm:+.2f}"
        p = "-" if math.isnan(c.error_p) else f"{c.error_p:.3f}"
        lines.append(f"| {task_label(c.task)} | {c.first} | {c.second} | {c.seeds} | {c.only_first} / "
                     f"{c.only_second} | {c.success_p:.3f} | {error} | {p} ({c.error_seeds}) |")
    lines += ["", "Trials paired by seed where both ran. McNemar: the exact two-sided test of the seeds where only "
              "one method succeeded (ground truth). Wilcoxon: the signed-rank test of the true steady-state "
              "errors where both finished. See dom_experiments/study/paired.py."]
    return "\n".join(lines) + "\n"


def _by_seed(results: list[dict]) -> dict[int, dict]:
    """The trials that ran (not crashed), by seed."""
    return {int(r["seed"]): r for r in results if not r.get("crashed")}


def _finite(value) -> bool:
    return value is not None and math.isfinite(float(value))
