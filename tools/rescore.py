"""Recompute the metrics and summary table of finished runs from their trial logs, with the current metric
definitions: ``python tools/rescore.py RUN_DIR [RUN_DIR ...]``. Prints the tables; writes nothing."""

from __future__ import annotations

import argparse
from pathlib import Path

from dom_experiments.loop.runner import rescore


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", nargs="+", type=Path)
    for run_dir in parser.parse_args().run_dirs:
        try:
            _, table = rescore(run_dir)
        except (FileNotFoundError, ValueError) as error:
            raise SystemExit(str(error)) from None
        print(f"{run_dir}\n{table}")


if __name__ == "__main__":
    main()
