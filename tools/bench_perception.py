"""Inference latency of the learned extractors at their default (paper) sizes on a synthetic cloud.

``python tools/bench_perception.py [--points 2048] [--threads 1] [--device cpu] [--repeats 10]``: prints the median
ms per unbatched cloud for each plugin (untrained weights: the cost does not depend on them).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

import perception
from perception.metrics import inference_latency_ms

PLUGINS = ("keygrid", "pointnet2", "skeleton_merger")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=2048)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cloud = np.random.default_rng(0).uniform([-0.05, -0.03, 0.0], [0.05, 0.03, 0.02], (args.points, 3))
    cloud = cloud.astype(np.float32)
    for name in PLUGINS:
        extractor = perception.make(name, device=args.device)
        ms = inference_latency_ms(extractor, cloud, repeats=args.repeats)
        print(f"{name}: {ms:.1f} ms per {args.points}-point cloud ({args.device}, {args.threads} thread(s))")


if __name__ == "__main__":
    main()
