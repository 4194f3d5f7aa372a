"""How well each perception's ROI features pin down the material ROI points around a task's start: the
feature and material Jacobians fitted to the same random calibration motions
(:mod:`dom_experiments.analysis.observability`).

``python tools/bench_observability.py [--task slit_open] [--perception oracle keygrid_fast] [--samples 60]
[--hold-steps 5] [--seeds 0 1] [--resamples 1] [--threads 1]``: per perception and seed, the RMS motion of the
features and of the material per calibration motion, what the linear fits leave (mm per coordinate), the
largest singular value of ``J_m J_p^+`` and the isotropic gain (cm of material error per cm of feature error).
Writes JSON with ``--json``.
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import torch

import dom_tasks.envs  # noqa: F401  (registers the tasks)
import perception
from dom_experiments.analysis.observability import MaterialAlongside, observability
from dom_experiments.config import group_config, perception_config
from dom_experiments.loop.calibration import calibrate
from dom_experiments.loop.features import FeatureReader


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="slit_open", help="a configs/task option")
    parser.add_argument("--perception", nargs="+", default=["oracle", "keygrid_fast"],
                        help="configs/perception options or manifest models")
    parser.add_argument("--samples", type=int, default=60, help="calibration motions per seed")
    parser.add_argument("--hold-steps", type=int, default=5, help="control periods each motion is held")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--resamples", type=int, default=1, help="cloud_resamples of the feature reader")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    task = group_config("task", args.task)
    env = gym.make(task["env_id"], **task["env_kwargs"])
    results = []
    print(f"{'perception':<16s} {'seed':>4s} {'dp mm':>6s} {'resid':>6s} {'dm mm':>6s} {'resid':>6s} "
          f"{'max gain':>8s} {'iso gain':>8s}   ({args.task}, {args.samples} motions x {args.hold_steps} periods)")
    try:
        for name in args.perception:
            extractor = perception.make(perception_config(name, [f"task={args.task}"]))
            if extractor.untrained:
                raise SystemExit(f"perception={name} has no trained weights")
            for seed in args.seeds:
                reader = FeatureReader(extractor, env, resamples=args.resamples, seed=seed)
                obs, info = env.reset(seed=seed)
                reader.select_roi(obs, info)
                data = calibrate(env, MaterialAlongside(reader), args.samples, args.hold_steps, seed=seed)
                report = observability(data, num_features=len(reader.roi) * 3)
                row = {"perception": name, "seed": seed, "task": args.task, "samples": args.samples,
                       "hold_steps": args.hold_steps, "resamples": args.resamples,
                       **{k: v for k, v in vars(report).items() if k != "amplification"},
                       "amplification": report.amplification.tolist()}
                results.append(row)
                print(f"{name:<16s} {seed:4d} {report.feature_step_mm:6.2f} {report.feature_residual_mm:6.2f} "
                      f"{report.material_step_mm:6.2f} {report.material_residual_mm:6.2f} "
                      f"{report.amplification[0]:8.2f} {report.isotropic_gain:8.2f}")
    finally:
        env.close()
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
