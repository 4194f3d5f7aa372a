"""The parts of a solve, timed one by one on a settled sponge: what ``tools/bench_softbody.py --parts`` prints.

:func:`measure_parts` returns, in ms: a ``wp.launch`` of a five-argument kernel against the replay of its record
(:class:`~dom_tasks.softbody.launcher.Launcher`); the potential's energy, gradient and Hessian assembly; Warp's
``svd3`` and ``eig3`` over the mesh's tets (the most of the Hessian's cost); each reusing linear solver's
factorisation and solve of the sponge's Hessian; and the first force residual of every solve (after the warm
start) along two motions, each with the warm start as it is and with the last solve's response alone (first
order): the solve bench's steady line (:func:`~dom_tasks.softbody.benchmark.grasp_targets`, where the warm start
is second order) and a turning motion (:func:`~dom_tasks.softbody.benchmark.turning_targets`, where it fits the
new motion to the window of the last solves).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
import warp as wp

from dom_tasks.softbody import elastic_kernels as ek
from dom_tasks.softbody import node_kernels as nk
from dom_tasks.softbody.benchmark import IDENTITY, grasp_targets, turning_targets
from dom_tasks.softbody.benchmark_solvers import make_sim
from dom_tasks.softbody.launcher import HostArray, Launcher
from dom_tasks.softbody.linear_solvers import cholmod_available, make_linear_solver
from dom_tasks.softbody.settings import SolverSettings
from dom_tasks.softbody.sim import SoftBodySim


class SolveParts(NamedTuple):
    """ms per call of each part (``times``, by name) and the first residual of each bench-motion solve.

    Attributes:
        preset, num_nodes, num_tets: the sponge.
        times: part name -> ms per call (median of ``repeats``).
        first_residuals: "<motion>, <warm start>" -> (steps,) the relative force residual after the warm start
            of each solve of the motion ("steady line" or "turning"; "warm start" as it is, or "last solve
            only").
    """

    preset: str
    num_nodes: int
    num_tets: int
    times: dict[str, float]
    first_residuals: dict[str, np.ndarray]


@wp.kernel
def _svd_kernel(x: wp.array(dtype=wp.vec3d), tets: wp.array(dtype=wp.vec4i), dm_inv: wp.array(dtype=wp.mat33d),
                out: wp.array(dtype=wp.float64)):
    t = wp.tid()
    u = wp.mat33d()
    s = wp.vec3d()
    v = wp.mat33d()
    wp.svd3(ek.deformation_gradient(x, 0, tets[t], dm_inv[t]), u, s, v)
    out[t] = s[0] + u[0, 1] + v[1, 2]


@wp.kernel
def _eig_kernel(x: wp.array(dtype=wp.vec3d), tets: wp.array(dtype=wp.vec4i), dm_inv: wp.array(dtype=wp.mat33d),
                out: wp.array(dtype=wp.float64)):
    t = wp.tid()
    f = ek.deformation_gradient(x, 0, tets[t], dm_inv[t])
    evec, evals = wp.eig3(wp.transpose(f) * f)
    out[t] = evals[0] + evec[0, 1]


def measure_parts(preset: str = "slit", steps: int = 20, repeats: int = 20) -> SolveParts:
    """Time the parts of ``preset``'s solves (one env, CPU, default pitch); see the module docstring."""
    wp.config.quiet = True
    wp.init()
    sim = settled_sim(preset)
    model, potential = sim.solver.model, sim.solver.potential
    x, step = sim.state.node_positions, sim.solver.buffers.step
    small = wp.zeros(16, dtype=wp.vec3d)
    alpha = HostArray(1, wp.float64, "cpu", fill=1.0)
    replay = Launcher("cpu")
    arguments = [small, small, alpha.array, 16, small]
    out = wp.zeros(model.num_tets, dtype=wp.float64)
    parts = {
        "wp.launch (5 arguments)": lambda: wp.launch(nk.line_step_kernel, 16, inputs=arguments),
        "replayed launch (5 arguments)": lambda: replay(nk.line_step_kernel, 16, arguments),
        "energy": lambda: potential.energy(x),
        "gradient": lambda: potential.evaluate_gradient(x),
        "Hessian assembly": lambda: potential.evaluate_hessian(x, step),
        "svd3 over the tets": lambda: wp.launch(_svd_kernel, model.num_tets, inputs=[x, model.tets, model.dm_inv, out]),
        "eig3 over the tets": lambda: wp.launch(_eig_kernel, model.num_tets, inputs=[x, model.tets, model.dm_inv, out]),
    }
    times = {name: median_ms(part, repeats) for name, part in parts.items()}
    potential.evaluate_hessian(x, step)
    matrix = model.pattern.matrix
    rhs = wp.array(np.random.default_rng(0).normal(size=(model.num_nodes, 3)), dtype=wp.vec3d)
    solution = wp.zeros_like(x)
    for name in ("scipy_reused_lu", *(("cholmod_reused",) if cholmod_available() else ())):
        solver = make_linear_solver(name, "cpu", 1)
        times[f"{name} factorisation"] = median_ms(lambda s=solver: s.factorize(matrix), max(3, repeats // 4))
        times[f"{name} solve"] = median_ms(lambda s=solver: s.solve(matrix, rhs, solution, 1e-8), repeats)
    residuals = {f"{motion}, {label}": _first_residuals(preset, targets(1, steps), whole)
                 for motion, targets in (("steady line", grasp_targets), ("turning", turning_targets))
                 for label, whole in (("warm start", True), ("last solve only", False))}
    return SolveParts(preset, model.num_nodes, model.num_tets, times, residuals)


def settled_sim(preset: str) -> SoftBodySim:
    """A one-env CPU sim of ``preset`` (no time budget) settled under gravity with the grasps at rest."""
    sim = make_sim(preset, "cpu", 1, SolverSettings(time_budget=None))
    sim.solve(np.stack([IDENTITY, IDENTITY])[None])
    return sim


def median_ms(part, repeats: int) -> float:
    """The median wall ms of ``repeats`` calls of ``part()``, after one call not timed."""
    part()  # loads, records, allocates once
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        part()
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def _first_residuals(preset: str, targets: np.ndarray, whole: bool) -> np.ndarray:
    """The relative force residual at each solve's start along ``targets`` (steps, 1, 2, 7): the warm start
    (``whole``: as it is, else with the last solve's response alone) applied to a copy of the state (the solve
    itself then runs as always)."""
    sim = settled_sim(preset)
    solver = sim.solver
    model, potential, warm = solver.model, solver.potential, solver.warm_start
    guess, scratch = wp.zeros_like(sim.state.node_positions), wp.zeros_like(sim.state.node_positions)
    first = []
    for target in targets:
        count = warm.count
        if not whole:
            warm.count = min(count, 1)
        motion = model.grasps.node_positions(target) - model.grasps.node_positions(sim.grasp_poses)
        wp.copy(guess, sim.state.node_positions)
        warm.apply(potential, guess, motion, scratch)
        warm.count = count
        potential.evaluate_gradient(guess)
        first.append(float(potential.residuals()[0]))
        sim.solve(target)
    return np.array(first)
