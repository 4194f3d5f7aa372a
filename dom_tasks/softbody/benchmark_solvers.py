"""The soft-body benchmark's comparisons within one revision: the linear solvers on the bench motion (with
Newton's VBD beside them where ``newton`` is installed), and the retries of failed solves on fast motions.
``tools/bench_softbody.py --solvers`` and ``--fast-motion`` print them; see that tool's docstring for what each
column means.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp
from transforms3d.quaternions import qmult  # wxyz, as dom's poses

from dom_tasks.softbody.benchmark import IDENTITY, grasp_regions, grasp_targets, make_sponge
from dom_tasks.softbody.settings import SolverSettings
from dom_tasks.softbody.sim import SoftBodySim


def make_sim(name, device, num_envs, settings):
    mesh = make_sponge(name, 0.01)
    sim = SoftBodySim(mesh, device=device, num_envs=num_envs, settings=settings)
    for nodes in grasp_regions(name, mesh):
        sim.add_grasp(nodes, IDENTITY)
    return sim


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
    return table
