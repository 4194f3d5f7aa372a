"""Learning curves of a training run: its Monitor logs, read back and drawn.

A run directory has one ``sessions/<k>_from_<steps>/`` per launch (the first, then each resume), holding
``monitor/<rank>.monitor.csv`` (SB3 Monitor: per training episode ``r`` return, ``l`` length in steps, ``t`` s since
the session started, and the last step's ``is_success``, ``fem_failure`` (the episode ended on a failed FEM solve),
``seed`` and ``error_norm`` (m, the ground-truth ROI error)), ``eval/0.monitor.csv`` (the same for each evaluation
episode, ``eval.episodes`` per evaluation) and ``eval/evaluations.npz`` (SB3 EvalCallback: ``timesteps``,
``results``, ``successes``). Training steps are counted from the session's start step plus the lengths of the
episodes finished since (all of its envs together), and wall time from the end of the sessions before (the last
episode each logged), so a resumed run continues its curves. Logs written before ``error_norm`` and ``seed`` were
recorded read as NaN and -1.
"""

from __future__ import annotations

import csv
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

SESSION = re.compile(r"^(\d+)_from_(\d+)$")


@dataclass(frozen=True)
class Curves:
    """A run's training episodes (E, ordered by their end) and evaluations (V of ``episodes`` each).

    Attributes:
        train_steps, train_wall_s (E,): environment steps and wall time (s) at the episode's end.
        train_return, train_success, train_error (E,): its return, last-step success and true error (m).
        train_seeds (E,) int: the seed each episode's targets were drawn from (-1: not recorded).
        eval_steps, eval_wall_s (V,): environment steps and wall time (s) of each evaluation.
        eval_return, eval_success, eval_error (V, episodes): per evaluation episode (error m, NaN if not recorded).
        eval_seeds (V, episodes) int.
    """

    train_steps: np.ndarray
    train_wall_s: np.ndarray
    train_return: np.ndarray
    train_success: np.ndarray
    train_error: np.ndarray
    train_seeds: np.ndarray
    eval_steps: np.ndarray
    eval_wall_s: np.ndarray
    eval_return: np.ndarray
    eval_success: np.ndarray
    eval_error: np.ndarray
    eval_seeds: np.ndarray


def session_dirs(run_dir: Path) -> list[tuple[Path, int]]:
    """The run's session directories with their start steps, in launch order."""
    found = [(p, SESSION.match(p.name)) for p in sorted((run_dir / "sessions").glob("*_from_*"))]
    return sorted(((p, int(m.group(2))) for p, m in found if m), key=lambda item: item[0].name)


def read_curves(run_dir: str | Path) -> Curves:
    """All training episodes and evaluations of ``run_dir``."""
    train, evaluations, offset = [], [], 0.0
    for session, start in session_dirs(Path(run_dir)):
        rows = sorted((row for path in sorted((session / "monitor").glob("*.monitor.csv"))
                       for row in _monitor_rows(path)), key=lambda row: float(row["t"]))
        episodes = _episodes(rows, offset)
        episodes["steps"] = start + np.cumsum([int(row["l"]) for row in rows], dtype=np.int64)
        train.append(episodes)
        path = session / "eval" / "evaluations.npz"
        if path.exists():
            with np.load(path) as logged:
                evaluation = {key: logged[key] for key in ("timesteps", "results", "successes")}
            evaluation["episodes"] = _episodes(_monitor_rows(session / "eval" / "0.monitor.csv"), offset)
            evaluations.append(evaluation)
        offset = max([offset, *(float(row["t"]) + offset for row in rows)])
    joined = {key: np.concatenate([part[key] for part in train]) if train else np.zeros(0)
              for key in ("steps", "wall_s", "return", "success", "error", "seeds")}
    if not evaluations:
        nothing = np.zeros((0, 0))
        return Curves(*(joined[key] for key in ("steps", "wall_s", "return", "success", "error", "seeds")),
                      np.zeros(0), np.zeros(0), nothing, nothing, nothing, nothing.astype(np.int64))
    width = min(e["results"].shape[1] for e in evaluations)
    per_eval = [_per_evaluation(e, width) for e in evaluations]
    column = {key: np.concatenate([part[key] for part in per_eval]) for key in per_eval[0]}
    return Curves(*(joined[key] for key in ("steps", "wall_s", "return", "success", "error", "seeds")),
                  column["steps"], column["wall_s"], column["return"], column["success"], column["error"],
                  column["seeds"])


