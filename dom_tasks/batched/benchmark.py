"""The env benchmark's measurement: the ManiSkill env's steps and the batched env's beside it, split by stage.

``tools/bench_env.py`` runs and prints them; its docstring says what each column means. Each step commands
:func:`pattern` (a smooth joint-velocity sine at the speed limit, each env its own phase), so the sponge really
deforms.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np

import dom_tasks.envs  # noqa: F401  (registers the tasks)
from dom_tasks.batched.env import BatchedSpongeEnv
from dom_tasks.tasks.sponge_env import SpongeTaskEnv

OBS_MODES = ("state", "pointcloud")


def pattern(step: int, num_envs: int = 1) -> np.ndarray:
    """(num_envs, 12) joint velocities at the 0.03 rad/s limit, rad/s: a sine over the joints, each env its own
    phase (env 0's is the ManiSkill env's)."""
    phase = np.linspace(0, np.pi, 12)[None] + np.arange(num_envs)[:, None]
    return 0.03 * np.sin(0.3 * step + phase)


def bench_maniskill(task_id: str, obs_mode: str, steps: int, render_backend: str, fem_device: str) -> dict:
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


def bench_batched(task_id: str, obs_mode: str, num_envs: int, steps: int, device: str, render_backend: str,
                  fem_workers: int = 1) -> dict:
    """The batched env's steps in ``obs_mode`` (its FEM over ``fem_workers`` processes), each followed by a step
    of the ManiSkill env (the same mode, CPU; ``render_backend`` for ``pointcloud``) so that both see the same
    load: env-steps/s of each, their ratio, and the medians of the batched env's :class:`StepTimings
    <dom_tasks.batched.StepTimings>`, ms (the first step of each, which factorises afresh after the reset, left
    out). The solves' wall-time budget is off in both. Also, over the same steps: ``refreshes_per_step``, the env
    factorisations a step made (``SolveStatus.factorizations``), and with ``fem_workers`` > 1 ``shard_ms``, each
    step's shard solve times, their mean and the slowest's (the step waits for it), averaged over the steps (NaN
    where the env has none to say)."""
    budget = dict(fem_time_budget_s=None)  # a solve slowed by the load must not end the benchmark
    workers = {} if fem_workers == 1 else dict(fem_workers=fem_workers)  # (an older tree's env has no such option)
    batched = BatchedSpongeEnv(task_id, num_envs=num_envs, device=device, obs_mode=obs_mode, **workers, **budget)
    batched.reset(seed=list(range(num_envs)))
    single = gym.make(task_id, obs_mode=obs_mode, sim_backend="physx_cpu", **budget,
                      render_backend=render_backend if obs_mode == "pointcloud" else "none")
    single.reset(seed=0)
    rows, refreshes, shards = [], [], []
    for step in range(steps + 1):
        action = pattern(step, num_envs)
        start = time.perf_counter()
        batched.step(action)
        middle = time.perf_counter()
        single.step(action[0])
        rows.append({"step": middle - start, "maniskill_step": time.perf_counter() - middle,
                     **batched.step_timings._asdict()})
        refreshes.append(getattr(batched.fem_status, "factorizations", np.nan))  # (an older tree's status: none)
        shards.append(getattr(batched.sim, "shard_wall_times", np.full(1, np.nan)))
    single.close()
    median = {key: 1e3 * float(np.median([r[key] for r in rows[1:]])) for key in rows[0]}
    env_steps = 1e3 * num_envs / median["step"]
    throughput = num_envs * steps / sum(r["step"] for r in rows[1:])  # the refactorising steps included
    maniskill = 1e3 / median["maniskill_step"]
    return {"task": task_id, "obs_mode": obs_mode, "num_envs": num_envs, "fem_workers": fem_workers, "device": device,
            "env_steps_per_s": env_steps,
            "mean_env_steps_per_s": throughput,
            "maniskill_steps_per_s": maniskill, "vs_maniskill": env_steps / maniskill, "median_ms": median,
            "refreshes_per_step": float(np.mean(refreshes[1:])),
            "shard_ms": {"mean": 1e3 * float(np.mean(shards[1:])),
                         "slowest": 1e3 * float(np.mean(np.max(shards[1:], axis=1)))},
            "failed_envs": int((batched.fem_failed_at >= 0).sum())}


def bench_batched_in_tree(tree: str, task_id: str, num_envs: int, steps: int) -> dict:
    """:func:`bench_batched` (``state``, CPU, one FEM process) in a fresh process whose ``dom_tasks`` is the one in
    directory ``tree`` (e.g. :func:`~dom_tasks.softbody.benchmark.extract_revision` of an older revision; this
    file is loaded by path, so that tree needs no copy of it). RuntimeError with the worker's output if it fails
    or imported another dom_tasks."""
    code = ("import importlib.util, json, sys\n"
            "spec = importlib.util.spec_from_file_location('dom_env_benchmark', sys.argv[1])\n"
            "bench = importlib.util.module_from_spec(spec)\n"
            "spec.loader.exec_module(bench)\n"
            "import dom_tasks\n"
            "row = bench.bench_batched(sys.argv[2], 'state', int(sys.argv[3]), int(sys.argv[4]), 'cpu', 'none')\n"
            "print(json.dumps({**row, 'source': dom_tasks.__path__[0]}))")
    env = {**os.environ, "PYTHONPATH": os.path.abspath(tree)}
    done = subprocess.run([sys.executable, "-c", code, os.path.abspath(__file__), task_id, str(num_envs), str(steps)],
                          cwd=tree, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"the env benchmark of {tree} failed (exit {done.returncode}):\n{done.stderr[-4000:]}")
    row = json.loads(done.stdout.strip().splitlines()[-1])
    if os.path.realpath(row["source"]) != os.path.realpath(os.path.join(tree, "dom_tasks")):
        raise RuntimeError(f"the env benchmark of {tree} imported dom_tasks from {row['source']}")
    return row
