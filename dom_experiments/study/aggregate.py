"""A study's results as the paper's Table III: one row per task and method, from the cells' own files.

Each cell's numbers are :func:`~dom_experiments.loop.metrics.summarize` over its trials' ``metrics.json`` (crashed
trials, those with an ``error.txt`` only, counted apart): the same numbers as the cell's ``summary.json``. Works
on a study still running or interrupted (trials not yet run are counted as ``pending``). Writes ``table.md``,
``table.csv``, ``table.json`` (and the figure, :mod:`dom_experiments.study.figure`) into the study directory.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import yaml
from scipy.stats import binomtest

from dom_experiments.loop.metrics import read_metrics, summarize
from dom_experiments.loop.runner import EXPERIMENT_FILE, crashed_result, trial_dir
from dom_experiments.storage.files import write_json, write_text
from dom_experiments.study.grid import Cell, StudySpec, read_study
from dom_experiments.study.paper import METHOD_NAMES, PAPER_TRIALS, PaperResult, paper_result
from dom_experiments.study.tuning import METHOD_AXIS

TASK_LETTERS = {"slit_open": "A", "square_grab": "B", "letter_shape": "C"}
"""dom's task configs -> the paper's task letters."""


@dataclass(frozen=True)
class Stat:
    """A mean and std over ``n`` trials (NaN when ``n`` is 0), in the unit of its field."""

    mean: float
    std: float
    n: int


@dataclass(frozen=True)
class TableRow:
    """One task and method of a study (one cell).

    Attributes:
        cell: the cell's directory name; ``task``: its task config; ``method``: what the study chose for it (its
            experiment preset, else its controller option), plus the values of the study's other axes
            (perception, filter, ...) where the grid has more than one; ``controller``: the controller plugin it
            ran (``controller.name``), which the paper's row is matched by.
        trials: trials in the cell; ``ran``: of them, finished or failed (not crashed, not pending);
        pending: not run yet; ``crashed``: crashed (error.txt); ``fem_failed``: ended by a failed FEM solve.
        error_cm, true_error_cm: steady-state error of the perceived features and of the ground truth, cm.
        convergence_s: convergence time, s (over the trials that converged: its ``n``).
        successes, perceived_successes: trials that succeeded by the ground truth / by the paper's protocol (of
            ``ran``; a failed trial is no success); ``success_interval``: the 95 % Wilson score interval of the
            ground-truth success rate (:func:`success_interval`; NaN, NaN where none ran).
        violations: bound violations per trial (mean, std).
        calibration_jacobian_error, jacobian_error: the controller's Jacobian estimate against the FEM's exact
            one, ``|J_hat - J|_F / |J|_F``: at the trial's first step (the calibrated estimate, eq. 16) and the
            trial's median (over the trials whose controller held an estimate: their ``n``;
            :mod:`dom_experiments.loop.jacobian_score`).
        paper: Table III's real-robot result for the task and controller, if the paper has one.
    """

    cell: str
    task: str
    method: str
    controller: str
    trials: int
    ran: int
    pending: int
    crashed: int
    fem_failed: int
    error_cm: Stat
    true_error_cm: Stat
    convergence_s: Stat
    successes: int
    perceived_successes: int
    success_interval: tuple[float, float]
    violations: Stat
    calibration_jacobian_error: Stat
    jacobian_error: Stat
    paper: PaperResult | None


def cell_results(spec: StudySpec, study_dir: Path, cell: Cell) -> tuple[list[dict], int]:
    """A cell's trial results in seed order (metrics.json, or :func:`crashed_result` for an error.txt alone)
    and how many of its trials have neither (pending). A metrics.json that does not load raises ``ValueError``
    naming it (a resume of the study sets it aside and runs the trial again)."""
    results, pending = [], 0
    for index in range(spec.seeds):
        trial = trial_dir(study_dir / cell.name, index, spec.seed + index)
        if (trial / "metrics.json").exists():
            results.append(read_metrics(trial / "metrics.json"))
        elif (trial / "error.txt").exists():
            results.append(crashed_result(spec.seed + index))
        else:
            pending += 1
    return results, pending


def table_rows(spec: StudySpec, study_dir: Path) -> list[TableRow]:
    """One :class:`TableRow` per cell, in the grid's order."""
    varied = [key for key, values in spec.axes if key not in METHOD_KEYS and len(values) > 1]
    rows = []
    for cell in spec.cells():
        results, pending = cell_results(spec, study_dir, cell)
        ran = [r for r in results if not r.get("crashed")]
        summary = summarize(ran)
        task = spec.value(cell, "task")
        chosen = next(filter(None, (spec.value(cell, key) for key in METHOD_KEYS[1:])), None)
        controller = _controller_plugin(spec, study_dir, cell)
        extra = ", ".join(f"{key}={cell.label(key)}" for key in varied)
        method = str(chosen or controller) + (f" ({extra})" if extra else "")
        rows.append(TableRow(
            cell=cell.name, task=str(task), method=method, controller=controller, trials=spec.seeds, ran=len(ran),
            pending=pending,
            crashed=len(results) - len(ran), fem_failed=sum(r.get("outcome") == "failed" for r in ran),
            error_cm=_stat(summary, "steady_state_error_cm"),
            true_error_cm=_stat(summary, "true_steady_state_error_cm"),
            convergence_s=_stat(summary, "convergence_time_s"), successes=(successes := sum(bool(r.get("success"))
                                                                                           for r in ran)),
            perceived_successes=sum(bool(r.get("perceived_success")) for r in ran),
            success_interval=success_interval(successes, len(ran)),
            violations=_stat(summary, "bound_violations"),
            calibration_jacobian_error=_stat(summary, "jacobian_error_start"),
            jacobian_error=_stat(summary, "jacobian_error_median"), paper=paper_result(task, controller)))
    return rows