def best_eval_return(run_dir: str | Path) -> float:
    """The best mean evaluation return so far (``-inf`` before the first evaluation)."""
    curves = read_curves(run_dir)
    return float(curves.eval_return.mean(axis=1).max()) if len(curves.eval_steps) else -np.inf


def learning_curve_figure(run_dir: str | Path, title: str, threshold_m: float | None = None,
                          window: int = 50) -> Path:
    """Draw ``learning_curve.png`` in ``run_dir``: success rate (top) and true error at the episode's end (bottom)
    of the training episodes (rolling mean over ``window``) and the evaluations, against environment steps (left)
    and wall time (right); ``threshold_m``: the task's success threshold, drawn on the errors."""
    run_dir = Path(run_dir)
    curves = read_curves(run_dir)
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex="col", sharey="row")
    train_x = (curves.train_steps, curves.train_wall_s / 3600)
    eval_x = (curves.eval_steps, curves.eval_wall_s / 3600)
    for col, label in enumerate(("environment steps", "wall time (h)")):
        success, error = axes[0, col], axes[1, col]
        if len(curves.train_steps):
            x = _rolling_x(train_x[col], window)
            success.plot(x, 100 * _rolling(curves.train_success.astype(float), window), color="0.55",
                         label=f"training episodes (mean of {window})")
            error.plot(x, 100 * _rolling(curves.train_error, window), color="0.55", label="training episodes")
        if len(curves.eval_steps):
            with warnings.catch_warnings():  # an evaluation without recorded errors (an old log) is NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                mean, std = np.nanmean(curves.eval_error, axis=1), np.nanstd(curves.eval_error, axis=1)
            success.plot(eval_x[col], 100 * curves.eval_success.mean(axis=1), "o-", color="tab:green",
                         label=f"evaluation ({curves.eval_success.shape[1]} episodes)")
            error.errorbar(eval_x[col], 100 * mean, yerr=100 * std, fmt="o-", capsize=3, color="tab:blue",
                           label="evaluation (mean +- std)")
        if threshold_m is not None:
            error.axhline(100 * threshold_m, color="tab:red", ls=":", label="success threshold")
        success.set(ylim=(-5, 105))
        error.set(xlabel=label, yscale="log")
    axes[0, 0].set(ylabel="success at the episode's end (%)", title=title)
    axes[1, 0].set(ylabel="true error at the episode's end (cm)")
    axes[0, 0].legend(loc="upper left", fontsize=8)
    axes[1, 0].legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    path = run_dir / "learning_curve.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _episodes(rows: list[dict[str, str]], offset: float) -> dict[str, np.ndarray]:
    """Monitor rows as arrays: wall time (s, plus ``offset``), return, success, true error (m), seed."""
    def number(row, key, missing):
        value = row.get(key)
        return missing if value in (None, "") else float(value)

    return {"wall_s": offset + np.array([float(row["t"]) for row in rows]),
            "return": np.array([float(row["r"]) for row in rows]),
            "success": np.array([row.get("is_success") == "True" for row in rows]),
            "error": np.array([number(row, "error_norm", np.nan) for row in rows]),
            "seeds": np.array([int(number(row, "seed", -1)) for row in rows], dtype=np.int64)}


