"""Learning curves of a training run: its Monitor and EvalCallback logs, read back and drawn.

A run directory has one ``sessions/<k>_from_<steps>/`` per launch (the first, then each resume), holding
``monitor/<rank>.monitor.csv`` (SB3 Monitor: per training episode ``r`` return, ``l`` length in steps, ``t`` s,
``is_success``, ``fem_failure``: the episode ended on a failed FEM solve) and ``eval/evaluations.npz`` (SB3
EvalCallback: ``timesteps``, ``results``, ``successes``). Training steps are counted from the session's start step
plus the lengths of the episodes finished since (all of its envs together), so a resumed run continues its curve."""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

SESSION = re.compile(r"^(\d+)_from_(\d+)$")


@dataclass(frozen=True)
class Curves:
    """``train_steps, train_return, train_success (E,)`` per training episode, ordered by its end; ``eval_steps
    (V,)``, ``eval_return (V, episodes)`` and ``eval_success (V, episodes)`` per evaluation."""

    train_steps: np.ndarray
    train_return: np.ndarray
    train_success: np.ndarray
    eval_steps: np.ndarray
    eval_return: np.ndarray
    eval_success: np.ndarray


def session_dirs(run_dir: Path) -> list[tuple[Path, int]]:
    """The run's session directories with their start steps, in launch order."""
    found = [(p, SESSION.match(p.name)) for p in sorted((run_dir / "sessions").glob("*_from_*"))]
    return sorted(((p, int(m.group(2))) for p, m in found if m), key=lambda item: item[0].name)


def read_curves(run_dir: str | Path) -> Curves:
    """All training episodes and evaluations of ``run_dir``."""
    steps, returns, successes, evaluations = [], [], [], []
    for session, start in session_dirs(Path(run_dir)):
        rows = [row for path in sorted((session / "monitor").glob("*.monitor.csv")) for row in _monitor_rows(path)]
        rows.sort(key=lambda row: float(row["t"]))
        steps.append(start + np.cumsum([int(row["l"]) for row in rows], dtype=np.int64))
        returns.append(np.array([float(row["r"]) for row in rows]))
        successes.append(np.array([row.get("is_success") == "True" for row in rows]))
        path = session / "eval" / "evaluations.npz"
        if path.exists():
            evaluations.append(dict(np.load(path)))
    train = [np.concatenate(x) if x else np.zeros(0) for x in (steps, returns, successes)]
    if not evaluations:
        return Curves(*train, np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)))
    episodes = min(e["results"].shape[1] for e in evaluations)
    evals = [np.concatenate([e[key][:, :episodes] if key != "timesteps" else e[key] for e in evaluations])
             for key in ("timesteps", "results", "successes")]
    return Curves(*train, *evals)


def best_eval_return(run_dir: str | Path) -> float:
    """The best mean evaluation return so far (``-inf`` before the first evaluation)."""
    curves = read_curves(run_dir)
    return float(curves.eval_return.mean(axis=1).max()) if len(curves.eval_steps) else -np.inf


def learning_curve_figure(run_dir: str | Path, title: str, window: int = 10) -> Path:
    """Draw ``learning_curve.png`` in ``run_dir``: training return (rolling mean over ``window`` episodes)
    and the evaluations' mean return and success rate, against environment steps."""
    run_dir = Path(run_dir)
    curves = read_curves(run_dir)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    if len(curves.train_steps):
        top.plot(curves.train_steps, curves.train_return, ".", color="0.7", ms=3, label="episode")
        kernel = np.ones(min(window, len(curves.train_return))) / min(window, len(curves.train_return))
        smooth = np.convolve(curves.train_return, kernel, mode="valid")
        top.plot(curves.train_steps[len(curves.train_steps) - len(smooth):], smooth, label=f"mean of {len(kernel)}")
    top.set(ylabel="training return", title=title)
    top.legend(loc="lower right")
    if len(curves.eval_steps):
        mean, std = curves.eval_return.mean(axis=1), curves.eval_return.std(axis=1)
        bottom.errorbar(curves.eval_steps, mean, yerr=std, marker="o", capsize=3, label="eval return")
        success = bottom.twinx()
        success.plot(curves.eval_steps, 100 * curves.eval_success.mean(axis=1), "s--", color="tab:green")
        success.set(ylabel="eval success (%)", ylim=(-5, 105))
    bottom.set(xlabel="environment steps", ylabel="eval return (mean +- std)")
    fig.tight_layout()
    path = run_dir / "learning_curve.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _monitor_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as file:
        file.readline()  # the JSON header line
        return list(csv.DictReader(file))