METHOD_KEYS = ("task", METHOD_AXIS, "experiment", "controller")
"""The axes a row's method is named by, after its task: a tuning configuration or tuned method, else the preset
chosen, else the controller option."""


def _controller_plugin(spec: StudySpec, study_dir: Path, cell: Cell) -> str:
    """The controller plugin a cell runs: from its recorded ``experiment.yaml``, else composed from the grid."""
    recorded = study_dir / cell.name / EXPERIMENT_FILE
    cfg = yaml.safe_load(recorded.read_text()) if recorded.is_file() else spec.experiment(cell)
    return str(cfg["controller"]["name"])


def _stat(summary: dict, key: str) -> Stat:
    if key not in summary:
        return Stat(math.nan, math.nan, 0)
    return Stat(summary[key]["mean"], summary[key]["std"], summary[key]["n"])


def _pm(stat: Stat, digits: int) -> str:
    return "-" if stat.n == 0 else f"{stat.mean:.{digits}f} +- {stat.std:.{digits}f}"


def success_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a success rate, ``(low, high)`` fractions (NaN, NaN for no trials): SciPy's
    ``binomtest(successes, trials).proportion_ci(method="wilson")``, which stays inside [0, 1] and is not empty
    at 0/n or n/n, as the normal approximation is."""
    if trials == 0:
        return (math.nan, math.nan)
    interval = binomtest(successes, trials).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(interval.low), float(interval.high))


def _rate(count: int, n: int) -> str:
    return "-" if n == 0 else f"{count}/{n} ({100 * count / n:.0f} %)"


def task_label(task: str) -> str:
    """``"A (slit_open)"`` for the paper's tasks, else the config name."""
    return f"{TASK_LETTERS[task]} ({task})" if task in TASK_LETTERS else task


def method_label(row: TableRow) -> str:
    """A row's method as the table shows it: the paper's name of its controller (``"PPC (ours)"``) when the study
    chose the controller itself, else what it chose with the paper's name beside (``"keygrid (PPC (ours))"``);
    then its other axes."""
    chosen, _, rest = row.method.partition(" ")
    paper = METHOD_NAMES.get(row.controller, row.controller)
    return (paper if chosen == row.controller else f"{chosen} ({paper})") + (f" {rest}" if rest else "")


def markdown_table(spec: StudySpec, rows: list[TableRow]) -> str:
    """Table III's shape: per task and method, dom's simulated results beside the paper's real-robot ones."""
    head = ("| task | method | steady-state error (cm) | true error (cm) | convergence (s) | success | "
            "success, paper protocol | violations / trial | J_hat error, start -> median | FEM failed | crashed "
            "| pending | paper: error (cm) | paper: time (s) | paper: success |")
    same = "".join(f"; {key}={values[0]}" for key, values in spec.axes
                   if len(values) == 1 and key not in METHOD_KEYS)
    lines = [f"Study {spec.name}: {len(rows)} cells x {spec.seeds} seeds (from {spec.seed}){same}; "
             f"overrides: {' '.join(spec.overrides) or 'none'}", "", head, "|" + " --- |" * 15]
    for r in rows:
        p = r.paper
        paper = ("| - | - | - |" if p is None else
                 f"| {p.error_cm:.1f} +- {p.error_std_cm:.1f} | {p.time_s:.0f} +- {p.time_std_s:.0f} | "
                 f"{100 * p.success_rate:.0f} % |")
        time = "-" if r.convergence_s.n == 0 else f"{_pm(r.convergence_s, 1)} (n={r.convergence_s.n})"
        lines.append(f"| {task_label(r.task)} | {method_label(r)} | {_pm(r.error_cm, 2)} | "
                     f"{_pm(r.true_error_cm, 2)} | {time} | {_rate(r.successes, r.ran)}{_interval(r)} | "
                     f"{_rate(r.perceived_successes, r.ran)} | "
                     f"{_pm(r.violations, 1)} | {_jacobian(r)} | {r.fem_failed} | {r.crashed} | {r.pending} {paper}")
    lines += ["", "dom: simulation, mean +- std over the trials that ran (a FEM-failed trial is left out of the error "
              "and time means and is no success; convergence over the trials that converged, n). success: the "
              "ground-truth ROI error below the task's threshold (and Task A's marker seen), with its 95 % Wilson "
              "score interval in brackets; paper protocol: the "
              "perceived feature error instead. J_hat error: the controller's Jacobian estimate against the FEM's "
              "exact one, |J_hat - J|_F / |J|_F, at the first step (the calibrated estimate) -> the trial's median, "
              "means over the trials (- where the controller holds none). paper: Table III of the paper, the real "
              f"robot with Key-Grid perception, {PAPER_TRIALS} trials each."]
    return "\n".join(lines) + "\n"


