"""How much learned keypoints depend on which points of the camera cloud the network sees, and what averaging
over resampled clouds (``cloud_resamples`` of the experiment) buys, on a task's start clouds.

``python tools/bench_resampling.py --weights models/perception/keygrid_fast_slit_open.pt [--task slit_open]
[--resamples 1 4 8 16] [--seeds 0 1 2] [--repeats 8] [--threads 2]``: per resample count, the keypoint spread
(mm, std over repeated readings of the same cloud, mean over keypoints and axes) and the wall ms per reading
(cloud preparation included), averaged over the seeds' start clouds. Writes JSON with ``--json``.
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np
import torch

import dom_tasks.envs  # noqa: F401  (registers the tasks)
from dom_experiments.config import group_config
from dom_experiments.loop.features import FeatureReader, sampling_spread
from perception.common.learned import LearnedExtractor


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", required=True, help="a learned extractor checkpoint (extractor.pt)")
    parser.add_argument("--task", default="slit_open", help="a configs/task option")
    parser.add_argument("--resamples", type=int, nargs="+", default=[1, 4, 8, 16])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--repeats", type=int, default=8)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    extractor = LearnedExtractor.load(args.weights)
    task = group_config("task", args.task)
    env = gym.make(task["env_id"], **task["env_kwargs"])
    clouds = [env.unwrapped.sponge_cloud(env.reset(seed=seed)[0]) for seed in args.seeds]
    env.close()
    results = []
    print(f"{'resamples':>9s} {'spread mm':>10s} {'ms/reading':>11s}   ({args.weights}, {args.task})")
    for count in args.resamples:
        reader = FeatureReader(extractor, env, resamples=count, seed=count)
        spread, wall = np.mean([sampling_spread(reader, cloud, args.repeats) for cloud in clouds], axis=0)
        results.append({"resamples": count, "spread_mm": spread, "wall_ms": wall, "task": args.task,
                        "weights": args.weights, "threads": args.threads})
        print(f"{count:9d} {spread:10.2f} {wall:11.1f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
