"""Compare the trial logs of two run directories bit for bit: ``python tools/compare_runs.py RUN_A RUN_B``.

Prints each difference (a trial in one run only, a column that differs, with its largest difference) and exits 1
if there is any, 0 if every trial's ``log.npz`` is identical: the check that a change of code or config leaves a
run's behaviour as it was (:func:`dom_experiments.loop.runner.log_differences`). Writes nothing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dom_experiments.loop.runner import log_differences


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_a", type=Path)
    parser.add_argument("run_b", type=Path)
    args = parser.parse_args()
    try:
        differences = log_differences(args.run_a, args.run_b)
    except (FileNotFoundError, ValueError) as err:
        sys.exit(f"tools/compare_runs.py: {err}")
    trials = len(list(args.run_a.glob("trial_*_seed*")))
    for line in differences:
        print(line)
    print(f"{trials} trial(s) of {args.run_a} against {args.run_b}: "
          + ("identical, bit for bit" if not differences else f"{len(differences)} difference(s)"))
    sys.exit(1 if differences else 0)


if __name__ == "__main__":
    main()
