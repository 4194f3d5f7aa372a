"""Time one ``act`` (adaptive update included) of the Jacobian controllers on the analytic plant.

    .venv/bin/python tools/bench_controller.py [--steps 2000]

Each controller is calibrated (100 random motions) on :class:`control_plugins.analytic_plant.DualArmStripPlant`
(n = 6 keypoints, 18 features, 12 joints) and run closed loop toward a reachable target; the table gives
the median and 90th-percentile wall time of ``act`` in microseconds (the plant's own cost excluded).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import control_plugins
from control_plugins.analytic_plant import DualArmStripPlant
from control_plugins.calibration import collect_calibration
from control_plugins.controller import ControlObservation

DT = 0.1


def time_act(name: str, plant: DualArmStripPlant, data, p_star: np.ndarray, steps: int) -> np.ndarray:
    controller = control_plugins.make(name)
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
    parser.add_argument("--controllers", nargs="+", default=["ppc", "ppc_composite", "pinv_p"])
    args = parser.parse_args()
    plant = DualArmStripPlant()
    state = {"q": plant.start}

    def step(q_dot):
        state["q"] = state["q"] + DT * q_dot
        return state["q"], plant.features(state["q"])

    data = collect_calibration(step, plant.start, plant.features(plant.start), dt=DT)
    p_star = plant.features(plant.start + np.random.default_rng(0).uniform(-0.1, 0.1, 12))
    print(f"{'controller':<16}{'median us':>12}{'p90 us':>10}   ({args.steps} steps, n = 6, 12 joints)")
    for name in args.controllers:
        times = time_act(name, plant, data, p_star, args.steps)
        print(f"{name:<16}{np.median(times):>12.1f}{np.percentile(times, 90):>10.1f}")


if __name__ == "__main__":
    main()
