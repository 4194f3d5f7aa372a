"""Benchmark the quasi-static soft-body solver: against an older revision, across linear solvers, and its
retries of failed solves.

By default it measures issue 34's ratios: each task sponge at its default pitch (and the slit sponge at
0.02 m) is solved along the bench motion of :mod:`dom_tasks.softbody.benchmark` (one grasp moved 1.5 mm a
control step) by the solver of ``--baseline`` (a ``git archive`` of that revision's ``dom_tasks``) and by
this checkout's, each in its own one-core process, one after the other. It prints per sponge the median and
mean wall ms per solve of both, the speedup, the mean Newton iterations and the largest node distance
between the two equilibria, then the cost of the coarse sponge against the default one, and writes JSON.

    .venv/bin/python tools/bench_softbody.py [--baseline 931a410] [--steps 30] [--json out.json]

``--solvers`` measures instead the linear solvers on the same steps, in this process (median and mean wall
and thread ms per ``solve``, Newton and CG iterations, final residual, the max node distance (mm) to a
tightly converged equilibrium) and, with ``newton`` installed, SolverVBD (dynamic, 10 iterations per
substep) from the same state: the wall time it needs to come as close to the tight equilibrium.

    .venv/bin/python tools/bench_softbody.py --solvers [all | names...] [--device cpu|cuda:0] [--num-envs 1 64]

``--fast-motion`` measures instead the retry of failed solves (``SolverSettings.max_substeps`` and
``time_budget``) on grasp motions far faster than a control step's: each solve moves each grasp by 2-5 cm
and turns it by 10-20 degrees (random directions and axes, kept within 5 cm and 25 degrees of its start).
The same targets are solved without retries or budget (the solver as it was: ``max_substeps=1,
time_budget=None``) and with the default settings (or ``--time-budget``); per preset it prints how many
solves converged, how many were retried and ended by the budget, the solve-time percentiles and the
slowest converged and failed solve.

    .venv/bin/python tools/bench_softbody.py --fast-motion [--steps 40] [--seed 0] [--time-budget 2.0]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import tempfile
import time

import numpy as np
import warp as wp
from transforms3d.quaternions import qmult  # wxyz, as dom's poses

from dom_tasks.softbody import SoftBodySim, SolverSettings
from dom_tasks.softbody.benchmark import (
    IDENTITY,
    PRESET_NAMES,
    compare,
    extract_revision,
    grasp_regions,
    grasp_targets,
    make_sponge,
)
from dom_tasks.softbody.linear_solvers import LINEAR_SOLVERS

BASELINE = "931a410"  # the solver before issue 34
SPONGES = [("slit", 0.01), ("square_hole", 0.01), ("L", 0.01), ("slit", 0.02)]


def make_sim(name, device, num_envs, settings):
    mesh = make_sponge(name, 0.01)
    sim = SoftBodySim(mesh, device=device, num_envs=num_envs, settings=settings)
    for nodes in grasp_regions(name, mesh):
        sim.add_grasp(nodes, IDENTITY)
    return sim


def bench_against(baseline, steps, json_path):
    """Issue 34's ratios against revision ``baseline``: prints the table, writes ``json_path``."""
    with tempfile.TemporaryDirectory(prefix="dom-bench-") as work:
        tree = extract_revision(baseline, os.path.join(work, "baseline"))
        comparisons = compare(tree, work, SPONGES, steps)
    rows = [c.row() for c in comparisons]
    print(f"{'sponge':12s} {'pitch':>6s} {'nodes':>6s} {'base med':>9s} {'med ms':>7s} {'speedup':>7s} "
          f"{'base mean':>9s} {'mean ms':>7s} {'base it':>7s} {'it':>5s} {'max diff mm':>11s}")
    for r in rows:
        print(f"{r['preset']:12s} {r['pitch']:6.2f} {r['nodes']:6d} {r['baseline_median_ms']:9.2f} "
              f"{r['median_ms']:7.2f} {r['speedup']:6.2f}x {r['baseline_mean_ms']:9.2f} {r['mean_ms']:7.2f} "
              f"{r['baseline_iterations']:7.2f} {r['iterations']:5.2f} {r['max_difference_mm']:11.1e}")
    default = next(r for r in rows if r["preset"] == "slit" and r["pitch"] == 0.01)
    coarse = next(r for r in rows if r["preset"] == "slit" and r["pitch"] == 0.02)
    cost = coarse["median_ms"] / default["median_ms"]
    print(f"coarse slit sponge (pitch 0.02, {coarse['nodes']} nodes) / default ({default['nodes']} nodes): "
          f"median solve {cost:.2f} of the default's (baseline: "
          f"{coarse['baseline_median_ms'] / default['baseline_median_ms']:.2f})")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    report = dict(baseline=baseline, commit=commit, machine=f"{platform.node()} {platform.processor()}",
                  cores=os.cpu_count(), steps=steps, coarse_cost=cost, rows=rows)
    if json_path:
        with open(json_path, "x") as f:  # never overwrite a result
            json.dump(report, f, indent=2)
        print(f"wrote {json_path}")


