"""Where finished trials' ground-truth ROI error lies: off the target surface (the shape shows it) or along it
(material slid over a smooth surface: no perception from geometry can see it)
(:mod:`dom_experiments.analysis.surface_replay`).

``python tools/eval_surface_error.py RUN_DIR [RUN_DIR ...] [--out DIR]``: each RUN_DIR a ``tools/run.py`` run, a
study cell, or a study (its cells); each finished trial is replayed from its ``log.npz`` on a state-only env (no
rendering, ~10 s a 40 s trial; a trial whose FEM failed or that crashed is listed, not replayed). Prints, per
trial, the ROI error norm at its lowest and at the end, with its parts normal to and along the target surface
(cm). ``--out`` (a new directory) keeps ``surface_error.json`` and
a figure per run, ``<run>.png``: each trial's normal and along parts over time.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dom_experiments.analysis.surface_replay import TrialSurface, replay_run  # noqa: E402
from dom_experiments.storage.files import write_json  # noqa: E402


def run_dirs(paths: list[Path]) -> list[Path]:
    """The run directories among ``paths``: each path itself, or a study's cells."""
    runs = []
    for path in paths:
        cells = sorted(p.parent for p in path.glob("*/experiment.yaml"))
        if (path / "experiment.yaml").exists():
            runs.append(path)
        elif cells:
            runs.extend(cells)
        else:
            raise SystemExit(f"{path}: no experiment.yaml in it or its subdirectories: not a run or a study")
    return runs


def figure(trials: list[TrialSurface], path: Path, title: str) -> None:
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for i, trial in enumerate(t for t in trials if t.series is not None):
        colour = f"C{i % 10}"
        s = trial.series
        ax.plot(s.t, s.normal * 100, color=colour, label=f"seed {trial.seed} {'(success)' if trial.success else ''}")
        ax.plot(s.t, s.along * 100, "--", color=colour)
    ax.set(xlabel="time (s)", ylabel="ROI error norm (cm)",
           title=f"{title}\nsolid: off the target surface; dashed: along it")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", type=Path, help="run, study cell or study directories")
    parser.add_argument("--out", type=Path, help="a new directory for surface_error.json and the figures")
    args = parser.parse_args()
    if args.out is not None:
        if args.out.exists():
            raise SystemExit(f"--out {args.out} exists: give a new directory (results are never overwritten)")
        args.out.mkdir(parents=True)
    report = {}
    for run in run_dirs(args.paths):
        try:
            trials = replay_run(run)
        except (FileNotFoundError, ValueError) as error:
            raise SystemExit(f"{run}: {error}") from None
        print(f"\n{run}\n| seed | success | lowest: t (s), total / normal / along (cm) | end: total / normal / along |")
        print("| --- | --- | --- | --- |")
        for trial in trials:
            row = trial.summary()
            if trial.series is None:
                print(f"| {trial.seed} | {'yes' if trial.success else 'no'} | not replayed: {trial.not_replayed} | |")
                continue
            low, end = row["lowest"], row["end"]
            print(f"| {trial.seed} | {'yes' if trial.success else 'no'} | {low['t']:.1f}: {low['total_cm']:.2f} / "
                  f"{low['normal_cm']:.2f} / {low['along_cm']:.2f} | {end['total_cm']:.2f} / {end['normal_cm']:.2f} / "
                  f"{end['along_cm']:.2f} |")
        report[str(run)] = [t.summary() for t in trials]
        if args.out is not None:
            figure(trials, args.out / f"{run.name}.png", run.name)
    if args.out is not None:
        write_json(args.out / "surface_error.json", report)
        print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