CSV_COLUMNS = ("cell", "task", "method", "controller", "trials", "ran", "pending", "crashed", "fem_failed",
               "error_cm_mean", "error_cm_std", "true_error_cm_mean", "true_error_cm_std", "convergence_s_mean",
               "convergence_s_std", "convergence_n", "success_rate", "success_rate_low", "success_rate_high",
               "perceived_success_rate", "violations_mean",
               "calibration_jacobian_error_mean", "jacobian_error_mean", "jacobian_error_std", "paper_error_cm",
               "paper_error_std_cm", "paper_time_s", "paper_time_std_s", "paper_success_rate")
"""Columns of ``table.csv`` (units in their names; rates are fractions of ``ran``)."""


def csv_table(rows: list[TableRow]) -> str:
    """The rows as CSV (:data:`CSV_COLUMNS`); empty cells where a value does not exist."""
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(CSV_COLUMNS)
    for r in rows:
        p = r.paper
        writer.writerow([r.cell, r.task, r.method, r.controller, r.trials, r.ran, r.pending, r.crashed,
                         r.fem_failed,
                         *_csv(r.error_cm), *_csv(r.true_error_cm), *_csv(r.convergence_s), r.convergence_s.n,
                         _fraction(r.successes, r.ran),
                         *("" if r.ran == 0 else round(v, 6) for v in r.success_interval),
                         _fraction(r.perceived_successes, r.ran),
                         _csv(r.violations)[0], _csv(r.calibration_jacobian_error)[0], *_csv(r.jacobian_error),
                         *(("",) * 5 if p is None else (p.error_cm, p.error_std_cm, p.time_s, p.time_std_s,
                                                         p.success_rate))])
    return out.getvalue()


def _interval(row: TableRow) -> str:
    low, high = row.success_interval
    return "" if row.ran == 0 else f" [{100 * low:.0f}, {100 * high:.0f}]"


def _jacobian(row: TableRow) -> str:
    start, median = row.calibration_jacobian_error, row.jacobian_error
    return "-" if median.n == 0 else f"{start.mean:.2f} -> {median.mean:.2f}"


def _csv(stat: Stat) -> tuple[str | float, str | float]:
    return ("", "") if stat.n == 0 else (round(stat.mean, 6), round(stat.std, 6))


def _fraction(count: int, n: int) -> str | float:
    return "" if n == 0 else round(count / n, 6)


def write_tables(study_dir: Path) -> tuple[list[TableRow], list[Path]]:
    """Aggregate the study in ``study_dir`` (read-only on its cells) and write ``table.md`` (with the rows of each
    task paired by seed: :mod:`dom_experiments.study.paired`), ``table.csv``, ``table.json`` and ``table.png`` into
    it, and a tuning study's choice (``tuning.json``, ``tuning.md``: :mod:`dom_experiments.study.tuning_record`;
    its configurations are not paired: the choice compares them); returns the rows and the files written."""
    from dom_experiments.study.figure import study_figure
    from dom_experiments.study.paired import markdown_pairs, paired_comparisons
    from dom_experiments.study.tuning_record import write_tuning

    spec = read_study(study_dir)
    rows = table_rows(spec, study_dir)
    pairs = [] if spec.tune is not None else paired_comparisons(spec, study_dir, rows)
    paths = [study_dir / name for name in ("table.md", "table.csv", "table.json")]
    write_text(paths[0], markdown_table(spec, rows) + ("\n" + markdown_pairs(pairs) if pairs else ""))
    write_text(paths[1], csv_table(rows))
    write_json(paths[2], {"study": spec.record(), "rows": [json_safe(asdict(r)) for r in rows],
                          "pairs": [json_safe(p._asdict()) for p in pairs]})
    paths.append(study_figure(spec, rows, study_dir / "table.png"))
    if spec.tune is not None:
        paths += write_tuning(spec, study_dir, rows)
    return rows, paths


def json_safe(value):
    """``value`` with every NaN as None (in dicts, lists and tuples), so that its JSON is strict."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and math.isnan(value):
        return None
    return value