def run_steps(sim, targets):
    rows = []
    for target in targets:
        cpu_start = time.thread_time()
        status = sim.solve(target)
        rows.append((status.wall_time, status.iterations, status.linear_iterations,
                     float(status.residual.max()), status.all_converged, time.thread_time() - cpu_start))
    return rows


def bench_preset(name, device, num_envs, steps, solvers):
    results = []
    targets = grasp_targets(num_envs, steps)
    # The reference is always a CPU solve (sparse LU, near machine precision), whatever device is measured.
    tight = make_sim(name, "cpu", 1, SolverSettings(residual_tol=1e-10, linear_rtol_min=1e-10,
                                                     predictor_rtol=1e-10, linear_solver="auto", time_budget=None))
    tight.solve(np.stack([IDENTITY, IDENTITY])[None])
    tight_states = []
    for target in targets[:, :1]:
        tight.solve(target)
        tight_states.append(tight.positions[0])
    for solver in solvers:
        # no time budget: a speed measurement (a batch of 64 envs on the CPU can need more than the default)
        sim = make_sim(name, device, num_envs, SolverSettings(linear_solver=solver, time_budget=None))
        sim.solve(np.tile(np.stack([IDENTITY, IDENTITY]), (num_envs, 1, 1)))  # settle under gravity
        rows, errors = [], []
        for target, reference in zip(targets, tight_states, strict=True):
            rows += run_steps(sim, [target])
            errors.append(np.abs(sim.positions[0] - reference).max() * 1e3)
        times = np.array([r[0] for r in rows]) * 1e3
        cpu_times = np.array([r[5] for r in rows]) * 1e3  # this thread's CPU time: less hit by a busy machine
        results.append({
            "preset": name, "device": str(device), "num_envs": num_envs, "linear_solver": solver,
            "nodes": sim.num_nodes, "tets": sim.num_tets, "median_ms": float(np.median(times)),
            "mean_ms": float(times.mean()), "max_ms": float(times.max()),
            "median_cpu_ms": float(np.median(cpu_times)), "mean_cpu_ms": float(cpu_times.mean()),
            "newton_iterations": float(np.mean([r[1] for r in rows])),
            "cg_iterations": float(np.mean([r[2] for r in rows])), "residual": float(max(r[3] for r in rows)),
            "all_converged": all(r[4] for r in rows), "max_error_mm": float(max(errors)),
        })
    return results, tight_states, targets


def bench_vbd(name, start_positions, target, reference, accuracy_mm, time_cap_s=5.0):
    """Newton SolverVBD from ``start_positions`` (N, 3) with the grasp nodes moved to ``target``'s poses:
    wall seconds until its max node error to ``reference`` is at most ``accuracy_mm`` (or the cap)."""
    import newton

    mesh = make_sponge(name, 0.01)
    sim = make_sim(name, "cpu", 1, None)
    mu, lam = sim.material.lame_linear
    builder = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -9.81))
    builder.add_soft_mesh(pos=wp.vec3(0.0, 0.0, 0.0), rot=wp.quat_identity(), scale=1.0, vel=wp.vec3(0.0, 0.0, 0.0),
                          vertices=[wp.vec3(*v) for v in start_positions], indices=mesh.tets.ravel().tolist(),
                          density=sim.material.density, k_mu=mu, k_lambda=lam, k_damp=0.0)
    grasped = np.concatenate(grasp_regions(name, mesh))
    for i in grasped:
        builder.particle_mass[int(i)] = 0.0
    builder.color()
    model = builder.finalize(device="cpu")
    solver = newton.solvers.SolverVBD(model, iterations=10)
    state_in, state_out, control = model.state(), model.state(), model.control()
    sim.set_positions(start_positions[None])
    sim.solve(np.stack([IDENTITY, IDENTITY])[None])
    sim.solve(target[None])
    goal = sim.positions[0]
    q = state_in.particle_q.numpy()
    q[grasped] = goal[grasped]
    state_in.particle_q.assign(q)
    state_out.particle_q.assign(q)
    dt, substeps_per_check = 1.0 / 600.0, 10
    warm_in, warm_out = model.state(), model.state()  # compile VBD's kernels outside the timing
    solver.step(warm_in, warm_out, control, None, dt)
    elapsed, error = 0.0, np.inf
    while elapsed < time_cap_s:
        start = time.perf_counter()
        for _ in range(substeps_per_check):
            solver.step(state_in, state_out, control, None, dt)
            state_in, state_out = state_out, state_in
        wp.synchronize()
        elapsed += time.perf_counter() - start
        error = np.abs(state_in.particle_q.numpy() - reference).max() * 1e3
        if error <= accuracy_mm:
            break
    return {"vbd_ms": elapsed * 1e3, "vbd_error_mm": float(error), "vbd_reached": bool(error <= accuracy_mm)}


