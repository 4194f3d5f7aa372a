"""From a closed-loop trial's state, descend the perceived feature error with measured Jacobians: can any
controller lower it there, and does the material follow? (:mod:`dom_experiments.analysis.feature_descent`)

``python tools/bench_feature_descent.py RUN_DIR/trial_000_seed0/log.npz [--from-step 200] [--iterations 12]
[--move-steps 10] [--probe-steps 3] [--probe-resamples 8] [--damping 0.01] EXPERIMENT OVERRIDES ...`` (the trial's
own, e.g. ``perception=keygrid_fast_consistency calibration.hold_steps=5 seed=0``): replays the trial's commands up
to ``--from-step``, then prints, per Gauss-Newton iteration on the features' finite-difference Jacobian, the
perceived and the true ROI error.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from dom_experiments.analysis.feature_descent import descend_features
from dom_experiments.config import compose_experiment
from dom_experiments.loop.features import FeatureReader
from dom_experiments.loop.runner import make_env, make_extractor


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", help="the trial's log.npz")
    parser.add_argument("--from-step", type=int, default=200, help="replay the trial's commands up to this step")
    parser.add_argument("--iterations", type=int, default=12)
    parser.add_argument("--move-steps", type=int, default=10, help="control periods each Gauss-Newton step takes")
    parser.add_argument("--probe-steps", type=int, default=3, help="control periods each probe moves a joint")
    parser.add_argument("--probe-resamples", type=int, default=8, help="farthest-point subsets per reading")
    parser.add_argument("--damping", type=float, default=0.01, help="of the pseudo-inverse, m/rad")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("overrides", nargs="*", help="experiment config overrides (the trial's)")
    args = parser.parse_intermixed_args()
    torch.set_num_threads(args.threads)
    cfg = compose_experiment(["stage_switch=perceived", *args.overrides])
    env = make_env(cfg)
    reader = FeatureReader.from_config(make_extractor(cfg), env, cfg, cfg["seed"])
    try:
        steps = descend_features(env, reader, dict(np.load(args.log)), args.from_step, args.iterations, cfg["seed"],
                                 args.move_steps, args.probe_steps, args.probe_resamples, args.damping)
    finally:
        env.close()
    for s in steps:
        where = f"step {args.from_step} of the trial" if s.iteration < 0 else \
            f"iteration {s.iteration}: J's s {s.singular_max:.2f}..{s.singular_min:.3f}"
        print(f"{where:<34s} perceived {100 * s.perceived_error:5.2f} cm   true {100 * s.true_error:5.2f} cm")


if __name__ == "__main__":
    main()
