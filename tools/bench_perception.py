"""Inference latency of the learned extractors, as configured in ``configs/perception/``, on a 2048-point cloud.

``python tools/bench_perception.py [--configs keygrid keygrid:compact keygrid_fast_fixed_pixels ...] [--points 2048]
[--threads 2] [--device cpu] [--repeats 20]``: prints, per network (``FAMILY``, ``FAMILY:SIZE`` or a manifest
model), the median wall ms and the median process CPU ms per unbatched cloud (the CPU time is less affected by other
work on a shared machine), and the parameter count.
Weights are untrained: the cost does not depend on them. Writes JSON with ``--json``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

import perception
from dom_experiments.config import perception_config
from perception.common.metrics import inference_latency

CONFIGS = ("keygrid", "pointnet2", "skeleton_merger", "keygrid:compact", "pointnet2:compact", "skeleton_merger:compact",
           "keygrid:fast")
"""The networks timed by default: ``FAMILY`` (the paper's size) or ``FAMILY:SIZE`` (``perception_sizes@perception``);
a manifest model's name also works."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS))
    parser.add_argument("--points", type=int, default=2048)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cloud = np.random.default_rng(0).uniform([-0.10, -0.06, 0.0], [0.10, 0.06, 0.04], (args.points, 3))
    cloud = cloud.astype(np.float32)
    results = []
    print(f"{'config':<26s} {'wall ms':>8s} {'cpu ms':>8s} {'params':>10s}   ({args.device}, {args.threads} thread(s))")
    for name in args.configs:
        family, _, size = name.partition(":")
        config = perception_config(family, [f"perception_sizes@perception={size}"] if size else [])
        untrained = {"device": args.device, "weights": None, **({"model": None} if "model" in config else {})}
        extractor = perception.make({**config, **untrained})
        wall_ms, cpu_ms = inference_latency(extractor, cloud, args.repeats)
        params = sum(p.numel() for p in extractor.net.parameters())
        results.append({"config": name, "wall_ms": wall_ms, "cpu_ms": cpu_ms, "params": params,
                        "points": args.points, "threads": args.threads, "device": args.device})
        print(f"{name:<26s} {wall_ms:8.1f} {cpu_ms:8.1f} {params:10d}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