def fast_targets(num_steps, seed):
    """(num_steps, 1, 2, 7) grasp targets: each step moves each grasp 2-5 cm and turns it 10-20 degrees
    (random direction and axis), kept within 5 cm and 25 degrees of the start (a step that would leave
    that region goes the other way)."""
    rng = np.random.default_rng(seed)
    poses = np.stack([IDENTITY, IDENTITY]).copy()
    targets = []
    for _ in range(num_steps):
        for g in range(2):
            move = rng.normal(size=3)
            move *= rng.uniform(0.02, 0.05) / np.linalg.norm(move)
            if np.linalg.norm(poses[g, :3] + move) > 0.05:
                move = -move
            if np.linalg.norm(poses[g, :3] + move) > 0.05:  # still out: towards the start
                move = -poses[g, :3] * min(1.0, 0.05 / max(np.linalg.norm(poses[g, :3]), 1e-12))
            poses[g, :3] += move
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            for sign in (1.0, -1.0):
                half = sign * np.radians(rng.uniform(10.0, 20.0)) / 2
                turned = qmult(np.concatenate([[np.cos(half)], np.sin(half) * axis]), poses[g, 3:])
                if 2 * np.arccos(min(1.0, abs(turned[0]))) <= np.radians(25.0):
                    break
            poses[g, 3:] = turned / np.linalg.norm(turned)
        targets.append(poses.copy())
    return np.stack(targets)[:, None]


