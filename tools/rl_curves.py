"""Compare RL training runs: ``python tools/rl_curves.py LABEL=RUN_DIR ... --out FIGURE.png [--task slit_open]``.

Draws the runs' evaluations (success rate and true error against environment steps and wall time) into one figure
and prints a Markdown table, one row per run: the steps at which every evaluation episode first succeeded, the last
evaluation's success and mean true error, and the run's steps and wall time (``comparison_figure`` and
``summarize_run`` of :mod:`dom_experiments.rl_training.curves`).
"""

from __future__ import annotations

import argparse

from mani_skill.utils.registration import REGISTERED_ENVS

import dom_tasks.envs  # noqa: F401  (registers the tasks)
from dom_experiments.rl_training.curves import comparison_figure, summarize_run

TASK_IDS = {"slit_open": "DOM-SlitOpen-v1", "square_grab": "DOM-SquareGrab-v1", "letter_shape": "DOM-LetterShape-v1"}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="LABEL=RUN_DIR, one per run")
    parser.add_argument("--out", required=True, help="the figure (.png)")
    parser.add_argument("--task", choices=sorted(TASK_IDS), help="draws the task's success threshold")
    parser.add_argument("--title", default="evaluations")
    args = parser.parse_args(argv)
    runs = {}
    for item in args.runs:
        label, sep, run_dir = item.partition("=")
        if not sep or not label or not run_dir:
            parser.error(f"{item!r}: expected LABEL=RUN_DIR")
        runs[label] = run_dir
    threshold = REGISTERED_ENVS[TASK_IDS[args.task]].cls.task_spec.success_threshold if args.task else None
    print(f"figure: {comparison_figure(runs, args.out, args.title, threshold)}")
    print("| run | all evaluation episodes succeed from (steps) | last evaluation: success | true error (cm) "
          "| steps | wall time (min) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for label, run_dir in runs.items():
        s = summarize_run(label, run_dir)
        first = "never" if s.first_success_steps is None else f"{s.first_success_steps:,}"
        print(f"| {label} | {first} | {100 * s.final_success:.0f} % | {100 * s.final_error_m:.2f} | {s.steps:,} "
              f"| {s.wall_s / 60:.0f} |")


if __name__ == "__main__":
    main()
