"""Benchmark the quasi-static soft-body solver: against an older revision, across linear solvers, and its
retries of failed solves.

By default it measures issue 34's ratios: each task sponge at its default pitch (and the slit sponge at
0.02 m) is solved along the bench motion of :mod:`dom_tasks.softbody.benchmark` (one grasp moved 1.5 mm a
control step) by the solver of ``--baseline`` (a ``git archive`` of that revision's ``dom_tasks``) and by
this checkout's, each in its own one-core process, alternately ``--repeats`` times (the solves pooled, so
that a moment of load on a shared machine weighs less). It prints per sponge the median and
mean wall ms per solve of both, the speedup, the mean Newton iterations and the largest node distance
between the two equilibria, then the cost of the coarse sponge against the default one, and writes JSON.

    .venv/bin/python tools/bench_softbody.py [--baseline 931a410] [--steps 30] [--repeats 3] [--json out.json]

``--solvers`` measures instead the linear solvers on the same steps, in this process (median and mean wall
and thread ms per ``solve``, Newton and CG iterations, final residual, the max node distance (mm) to a
tightly converged equilibrium) and, with ``newton`` installed, SolverVBD (dynamic, 10 iterations per
substep) from the same state: the wall time it needs to come as close to the tight equilibrium.

    .venv/bin/python tools/bench_softbody.py --solvers [all | names...] [--device cpu|cuda:0] [--num-envs 1 64]

``--parts`` times instead the parts of a solve one by one on the settled sponge (a ``wp.launch`` against its
replay, energy, gradient, Hessian assembly, Warp's ``svd3`` and ``eig3``, each reusing linear solver's factorisation
and solve) and the first residual of each solve along the bench's steady line and along a turning motion, with
the warm start and with the last solve's response alone (:mod:`dom_tasks.softbody.benchmark_parts`).

    .venv/bin/python tools/bench_softbody.py --parts [--presets slit] [--steps 30]

``--jacobian`` times instead the equilibrium's Jacobian (d node positions / d grasp twists, issue 35) on the
sponge at the end of ``--steps`` steps of the bench motion, with its parts (the equilibrium check, the exact
Hessian's assembly, the factorisation and back-substitutions) and the gap the projected Hessian would leave
(:mod:`dom_tasks.softbody.benchmark_jacobian`).

    .venv/bin/python tools/bench_softbody.py --jacobian [--presets slit] [--steps 30]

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

import numpy as np
import warp as wp

from dom_tasks.softbody.benchmark import PRESET_NAMES, compare, extract_revision
from dom_tasks.softbody.benchmark_jacobian import measure_jacobian
from dom_tasks.softbody.benchmark_parts import measure_parts
from dom_tasks.softbody.benchmark_solvers import bench_fast_motion, bench_preset, bench_vbd
from dom_tasks.softbody.linear_solvers import LINEAR_SOLVERS

BASELINE = "931a410"  # the solver before issue 34
SPONGES = [("slit", 0.01), ("square_hole", 0.01), ("L", 0.01), ("slit", 0.02)]


def bench_against(baseline, steps, repeats, json_path):
    """Issue 34's ratios against revision ``baseline``: prints the table, writes ``json_path``."""
    with tempfile.TemporaryDirectory(prefix="dom-bench-") as work:
        tree = extract_revision(baseline, os.path.join(work, "baseline"))
        comparisons = compare(tree, work, SPONGES, steps, repeats)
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
                  cores=os.cpu_count(), steps=steps, repeats=repeats, coarse_cost=cost, rows=rows)
    if json_path:
        with open(json_path, "x") as f:  # never overwrite a result
            json.dump(report, f, indent=2)
        print(f"wrote {json_path}")


def print_parts(parts):
    """The table of a :class:`~dom_tasks.softbody.benchmark_parts.SolveParts`."""
    print(f"{parts.preset} ({parts.num_nodes} nodes, {parts.num_tets} tets), one core, ms per call (median)")
    for name, ms in parts.times.items():
        print(f"  {name:34s} {ms:8.3f}")
    for label, residuals in parts.first_residuals.items():
        print(f"  first residual of a solve, {label}: median {np.median(residuals[3:]):.1e} "
              f"(solves 4-{len(residuals)})")


def print_fast_motion(table):
    """The table of ``bench_fast_motion``'s rows."""
    print(f"{'preset':12s} {'variant':9s} {'budget s':>8s} {'conv':>7s} {'retried':>7s} {'timeout':>7s} "
          f"{'med ms':>8s} {'p90 ms':>8s} {'max ms':>8s} {'conv max':>8s} {'fail max':>8s} {'substeps':>8s}")
    for r in table:
        budget = "-" if r["time_budget_s"] is None else f"{r['time_budget_s']:g}"
        print(f"{r['preset']:12s} {r['variant']:9s} {budget:>8s} {r['converged']:3d}/{r['solves']:<3d} "
              f"{r['retried']:7d} {r['timed_out']:7d} {r['median_ms']:8.0f} {r['p90_ms']:8.0f} {r['max_ms']:8.0f} "
              f"{r['max_converged_ms']:8.0f} {r['failed_max_ms']:8.0f} {r['max_substeps_used']:8d}")


def print_jacobian(rows) -> None:
    print(f"{'preset':12s} {'nodes':>6s} {'tets':>6s} {'total ms':>9s} {'gradient':>9s} {'assembly':>9s} "
          f"{'factor+solve':>12s} {'projected gap':>13s}")
    for r in rows:
        print(f"{r.preset:12s} {r.num_nodes:6d} {r.num_tets:6d} {r.total:9.1f} {r.gradient:9.1f} {r.assembly:9.1f} "
              f"{r.factor_and_solve:12.1f} {r.projected_gap:13.2e}")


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
    parser.add_argument("--repeats", type=int, default=3,
                        help="runs of each revision, alternating, their solves pooled (default: %(default)s)")
    parser.add_argument("--json", default=None, help="write the results here (refused if it exists)")
    parser.add_argument("--fast-motion", action="store_true", help="measure the retry of failed solves instead")
    parser.add_argument("--parts", action="store_true", help="time the parts of a solve instead")
    parser.add_argument("--jacobian", action="store_true", help="time the equilibrium's Jacobian instead")
    parser.add_argument("--seed", type=int, default=0, help="--fast-motion: seed of the targets")
    parser.add_argument("--time-budget", type=float, default=None,
                        help="--fast-motion: SolverSettings.time_budget, s (default: the settings' default)")
    args = parser.parse_args()
    wp.config.quiet = True
    wp.init()
    if args.parts:
        for name in args.presets:
            print_parts(measure_parts(name, args.steps))
        return
    if args.jacobian:
        print_jacobian([measure_jacobian(name, args.steps) for name in args.presets])
        return
    if args.fast_motion:
        table = bench_fast_motion(args.presets, args.device, args.steps, args.seed, args.time_budget)
        print_fast_motion(table)
        if args.json:
            with open(args.json, "x") as f:
                json.dump(table, f, indent=2)
            print(f"wrote {args.json}")
        return
    if args.solvers is None:
        bench_against(args.baseline, args.steps, args.repeats, args.json)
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