def _per_evaluation(evaluation: dict, width: int) -> dict[str, np.ndarray]:
    """One session's evaluations, ``width`` episodes each; the eval monitor's rows in chunks of its episodes."""
    count, episodes = len(evaluation["timesteps"]), evaluation["results"].shape[1]
    logged = evaluation["episodes"]
    # what only the eval monitor has (return and success come from evaluations.npz), and its fill where unlogged
    unlogged = {"wall_s": np.nan, "error": np.nan, "seeds": -1}
    chunks = {}
    for key, fill in unlogged.items():
        values = logged[key]
        chunks[key] = np.full((count, width), fill, dtype=values.dtype)
        usable = min(count, len(values) // episodes)
        chunks[key][:usable] = values[:usable * episodes].reshape(usable, episodes)[:, :width]
    return {"steps": evaluation["timesteps"], "wall_s": chunks["wall_s"].max(axis=1),
            "return": evaluation["results"][:, :width], "success": evaluation["successes"][:, :width],
            "error": chunks["error"], "seeds": chunks["seeds"]}


def _rolling(values: np.ndarray, window: int) -> np.ndarray:
    width = max(1, min(window, len(values)))
    kept = np.where(np.isnan(values), 0.0, values)
    counts = np.convolve(~np.isnan(values), np.ones(width), mode="valid")
    with np.errstate(invalid="ignore"):
        return np.convolve(kept, np.ones(width), mode="valid") / counts


def _rolling_x(x: np.ndarray, window: int) -> np.ndarray:
    return x[max(1, min(window, len(x))) - 1:]


def _monitor_rows(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with open(path, newline="") as file:
        file.readline()  # the JSON header line
        return list(csv.DictReader(file))


@dataclass(frozen=True)
class RunSummary:
    """One run's evaluations in a line: ``first_success_steps`` the environment steps of the first evaluation whose
    episodes all succeeded (None: never), ``final_success`` and ``final_error_m`` (mean) of the last evaluation,
    ``steps`` and ``wall_s`` of the run so far."""

    label: str
    first_success_steps: int | None
    final_success: float
    final_error_m: float
    steps: int
    wall_s: float


def summarize_run(label: str, run_dir: str | Path) -> RunSummary:
    """The :class:`RunSummary` of ``run_dir``."""
    curves = read_curves(run_dir)
    if not len(curves.eval_steps):
        raise ValueError(f"{run_dir} has no evaluation yet")
    all_succeeded = np.flatnonzero(curves.eval_success.mean(axis=1) == 1.0)
    return RunSummary(label, int(curves.eval_steps[all_succeeded[0]]) if len(all_succeeded) else None,
                      float(curves.eval_success[-1].mean()), float(np.nanmean(curves.eval_error[-1])),
                      int(curves.eval_steps[-1]), float(curves.eval_wall_s[-1]))


def comparison_figure(runs: dict[str, str | Path], path: str | Path, title: str,
                      threshold_m: float | None = None) -> Path:
    """Draw the evaluations of several runs (``label -> run directory``) into ``path``: success rate (top) and
    mean true error (bottom) against environment steps (left) and wall time (right)."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex="col", sharey="row")
    for label, run_dir in runs.items():
        curves = read_curves(run_dir)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            error = np.nanmean(curves.eval_error, axis=1)
        for col, x in enumerate((curves.eval_steps, curves.eval_wall_s / 3600)):
            line, = axes[0, col].plot(x, 100 * curves.eval_success.mean(axis=1), "o-", ms=3, label=label)
            axes[1, col].plot(x, 100 * error, "o-", ms=3, color=line.get_color())
    for col, label in enumerate(("environment steps", "wall time (h)")):
        if threshold_m is not None:
            axes[1, col].axhline(100 * threshold_m, color="tab:red", ls=":", label="success threshold")
        axes[0, col].set(ylim=(-5, 105))
        axes[1, col].set(xlabel=label, yscale="log")
    axes[0, 0].set(ylabel="evaluation success (%)", title=title)
    axes[1, 0].set(ylabel="evaluation true error (cm)")
    axes[0, 0].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
