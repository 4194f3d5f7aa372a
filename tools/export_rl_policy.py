"""Export a trained RL policy as an artifact to commit: ``python tools/export_rl_policy.py RUN_DIR DEST``.

Copies ``RUN_DIR/best`` (or ``--checkpoint final`` / ``checkpoints/step_N``) with the run's config, learning curve
and record (sessions with their commits, wall time, every seed used) into ``DEST``, a new directory such as
``models/rl/slit_open`` (see :mod:`dom_experiments.rl_training.export`). Evaluate it with ``python tools/run.py
controller=rl controller.checkpoint=DEST/policy``.
"""

from __future__ import annotations

import argparse

from dom_experiments.rl_training.export import export_policy


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", help="a tools/train_rl.py run directory")
    parser.add_argument("destination", help="a new directory, e.g. models/rl/slit_open")
    parser.add_argument("--checkpoint", default="best", help="best (default), final or checkpoints/step_N")
    args = parser.parse_args(argv)
    exported = export_policy(args.run_dir, args.destination, args.checkpoint)
    print(f"exported {args.run_dir}/{args.checkpoint} to {exported}; evaluate: python tools/run.py controller=rl "
          f"controller.checkpoint={exported}/policy")


if __name__ == "__main__":
    main()
