"""Along a path from the start to the target, how each perception's features respond to the arms, against the
material they stand for and against the controller's Jacobian estimate
(:mod:`dom_experiments.analysis.path_consistency`).

``python tools/bench_path_consistency.py [--task slit_open] [--perception oracle keygrid_fast
pointnet2_fast=models/perception/pointnet2_fast_slit_open.pt ...] [--seed 7] [--log RUN_DIR/trial_000_seed7/log.npz]
[--waypoints 5] [--probe-steps 3] [--probe-resamples 8] [--recording FILE.npz] [EXPERIMENT OVERRIDES ...]``
(``NAME=WEIGHTS`` gives a configs/perception option other weights): records the path once — the scripted joint
path to the target, or with ``--log`` a trial's own commands replayed — into ``--recording`` when given (a rerun
with the same arguments reads it back); the experiment overrides, e.g. ``calibration.hold_steps=5``, choose the
calibration and the controller as ``tools/run.py`` would. Then per perception and waypoint it prints the feature
Jacobian's relative error to the material's (the FEM's exact one, recorded at each waypoint) and to the
controller's, the probes' own error on the material (``material_fd``), the share of feature coordinates moving the
same way, the gain, how much of the motion to the next waypoint a linear map explains, the keypoints' slide over
the material, the loop readings' step jitter and (scripted path) the reading at the target against the target
features. Writes JSON with ``--json``.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

import control_plugins
from dom_experiments.analysis.path_consistency import (
    LoggedPath,
    PathRecording,
    ScriptedPath,
    consistency,
    load_recording,
    record_path,
    save_recording,
)
from dom_experiments.config import compose_experiment, perception_overrides
from dom_experiments.loop.features import FeatureReader
from dom_experiments.loop.runner import make_env, make_extractor

COLUMNS = ("vs_material", "material_fd", "noise", "rows_material", "vs_controller", "rows_controller", "gain",
           "explained", "slide_mm", "material_mm")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="slit_open", help="a configs/task option")
    parser.add_argument("--perception", nargs="+", default=["oracle", "keygrid_fast"],
                        help="configs/perception options, each NAME or NAME=WEIGHTS")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--log", help="a trial's log.npz: follow its commands instead of the scripted path")
    parser.add_argument("--waypoints", type=int, default=5)
    parser.add_argument("--probe-steps", type=int, default=3, help="control periods each probe moves a joint")
    parser.add_argument("--probe-resamples", type=int, default=8, help="farthest-point subsets per probe reading")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--recording", help="keep the recorded path here (.npz, no pickle) and reuse it when it exists")
    parser.add_argument("--json", help="write the results here")
    parser.add_argument("overrides", nargs="*", help="experiment config overrides (tools/run.py's)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    base = [f"task={args.task}", f"seed={args.seed}", "stage_switch=perceived", *args.overrides]
    cfg = compose_experiment(base)
    env = make_env(cfg)
    identity = {"task": args.task, "seed": args.seed, "log": args.log, "waypoints": args.waypoints,
                "probe_steps": args.probe_steps, "calibration": cfg["calibration"]}
    results = []
    try:
        recording = _recording(env, args, cfg, identity)
        print(f"{args.task}, seed {args.seed}, {recording.kind} path of {len(recording.path) - 1} steps, "
              f"{len(recording.waypoints)} waypoints")
        print(f"{'perception':<22s} {'t (s)':>6s} " + " ".join(f"{c:>11.11s}" for c in COLUMNS))
        for option in args.perception:
            name, _, weights = option.partition("=")
            run_cfg = compose_experiment([*base, *perception_overrides(name), *([f"perception.weights={weights}"]
                                                                                 if weights else [])])
            reader = FeatureReader.from_config(make_extractor(run_cfg), env, run_cfg, args.seed)
            report = consistency(recording, reader, control_plugins.make(run_cfg["controller"]),
                                 probe_resamples=args.probe_resamples, dt=env.unwrapped.control_timestep,
                                 progress=False)
            result = {"perception": option, "summary": report.summary(), **asdict(report)}
            results.append(result)
            for row in result["waypoints"]:
                print(f"{option:<22.22s} {row['t']:6.1f} " + " ".join(f"{row[c]:11.2f}" for c in COLUMNS))
            summary = result["summary"]
            print(f"{option:<22.22s} {'mean':>6s} " + " ".join(f"{summary[c]:11.2f}" for c in COLUMNS)
                  + f"   step jitter {summary['step_jitter_mm']:.2f} mm, target {summary['target_mm']:.2f} mm",
                  flush=True)
    finally:
        env.close()
    if args.json:
        with open(args.json, "w") as f:
            json.dump({**identity, "path": recording.kind, "overrides": args.overrides, "results": results}, f,
                      indent=2)


def _recording(env, args, cfg, identity: dict) -> PathRecording:
    """The path recorded now, or read from ``args.recording`` (which must hold the same ``identity``)."""
    cache = Path(args.recording) if args.recording else None
    identity = json.loads(json.dumps(identity))  # as it reads back
    if cache is not None and cache.exists():
        stored = load_recording(cache)
        if stored.identity != identity:
            raise SystemExit(f"{cache} holds another recording: {stored.identity} != {identity}")
        return stored.recording
    path = ScriptedPath() if args.log is None else LoggedPath(dict(np.load(args.log)))
    recording = record_path(env, path, args.seed, waypoints=args.waypoints, probe_steps=args.probe_steps,
                            calibration_samples=cfg["calibration"]["samples"],
                            calibration_hold_steps=cfg["calibration"]["hold_steps"])
    if cache is not None:
        save_recording(cache, recording, identity)
    return recording

if __name__ == "__main__":
    main()
