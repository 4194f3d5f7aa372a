"""A study's figure: per task, steady-state error and success rate per method, dom beside the paper."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dom_experiments.study.aggregate import TableRow, method_label, task_label  # noqa: E402
from dom_experiments.study.grid import StudySpec  # noqa: E402

WIDTH = 0.27
"""Bar width, in method slots."""


def study_figure(spec: StudySpec, rows: list[TableRow], path: Path) -> Path:
    """Write ``path``: one column per task; top, the steady-state error (cm; perceived and ground truth, mean with
    std error bars) and bottom, the success rate (%; by the ground truth and by the paper's protocol), each method
    beside the paper's real-robot result (hatched) where the paper has one."""
    tasks = list(dict.fromkeys(r.task for r in rows))
    fig, axes = plt.subplots(2, len(tasks), figsize=(max(6.0, 4.2 * len(tasks)), 6.4), squeeze=False)
    for column, task in enumerate(tasks):
        task_rows = [r for r in rows if r.task == task]
        x = np.arange(len(task_rows))
        error_ax, success_ax = axes[0, column], axes[1, column]
        bars = [("perceived", [r.error_cm for r in task_rows], "C0"),
                ("ground truth", [r.true_error_cm for r in task_rows], "C1")]
        for offset, (label, stats, color) in zip((-WIDTH, 0.0), bars, strict=True):
            error_ax.bar(x + offset, [s.mean for s in stats], WIDTH, yerr=[s.std for s in stats], color=color,
                         capsize=3, label=label)
        paper = [r.paper for r in task_rows]
        error_ax.bar(x + WIDTH, [np.nan if p is None else p.error_cm for p in paper], WIDTH,
                     yerr=[np.nan if p is None else p.error_std_cm for p in paper], color="white", edgecolor="grey",
                     hatch="//", capsize=3, label="paper (real robot)")
        rates = [("ground truth", [r.successes / r.ran if r.ran else np.nan for r in task_rows], "C1"),
                 ("paper protocol", [r.perceived_successes / r.ran if r.ran else np.nan for r in task_rows], "C2")]
        for offset, (label, values, color) in zip((-WIDTH, 0.0), rates, strict=True):
            drawn = success_ax.bar(x + offset, 100 * np.asarray(values), WIDTH, color=color, label=label)
            success_ax.bar_label(drawn, fmt="%.0f", fontsize=7)
        drawn = success_ax.bar(x + WIDTH, [np.nan if p is None else 100 * p.success_rate for p in paper], WIDTH,
                               color="white", edgecolor="grey", hatch="//", label="paper (real robot)")
        success_ax.bar_label(drawn, fmt="%.0f", fontsize=7)
        names = [method_label(r) for r in task_rows]
        for ax in (error_ax, success_ax):
            ax.set_xticks(x, names, rotation=15 if max(map(len, names)) > 10 else 0, fontsize=8)
        counts = sorted({r.ran for r in task_rows})
        error_ax.set(title=f"Task {task_label(task)}, n = {'/'.join(map(str, counts))}",
                     ylabel="steady-state error (cm)")
        success_ax.set(ylabel="success (%)", ylim=(0, 112))
    axes[0, 0].legend(fontsize=7)
    axes[1, 0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"study {spec.name}: dom in simulation (mean, std bars) beside the paper's Table III", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
