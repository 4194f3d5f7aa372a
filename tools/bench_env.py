"""Env steps per second on this machine for each sponge task: the ManiSkill env (``state`` and ``pointcloud``
observations) and the batched env (``state``, and ``pointcloud`` where ``--obs-modes`` has it; N envs in one
object), each batched step followed by a ManiSkill env step in the same mode so that their ratio is measured
under the same load.

    python tools/bench_env.py [--steps 30] [--tasks DOM-SlitOpen-v1 ...] [--json bench_env.json]
                              [--render-backend sapien_cpu|sapien_cuda] [--fem-device cpu|cuda:0]
                              [--obs-modes [state] [pointcloud]] [--num-envs 1 4 16] [--device cpu|cuda:0]

Each step commands a smooth joint-velocity pattern at the speed limit (so the sponge really deforms; in the
batched env each env its own phase) and records the split of its wall time. ManiSkill env: PhysX (arms), FEM
solve, render-mesh update, the rest of the step (evaluation, rendering, observations), and the point-cloud
processing a controller loop adds (selecting the sponge's points from the camera cloud). Batched env
(:class:`~dom_tasks.batched.BatchedSpongeEnv` on ``--device``, ``--num-envs`` envs each): kinematics (action
check, integration, forward kinematics), the FEM solve of all envs, the rest (stage switch, evaluation), the
observation (in ``pointcloud`` mode the Warp ray cast of all envs' top camera); env-steps/s is envs times
steps per second, beside the ManiSkill env's steps/s (the same obs mode) of the steps in between and their
ratio; ``mean`` is the batched env's env-steps/s over the whole run (steps that refactorise included), the
throughput a trainer sees. Prints the tables (medians, ms) and writes JSON. On a GPU:
``--device cuda:0 --num-envs 256 1024 4096`` (the ManiSkill env stays on the CPU, ``--fem-device`` aside).
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import dom_tasks.envs
from dom_tasks.batched import BatchedSpongeEnv
from dom_tasks.tasks.sponge_env import SpongeTaskEnv

OBS_MODES = ("state", "pointcloud")


def pattern(step: int, num_envs: int = 1) -> np.ndarray:
    """(num_envs, 12) joint velocities at the 0.03 rad/s limit, rad/s: a sine over the joints, each env its own
    phase (env 0's is the ManiSkill env's)."""
    phase = np.linspace(0, np.pi, 12)[None] + np.arange(num_envs)[:, None]
    return 0.03 * np.sin(0.3 * step + phase)


def bench(task_id: str, obs_mode: str, steps: int, render_backend: str, fem_device: str) -> dict:
    env = gym.make(task_id, obs_mode=obs_mode, sim_backend="physx_cpu", fem_device=fem_device,
                   render_backend=render_backend if obs_mode == "pointcloud" else "none")
    task: SpongeTaskEnv = env.unwrapped
    env.reset(seed=0)
    rows = []
    for step in range(steps):
        action = pattern(step)[0]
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


def bench_batched(task_id: str, obs_mode: str, num_envs: int, steps: int, device: str, render_backend: str) -> dict:
    """The batched env's steps in ``obs_mode``, each followed by a step of the ManiSkill env (the same mode, CPU;
    ``render_backend`` for ``pointcloud``) so that both see the same load: env-steps/s of each, their ratio, and
    the medians of the batched env's :class:`StepTimings <dom_tasks.batched.StepTimings>`, ms (the first step of
    each, which factorises afresh after the reset, left out). The solves' wall-time budget is off in both."""
    budget = dict(fem_time_budget_s=None)  # a solve slowed by the load must not end the benchmark
    batched = BatchedSpongeEnv(task_id, num_envs=num_envs, device=device, obs_mode=obs_mode, **budget)
    batched.reset(seed=list(range(num_envs)))
    single = gym.make(task_id, obs_mode=obs_mode, sim_backend="physx_cpu", **budget,
                      render_backend=render_backend if obs_mode == "pointcloud" else "none")
    single.reset(seed=0)
    rows = []
    for step in range(steps + 1):
        action = pattern(step, num_envs)
        start = time.perf_counter()
        batched.step(action)
        middle = time.perf_counter()
        single.step(action[0])
        rows.append({"step": middle - start, "maniskill_step": time.perf_counter() - middle,
                     **batched.step_timings._asdict()})
    single.close()
    median = {key: 1e3 * float(np.median([r[key] for r in rows[1:]])) for key in rows[0]}
    env_steps = 1e3 * num_envs / median["step"]
    throughput = num_envs * steps / sum(r["step"] for r in rows[1:])  # the refactorising steps included
    maniskill = 1e3 / median["maniskill_step"]
    return {"task": task_id, "obs_mode": obs_mode, "num_envs": num_envs, "device": device, "env_steps_per_s": env_steps,
            "mean_env_steps_per_s": throughput,
            "maniskill_steps_per_s": maniskill, "vs_maniskill": env_steps / maniskill, "median_ms": median,
            "failed_envs": int((batched.fem_failed_at >= 0).sum())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--tasks", nargs="+", default=list(dom_tasks.envs.TASK_IDS))
    parser.add_argument("--json", default="bench_env.json")
    parser.add_argument("--render-backend", default="sapien_cpu")
    parser.add_argument("--fem-device", default="cpu", help="the ManiSkill env's FEM device")
    parser.add_argument("--obs-modes", nargs="*", default=list(OBS_MODES), choices=OBS_MODES,
                        help="the ManiSkill env's observation modes in its own table (none: only the batched one)")
    parser.add_argument("--num-envs", nargs="+", type=int, default=[1, 4, 16], help="the batched env's sizes")
    parser.add_argument("--device", default="cpu", help="the batched env's device (cpu, cuda:N)")
    args = parser.parse_args()
    results = [bench(task, mode, args.steps, args.render_backend, args.fem_device)
               for task in args.tasks for mode in args.obs_modes]
    batched_modes = ("state", "pointcloud") if "pointcloud" in args.obs_modes else ("state",)
    batched = [bench_batched(task, mode, size, args.steps, args.device, args.render_backend)
               for task in args.tasks for mode in batched_modes for size in args.num_envs]
    if results:
        print(f"ManiSkill env\n{'task':20s} {'obs':10s} {'steps/s':>8s} {'step':>7s} {'physx':>7s} {'fem':>7s} "
              f"{'mesh':>6s} {'render+obs':>10s} {'cloud':>6s}  (median ms)")
    for r in results:
        m = r["median_ms"]
        print(f"{r['task']:20s} {r['obs_mode']:10s} {r['steps_per_s']:8.1f} {m['step']:7.1f} {m['physx']:7.1f} "
              f"{m['fem']:7.1f} {m['render_mesh']:6.1f} {m['other']:10.1f} {m['cloud']:6.1f}")
    print(f"\nbatched env ({args.device}), each step followed by a ManiSkill env step (the same obs mode, CPU)\n"
          f"{'task':20s} {'obs':10s} {'envs':>5s} {'env-steps/s':>11s} {'mean':>7s} {'ManiSkill/s':>11s} {'ratio':>6s} "
          f"{'step':>8s} {'kinematics':>10s} {'fem':>8s} {'rest':>6s} {'obs':>7s} {'failed':>6s}  "
          "(median ms per step of all envs)")
    for r in batched:
        m = r["median_ms"]
        print(f"{r['task']:20s} {r['obs_mode']:10s} {r['num_envs']:5d} {r['env_steps_per_s']:11.1f} "
              f"{r['mean_env_steps_per_s']:7.1f} "
              f"{r['maniskill_steps_per_s']:11.1f} {r['vs_maniskill']:5.2f}x {m['step']:8.1f} {m['kinematics']:10.2f} "
              f"{m['fem']:8.1f} {m['rest']:6.2f} {m['observation']:7.2f} {r['failed_envs']:6d}")
    with open(args.json, "w") as f:
        json.dump({"maniskill": results, "batched": batched}, f, indent=2)
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
