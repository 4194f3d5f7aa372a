"""Time one ``act`` (adaptive update or planning included) of the controllers on the analytic plant.

    .venv/bin/python tools/bench_controller.py [--steps 2000] [--mpc-steps 200] [--gdoom-checkpoint MODEL.pt]

Each controller is calibrated (100 random motions) on :class:`dom_experiments.analysis.analytic_plant.DualArmStripPlant`
(n = 6 keypoints, 18 features, 12 joints) and run closed loop toward a reachable target; the table gives
the median and 90th-percentile wall time of ``act`` in microseconds (the plant's own cost excluded).
``gdoom`` plans through a learned model: without ``--gdoom-checkpoint`` one is trained first on the
analytic plant (the settings of tests/test_gdoom.py, about 15 s), and it runs ``--mpc-steps`` steps. Torch
uses ``--threads`` CPU threads (default 1).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import yaml

import control_plugins
from control_plugins.common.calibration import collect_calibration
from control_plugins.common.controller import ControlObservation
from control_plugins.gdoom.motion_data import plant_motion_sequences
from control_plugins.gdoom.training import TrainingConfig, train_graph_dynamics
from dom_experiments.analysis.analytic_plant import DualArmStripPlant

DT = 0.1


def time_act(spec, plant: DualArmStripPlant, data, p_star: np.ndarray, steps: int) -> np.ndarray:
    controller = control_plugins.make(spec)
    controller.calibrate(data)
    controller.reset({"stage": 0})
    q = plant.start
    times = np.empty(steps)
    for k in range(steps):
        obs = ControlObservation(t=k * DT, dt=DT, q=q, p=plant.features(q), p_star=p_star)
        start = time.perf_counter_ns()
        q_dot = controller.act(obs)
        times[k] = (time.perf_counter_ns() - start) / 1e3
        q = q + DT * q_dot
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="control steps timed per controller")
    parser.add_argument("--controllers", nargs="+",
                        default=["ppc", "ppc:prediction_step=0.5", "pinv_p", "gmlc", "gdoom"],
                        help="plugins, each NAME or NAME:KEY=VALUE,... (options as YAML values: "
                             "ppc:prediction_step=0.5 is the keygrid preset's composite step)")
    parser.add_argument("--mpc-steps", type=int, default=200, help="control steps timed for gdoom")
    parser.add_argument("--gdoom-checkpoint", help="trained gdoom model (default: train one on the plant first)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    plant = DualArmStripPlant()
    state = {"q": plant.start}

    def step(q_dot):
        state["q"] = state["q"] + DT * q_dot
        return state["q"], plant.features(state["q"])

    data = collect_calibration(step, plant.start, plant.features(plant.start), dt=DT)
    p_star = plant.features(plant.start + np.random.default_rng(0).uniform(-0.1, 0.1, 12))
    print(f"{'controller':<26}{'median us':>12}{'p90 us':>10}   ({args.steps} steps, n = 6, 12 joints)")
    with tempfile.TemporaryDirectory() as scratch:
        for name in args.controllers:
            spec, steps = controller_spec(name), args.steps
            if name == "gdoom":
                spec = {"name": "gdoom", "checkpoint": args.gdoom_checkpoint or plant_model(plant, Path(scratch))}
                steps = args.mpc_steps
            times = time_act(spec, plant, data, p_star, steps)
            print(f"{name:<26}{np.median(times):>12.1f}{np.percentile(times, 90):>10.1f}   ({steps} steps)")


def controller_spec(text: str) -> dict:
    """``NAME`` or ``NAME:KEY=VALUE,...`` as a plugin spec (values read as YAML: numbers, booleans, lists)."""
    name, _, options = text.partition(":")
    pairs = [option.partition("=") for option in options.split(",") if option]
    if any(not sep or not key for key, sep, _ in pairs):
        raise SystemExit(f"--controllers {text!r}: write NAME or NAME:KEY=VALUE,...")
    return {"name": name, **{key: yaml.safe_load(value) for key, _, value in pairs}}


def plant_model(plant: DualArmStripPlant, directory: Path) -> str:
    """Train the small graph model of tests/test_gdoom.py on plant episodes; its checkpoint path."""
    start = time.perf_counter()
    model, _ = train_graph_dynamics(plant_motion_sequences(plant, DT, num_episodes=40, steps=60, seed=0), hidden=32,
                                    training=TrainingConfig(iterations=600, batch=32))
    path = directory / "gdoom_plant.pt"
    model.save(path)
    print(f"(gdoom: trained a model on the analytic plant in {time.perf_counter() - start:.1f} s)")
    return str(path)


if __name__ == "__main__":
    main()
