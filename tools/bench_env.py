"""Env steps per second on this machine for each sponge task: the ManiSkill env (``state`` and ``pointcloud``
observations) and the batched env (``state``, and ``pointcloud`` where ``--obs-modes`` has it; N envs in one
object), each batched step followed by a ManiSkill env step in the same mode so that their ratio is measured
under the same load.

    python tools/bench_env.py [--steps 30] [--tasks DOM-SlitOpen-v1 ...] [--json out.json]
                              [--render-backend sapien_cpu|sapien_cuda] [--fem-device cpu|cuda:0]
                              [--obs-modes [state] [pointcloud]] [--num-envs 1 4 16] [--device cpu|cuda:0]
                              [--fem-workers 1 2] [--baseline 931a410]

Each step commands a smooth joint-velocity pattern at the speed limit (so the sponge really deforms; in the
batched env each env its own phase) and records the split of its wall time. ManiSkill env: PhysX (arms), FEM
solve, render-mesh update, the rest of the step (evaluation, rendering, observations), and the point-cloud
processing a controller loop adds (selecting the sponge's points from the camera cloud). Batched env
(:class:`~dom_tasks.batched.BatchedSpongeEnv` on ``--device``, ``--num-envs`` envs each): kinematics (action
check, integration, forward kinematics), the FEM solve of all envs, the rest (stage switch, evaluation), the
observation (in ``pointcloud`` mode the Warp ray cast of all envs' top camera), for each of ``--fem-workers``
(the processes the batched env's FEM solves are spread over, ``BatchedSpongeEnv(fem_workers=...)``); env-steps/s
is envs times steps per second, beside the ManiSkill env's steps/s (the same obs mode) of the steps in between and their
ratio; ``mean`` is the batched env's env-steps/s over the whole run (steps that refactorise included), the
throughput a trainer sees; ``refresh`` the env factorisations a step made on average, ``shards`` (with
``--fem-workers`` > 1) the mean of a step's shard solve times and of the slowest one's, ms (a step waits for the
slowest). ``--baseline REV`` first measures the batched env (``state``, one FEM process) of that
revision (a ``git archive`` of its ``dom_tasks``, in a process of its own, with this checkout's measurement) for
each task and size, and prints the ratio of this checkout's throughput to it. Prints the tables (medians, ms)
and, with ``--json``, writes them (never over an existing file). On a GPU:
``--device cuda:0 --num-envs 256 1024 4096`` (the ManiSkill env stays on the CPU, ``--fem-device`` aside).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile

import dom_tasks.envs
from dom_tasks.batched.benchmark import OBS_MODES, bench_batched, bench_batched_in_tree, bench_maniskill
from dom_tasks.softbody.benchmark import extract_revision


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--tasks", nargs="+", default=list(dom_tasks.envs.TASK_IDS))
    parser.add_argument("--json", default=None, help="write the results here (refused if it exists)")
    parser.add_argument("--render-backend", default="sapien_cpu")
    parser.add_argument("--fem-device", default="cpu", help="the ManiSkill env's FEM device")
    parser.add_argument("--obs-modes", nargs="*", default=list(OBS_MODES), choices=OBS_MODES,
                        help="the ManiSkill env's observation modes in its own table (none: only the batched one)")
    parser.add_argument("--num-envs", nargs="+", type=int, default=[1, 4, 16], help="the batched env's sizes")
    parser.add_argument("--device", default="cpu", help="the batched env's device (cpu, cuda:N)")
    parser.add_argument("--fem-workers", nargs="+", type=int, default=[1],
                        help="the batched env's FEM processes (each at most the env count)")
    parser.add_argument("--baseline", default=None, help="a revision whose batched env to measure first")
    args = parser.parse_args()
    if max(args.fem_workers) > 1:  # one Ray for all sizes, with a CPU for each shard of the largest
        import ray

        ray.init(num_cpus=max(*args.fem_workers, os.cpu_count() or 1), include_dashboard=False)
    baselines = {}
    if args.baseline:
        with tempfile.TemporaryDirectory() as tree:
            extract_revision(args.baseline, tree)
            baselines = {(task, size): bench_batched_in_tree(tree, task, size, args.steps)
                         for task in args.tasks for size in args.num_envs}
    results = [bench_maniskill(task, mode, args.steps, args.render_backend, args.fem_device)
               for task in args.tasks for mode in args.obs_modes]
    batched_modes = ("state", "pointcloud") if "pointcloud" in args.obs_modes else ("state",)
    batched = [bench_batched(task, mode, size, args.steps, args.device, args.render_backend, workers)
               for task in args.tasks for mode in batched_modes for size in args.num_envs
               for workers in args.fem_workers if workers <= size]
    if results:
        print(f"ManiSkill env\n{'task':20s} {'obs':10s} {'steps/s':>8s} {'step':>7s} {'physx':>7s} {'fem':>7s} "
              f"{'mesh':>6s} {'render+obs':>10s} {'cloud':>6s}  (median ms)")
    for r in results:
        m = r["median_ms"]
        print(f"{r['task']:20s} {r['obs_mode']:10s} {r['steps_per_s']:8.1f} {m['step']:7.1f} {m['physx']:7.1f} "
              f"{m['fem']:7.1f} {m['render_mesh']:6.1f} {m['other']:10.1f} {m['cloud']:6.1f}")
    print(f"\nbatched env ({args.device}), each step followed by a ManiSkill env step (the same obs mode, CPU)\n"
          f"{'task':20s} {'obs':10s} {'envs':>5s} {'fem procs':>9s} {'env-steps/s':>11s} {'mean':>7s} "
          f"{'ManiSkill/s':>11s} {'ratio':>6s} {'step':>8s} {'kinematics':>10s} {'fem':>8s} {'rest':>6s} {'obs':>7s} "
          f"{'failed':>6s} {'refresh':>7s} {'shards':>11s}  "
          "(median ms per step of all envs)")
    for r in batched:
        m = r["median_ms"]
        print(f"{r['task']:20s} {r['obs_mode']:10s} {r['num_envs']:5d} {r['fem_workers']:9d} "
              f"{r['env_steps_per_s']:11.1f} "
              f"{r['mean_env_steps_per_s']:7.1f} "
              f"{r['maniskill_steps_per_s']:11.1f} {r['vs_maniskill']:5.2f}x {m['step']:8.1f} {m['kinematics']:10.2f} "
              f"{m['fem']:8.1f} {m['rest']:6.2f} {m['observation']:7.2f} {r['failed_envs']:6d} "
              f"{r['refreshes_per_step']:7.2f} {r['shard_ms']['mean']:5.0f}/{r['shard_ms']['slowest']:<5.0f}")
    for (task, size), base in baselines.items():
        for r in (r for r in batched if (r["task"], r["num_envs"], r["obs_mode"]) == (task, size, "state")):
            r["baseline"] = {"revision": args.baseline, **base}
            print(f"{task} {size} envs, {r['fem_workers']} FEM process(es): {r['mean_env_steps_per_s']:.1f} "
                  f"env-steps/s over the run, {args.baseline}'s {base['mean_env_steps_per_s']:.1f}: "
                  f"{r['mean_env_steps_per_s'] / base['mean_env_steps_per_s']:.2f}x (by the median step "
                  f"{r['env_steps_per_s'] / base['env_steps_per_s']:.2f}x)")
    if args.json:
        with open(args.json, "x") as f:  # never overwrite a result
            json.dump({"maniskill": results, "batched": batched}, f, indent=2)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
