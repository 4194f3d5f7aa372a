"""Env steps per second on this machine for each sponge task, with ``state`` and ``pointcloud`` observations.

    python tools/bench_env.py [--steps 30] [--tasks DOM-SlitOpen-v1 ...] [--json bench_env.json]
                              [--render-backend sapien_cpu|sapien_cuda] [--fem-device cpu|cuda:0]

Each step commands a smooth joint-velocity pattern at the speed limit (so the sponge really deforms) and
records the split of its wall time: PhysX (arms), FEM solve, render-mesh update, the rest of the step
(evaluation, rendering, observations), and the point-cloud processing a controller loop adds (selecting the
sponge's points from the camera cloud). Prints a table (medians, ms) and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import dom_tasks.envs
from dom_tasks.tasks.sponge_env import SpongeTaskEnv

OBS_MODES = ("state", "pointcloud")


def bench(task_id: str, obs_mode: str, steps: int, render_backend: str, fem_device: str) -> dict:
    env = gym.make(task_id, obs_mode=obs_mode, sim_backend="physx_cpu", fem_device=fem_device,
                   render_backend=render_backend if obs_mode == "pointcloud" else "none")
    task: SpongeTaskEnv = env.unwrapped
    env.reset(seed=0)
    phase = np.linspace(0, np.pi, 12)
    rows = []
    for step in range(steps):
        action = 0.03 * np.sin(0.3 * step + phase)
        start = time.perf_counter()
        obs, *_ = env.step(action)
        cloud_start = time.perf_counter()
        if obs_mode == "pointcloud":
            task.sponge_cloud(obs)
        end = time.perf_counter()
        timings = dict(task.step_timings)
        rows.append({"step": end - start, "cloud": end - cloud_start, **timings,
                     "other": timings["total"] - timings["physx"] - timings["fem"] - timings["render_mesh"]})
    env.close()
    median = {key: 1e3 * float(np.median([r[key] for r in rows])) for key in rows[0]}
    return {"task": task_id, "obs_mode": obs_mode, "render_backend": render_backend, "fem_device": fem_device,
            "steps_per_s": 1e3 / median["step"], "median_ms": median, "nodes": task.mesh.num_nodes,
            "tets": task.mesh.num_tets}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--tasks", nargs="+", default=list(dom_tasks.envs.TASK_IDS))
    parser.add_argument("--json", default="bench_env.json")
    parser.add_argument("--render-backend", default="sapien_cpu")
    parser.add_argument("--fem-device", default="cpu")
    args = parser.parse_args()
    results = [bench(task, mode, args.steps, args.render_backend, args.fem_device)
               for task in args.tasks for mode in OBS_MODES]
    print(f"{'task':20s} {'obs':10s} {'steps/s':>8s} {'step':>7s} {'physx':>7s} {'fem':>7s} {'mesh':>6s} "
          f"{'render+obs':>10s} {'cloud':>6s}  (median ms)")
    for r in results:
        m = r["median_ms"]
        print(f"{r['task']:20s} {r['obs_mode']:10s} {r['steps_per_s']:8.1f} {m['step']:7.1f} {m['physx']:7.1f} "
              f"{m['fem']:7.1f} {m['render_mesh']:6.1f} {m['other']:10.1f} {m['cloud']:6.1f}")
    with open(args.json, "w") as f:
        json.dump(results, f, indent=2)
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