def bench_fast_motion(presets, device, num_steps, seed, time_budget):
    """Per preset, the fast targets solved without retries and with them: converged counts, solve times."""
    default = SolverSettings() if time_budget is None else SolverSettings(time_budget=time_budget)
    variants = {"no retry": SolverSettings(max_substeps=1, time_budget=None), "retry": default}
    table = []
    for name in presets:
        targets = fast_targets(num_steps, seed)
        for label, settings in variants.items():
            sim = make_sim(name, device, 1, settings)
            sim.solve(np.stack([IDENTITY, IDENTITY])[None])  # settle under gravity
            rows = [sim.solve(target) for target in targets]
            times = np.array([r.wall_time for r in rows]) * 1e3
            failed = [r.message for r in rows if not r.all_converged]
            converged_times = [t for t, r in zip(times, rows, strict=True) if r.all_converged]
            table.append({
                "preset": name, "variant": label, "max_substeps": settings.max_substeps,
                "time_budget_s": settings.time_budget, "solves": len(rows),
                "converged": int(sum(r.all_converged for r in rows)),
                "timed_out": sum("time budget" in m for m in failed),
                "retried": int(sum(r.tries > 1 for r in rows)), "max_tries": int(max(r.tries for r in rows)),
                "median_ms": float(np.median(times)), "p90_ms": float(np.percentile(times, 90)),
                "max_ms": float(times.max()), "max_substeps_used": int(max(r.substeps for r in rows)),
                "max_converged_ms": float(max(converged_times, default=np.nan)),
                "failed_max_ms": float(max((t for t, r in zip(times, rows, strict=True) if not r.all_converged),
                                           default=np.nan)),
                "times_ms": times.tolist(), "converged_flags": [bool(r.all_converged) for r in rows],
                "failure_messages": failed,
            })
    print(f"{'preset':12s} {'variant':9s} {'budget s':>8s} {'conv':>7s} {'retried':>7s} {'timeout':>7s} "
          f"{'med ms':>8s} {'p90 ms':>8s} {'max ms':>8s} {'conv max':>8s} {'fail max':>8s} {'substeps':>8s}")
    for r in table:
        budget = "-" if r["time_budget_s"] is None else f"{r['time_budget_s']:g}"
        print(f"{r['preset']:12s} {r['variant']:9s} {budget:>8s} {r['converged']:3d}/{r['solves']:<3d} "
              f"{r['retried']:7d} {r['timed_out']:7d} {r['median_ms']:8.0f} {r['p90_ms']:8.0f} {r['max_ms']:8.0f} "
              f"{r['max_converged_ms']:8.0f} {r['failed_max_ms']:8.0f} {r['max_substeps_used']:8d}")
    return table


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1])
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--presets", nargs="+", default=list(PRESET_NAMES))
    parser.add_argument("--no-vbd", action="store_true")
    parser.add_argument("--solvers", nargs="+", default=None,
                        help="measure these linear solvers ('all': every one the device has) instead")
    parser.add_argument("--baseline", default=BASELINE, help="the revision to compare with (default: %(default)s)")
    parser.add_argument("--json", default=None, help="write the results here (refused if it exists)")
    parser.add_argument("--fast-motion", action="store_true", help="measure the retry of failed solves instead")
    parser.add_argument("--seed", type=int, default=0, help="--fast-motion: seed of the targets")
    parser.add_argument("--time-budget", type=float, default=None,
                        help="--fast-motion: SolverSettings.time_budget, s (default: the settings' default)")
    args = parser.parse_args()
    wp.config.quiet = True
    wp.init()
    if args.fast_motion:
        table = bench_fast_motion(args.presets, args.device, args.steps, args.seed, args.time_budget)
        if args.json:
            with open(args.json, "x") as f:
                json.dump(table, f, indent=2)
            print(f"wrote {args.json}")
        return
    if args.solvers is None:
        bench_against(args.baseline, args.steps, args.json)
        return
    is_cpu = wp.get_device(args.device).is_cpu
    solvers = args.solvers if args.solvers != ["all"] else (list(LINEAR_SOLVERS) if is_cpu else ["warp_cg"])
    table = []
    for name in args.presets:
        for num_envs in args.num_envs:
            results, tight_states, targets = bench_preset(name, args.device, num_envs, args.steps, solvers)
            if is_cpu and num_envs == 1 and not args.no_vbd:
                best = min(results, key=lambda r: r["median_ms"])
                try:
                    previous = tight_states[-2]
                    best.update(bench_vbd(name, previous, targets[-1, 0], tight_states[-1],
                                          max(best["max_error_mm"], 1e-3)))
                except ImportError:  # newton is an optional benchmark extra
                    best["vbd_ms"] = None
                    print("newton is not installed (pip install newton): VBD column skipped")
            table += results
    header = (f"{'preset':12s} {'dev':6s} {'envs':>5s} {'solver':15s} {'nodes':>6s} {'tets':>6s} {'med ms':>8s} "
              f"{'mean ms':>8s} {'max ms':>8s} {'cpu med':>8s} {'cpu mean':>8s} {'newton':>6s} {'cg':>6s} "
              f"{'resid':>8s} {'err mm':>8s} {'vbd ms':>8s} {'vbd mm':>8s}")
    print(header)
    for r in table:
        vbd_ms = f"{r['vbd_ms']:8.1f}" if r.get("vbd_ms") is not None else f"{'-':>8s}"
        vbd_mm = f"{r['vbd_error_mm']:8.3f}" if r.get("vbd_error_mm") is not None else f"{'-':>8s}"
        print(f"{r['preset']:12s} {r['device']:6s} {r['num_envs']:5d} {r['linear_solver']:15s} {r['nodes']:6d} "
              f"{r['tets']:6d} {r['median_ms']:8.1f} {r['mean_ms']:8.1f} {r['max_ms']:8.1f} "
              f"{r['median_cpu_ms']:8.1f} {r['mean_cpu_ms']:8.1f} "
              f"{r['newton_iterations']:6.2f} {r['cg_iterations']:6.0f} {r['residual']:8.1e} {r['max_error_mm']:8.4f} "
              f"{vbd_ms} {vbd_mm}")
    if args.json:
        with open(args.json, "x") as f:
            json.dump(table, f, indent=2)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
