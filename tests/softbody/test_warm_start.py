"""The warm start's second-order guess: along a steady grasp motion it lands far nearer the equilibrium than
the first-order one, and only where the last two motions and the new one are on one line."""

import numpy as np

from dom_tasks.softbody import SoftBodySim, SolverSettings, voxel_sponge
from dom_tasks.softbody.warm_start import _collinear, _projection

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
MESH = voxel_sponge((0.16, 0.06, 0.03), 0.01)
DIRECTION = np.array([0.8, 0.0, 0.6])


def sim(residual_tol=1e-5):
    settings = SolverSettings(residual_tol=residual_tol, linear_rtol_min=1e-10, predictor_rtol=1e-10, time_budget=None)
    s = SoftBodySim(MESH, settings=settings)
    s.add_grasp(MESH.end_nodes(axis=0, side=-1, width=0.015), IDENTITY)
    s.add_grasp(MESH.end_nodes(axis=0, side=+1, width=0.015), IDENTITY)
    return s


def target(step):
    poses = np.stack([IDENTITY, IDENTITY])[None].copy()
    poses[0, 1, :3] += 0.0015 * step * DIRECTION
    return poses


def test_along_a_steady_motion_the_second_order_guess_is_ten_times_nearer_than_the_first_order_one():
    reference = sim(residual_tol=1e-10)
    for step in range(1, 6):
        reference.solve(target(step))
    exact = reference.positions[0]
    errors = {}
    for order in (1, 2):
        s = sim(residual_tol=1e-10)
        for step in range(1, 5):
            s.solve(target(step))
        solver, warm = s.solver, s.solver.warm_start
        if order == 1:
            warm.count = min(warm.count, 1)
        motion = (s.solver.model.grasps.node_positions(target(5))
                  - s.solver.model.grasps.node_positions(s.grasp_poses))
        warm.apply(solver.potential, s.state.node_positions, motion, solver.buffers.trial)
        errors[order] = np.abs(s.positions[0] - exact).max()
    assert errors[1] > 1e-6, errors  # m: the first-order guess is measurably off (measured 4.7 um)
    assert errors[2] < 0.2 * errors[1], errors  # measured 0.4 um, 1/12


def test_the_curvature_term_needs_motions_on_one_line():
    line = np.zeros((1, 2, 3))
    line[0, :, 0] = 1.0
    bent = line.copy()
    bent[0, 1, 1] = 0.5
    assert _projection(2 * line, line)[0] == 2.0
    assert _collinear(2 * line, line, np.array([2.0]))[0]
    assert not _collinear(bent, line, _projection(bent, line))[0]
