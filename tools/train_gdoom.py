"""Train the ``gdoom`` keypoint graph dynamics from recorded motion episodes and save a checkpoint.

    .venv/bin/python tools/train_gdoom.py DATA.npz --out MODEL.pt [--iterations 1500 --hidden 64 ...]
    .venv/bin/python tools/train_gdoom.py data/slit_open/train_motions.npz --eval data/slit_open/eval_motions.npz \
        --out models/gdoom/slit_open.pt                                      # the model controller=gdoom loads
    .venv/bin/python tools/train_gdoom.py --analytic-plant 40 --out MODEL.pt   # episodes from the test plant

``DATA.npz`` is a :class:`control_plugins.gdoom.motion_data.MotionSequences` file (``tools/collect.py``). The held-out
episodes are those of ``--eval`` (another such file, e.g. the task's ``eval_motions.npz``), else the last
``--held-out`` fraction of DATA's, kept out of training; the one-step error on them is printed next to the
constant-velocity guess's. ``tools/run.py task=<task> controller=gdoom`` loads ``models/gdoom/<task>.pt``;
``controller.checkpoint=MODEL.pt`` picks another model.
"""

from __future__ import annotations

import argparse
import time

import torch

from control_plugins.gdoom.motion_data import MotionSequences, plant_motion_sequences
from control_plugins.gdoom.training import TrainingConfig, one_step_errors, train_graph_dynamics
from dom_experiments.analysis.analytic_plant import DualArmStripPlant


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("data", nargs="?", help="MotionSequences .npz file")
    source.add_argument("--analytic-plant", type=int, metavar="EPISODES",
                        help="train on this many random-motion episodes (60 steps, dt 0.1 s) of the analytic plant")
    parser.add_argument("--out", required=True, help="checkpoint path to write")
    parser.add_argument("--eval", help="MotionSequences .npz file of held-out episodes (then all of DATA trains)")
    parser.add_argument("--held-out", type=float, default=0.2,
                        help="fraction of DATA's episodes kept for evaluation when there is no --eval file")
    parser.add_argument("--hidden", type=int, default=64)
    parser.add_argument("--layers", type=int, default=2)
    parser.add_argument("--iterations", type=int, default=TrainingConfig.iterations)
    parser.add_argument("--batch", type=int, default=TrainingConfig.batch)
    parser.add_argument("--learning-rate", type=float, default=TrainingConfig.learning_rate)
    parser.add_argument("--rollout-horizon", type=int, default=TrainingConfig.rollout_horizon)
    parser.add_argument("--multi-step-weight", type=float, default=TrainingConfig.multi_step_weight)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.analytic_plant is not None:
        data = plant_motion_sequences(DualArmStripPlant(), 0.1, num_episodes=args.analytic_plant, seed=args.seed)
    else:
        data = MotionSequences.load(args.data)
    train, held_out = split(data, args.eval, args.held_out)
    training = TrainingConfig(iterations=args.iterations, batch=args.batch, learning_rate=args.learning_rate,
                              rollout_horizon=args.rollout_horizon, multi_step_weight=args.multi_step_weight,
                              seed=args.seed)
    start = time.perf_counter()
    model, history = train_graph_dynamics(train, hidden=args.hidden, layers=args.layers, training=training)
    elapsed = time.perf_counter() - start
    print(f"trained on {train.num_episodes} episodes x {train.q_dot.shape[1]} steps in {elapsed:.1f} s; "
          f"loss every 100 iterations: {', '.join(f'{h:.4f}' for h in history)}")
    if held_out is not None:
        errors = one_step_errors(model, held_out)
        print(f"held-out one-step RMS error per keypoint ({held_out.num_episodes} episodes): model "
              f"{errors['model'] * 1e3:.4f} mm, constant velocity {errors['constant_velocity'] * 1e3:.4f} mm")
    model.save(args.out)
    print(f"checkpoint: {args.out}")


def split(data: MotionSequences, eval_path: str | None,
          fraction: float) -> tuple[MotionSequences, MotionSequences | None]:
    """The training episodes and the held-out ones (``None`` when there are none): all of ``data`` and the
    episodes of ``eval_path``, or ``data`` split with its last ``fraction`` held out."""
    if eval_path is not None:
        held_out = MotionSequences.load(eval_path)
        if held_out.dt != data.dt or held_out.num_keypoints != data.num_keypoints:
            raise SystemExit(f"--eval {eval_path} has dt {held_out.dt} s and {held_out.num_keypoints} keypoints, "
                             f"the training data {data.dt} s and {data.num_keypoints}")
        return data, held_out
    count = int(round(fraction * data.num_episodes))
    if not 0 <= count < data.num_episodes:
        raise SystemExit(f"--held-out {fraction} leaves no training episode of {data.num_episodes}")
    train = data.episodes(slice(0, data.num_episodes - count))
    return train, data.episodes(slice(data.num_episodes - count, None)) if count else None


if __name__ == "__main__":
    main()
