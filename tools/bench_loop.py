"""Wall time of the closed loop per step, stage by stage: the trial of ``tools/run.py``, timed by a trial callback.

    python tools/bench_loop.py [--task slit_open] [--perception keygrid_fast] [--controller ppc] [--steps 100]
                               [--full] [--seed 7] [--threads N] [--json bench_loop.json] [OVERRIDE ...]

Runs one trial of the experiment ``tools/run.py task=... perception=... controller=... OVERRIDE ...`` would run
(:func:`dom_experiments.loop.trial.run_trial`, calibration included: e.g. ``calibration.hold_steps=5``) for ``--steps``
loop steps, or for the task's whole ``duration_s`` with ``--full``; the trial never ends early on success.
Prints the median, p90 and mean ms per loop step of each stage
(:class:`dom_experiments.analysis.loop_timing.LoopTiming`, from the trial's phases and the env's own step timings:
env PhysX, FEM solve, render and observations; the
sponge's cloud, voxel thinning, outlier removal, farthest-point sampling; network; filter and controller; the
rest; the step's wall and process CPU time), the wall time of the calibration and of the whole trial, and the
machine's load average before and after. ``--threads`` sets torch's
CPU threads (``tools/run.py`` leaves torch's default, one per core).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os

import gymnasium as gym
import torch

import control_plugins
import dom_tasks.envs  # noqa: F401  (registers the tasks)
import perception
from dom_experiments.analysis.loop_timing import STAGES, LoopTiming
from dom_experiments.config import compose_experiment, perception_overrides
from dom_experiments.loop.features import FeatureReader
from dom_experiments.loop.trial import TrialConfig, run_trial


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="slit_open")
    parser.add_argument("--perception", default="keygrid_fast",
                        help="a configs/perception option or a models/perception/manifest.json model")
    parser.add_argument("--controller", default="ppc")
    parser.add_argument("--steps", type=int, default=100, help="loop steps (after the calibration)")
    parser.add_argument("--full", action="store_true", help="run the task's whole duration_s instead of --steps")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--threads", type=int, help="torch CPU threads (default: torch's, as in tools/run.py)")
    parser.add_argument("--json", help="write the results here")
    parser.add_argument("overrides", nargs="*", help="further tools/run.py overrides, e.g. calibration.hold_steps=5")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    cfg = compose_experiment([f"task={args.task}", *perception_overrides(args.perception),
                              f"controller={args.controller}", f"seed={args.seed}", *args.overrides])
    load_before = os.getloadavg()
    result = bench(cfg, args.steps, args.full)
    result.update(threads=torch.get_num_threads(), load_before=load_before, load_after=os.getloadavg(),
                  overrides=args.overrides)
    report(result)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


def bench(cfg: dict, steps: int, full: bool) -> dict:
    """One timed trial of the resolved experiment ``cfg`` (its first seed): ``steps`` loop steps, or the
    task's ``duration_s`` if ``full``. Returns the split (ms) and the phases' wall times (s)."""
    extractor = perception.make(cfg["perception"])
    env = gym.make(cfg["task"]["env_id"], **cfg["task"]["env_kwargs"], stage_switch=cfg["stage_switch"])
    try:
        config = TrialConfig.from_experiment(cfg, 0)
        duration = config.duration_s if full else steps * env.unwrapped.control_timestep
        config = dataclasses.replace(config, duration_s=duration, hold_s=duration)  # no early end on success
        reader = FeatureReader.from_config(extractor, env, cfg, config.seed)
        timing = LoopTiming()
        run_trial(env, reader, control_plugins.make(cfg["controller"]), config, progress=False, callbacks=[timing])
    finally:
        env.close()
    return {"task": cfg["task"]["name"], "perception": cfg["perception"]["name"],
            "controller": cfg["controller"]["name"], "seed": config.seed, "steps": len(timing.steps),
            "duration_s": duration, "split_ms": timing.split(), "wall_s": timing.totals}


def report(result: dict) -> None:
    split, wall = result["split_ms"], result["wall_s"]
    print(f"{result['task']} / {result['perception']} / {result['controller']}, seed {result['seed']}: "
          f"{result['steps']} loop steps, {result['threads']} torch thread(s), load average "
          f"{result['load_before'][0]:.2f} before, {result['load_after'][0]:.2f} after")
    print(f"{'stage':10s} {'median':>8s} {'p90':>8s} {'mean':>8s}  (ms per loop step)")
    for stage in (*STAGES, "step", "step_cpu"):
        print(f"{stage:10s} {split[stage]['median']:8.1f} {split[stage]['p90']:8.1f} {split[stage]['mean']:8.1f}")
    calibration = wall.get("calibration", 0.0)
    print(f"wall: calibration {calibration:.1f} s, loop and setup {wall['trial'] - calibration:.1f} s, "
          f"trial {wall['trial']:.1f} s ({result['duration_s']:g} s simulated)")


if __name__ == "__main__":
    main()
