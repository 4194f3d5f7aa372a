"""The reusing CPU solvers (one SuperLU or CHOLMOD factorisation reused over Newton and control steps, warm
starts extrapolated from the last steps) reach the same equilibria as full Newton with a fresh CG solve of every
step, along a control sequence that drags the sponge over the table."""

import numpy as np
import pytest

from dom_tasks.softbody import SoftBodySim, SolverSettings, TablePlane, voxel_sponge
from dom_tasks.softbody.linear_solvers import cholmod_available

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
MESH = voxel_sponge((0.16, 0.06, 0.03), 0.01)
TABLE = MESH.vertices[:, 2].min() - 0.002  # m: the sponge starts 2 mm above the table


def trajectory(linear_solver):
    sim = SoftBodySim(MESH, obstacles=(TablePlane(TABLE),), settings=SolverSettings(linear_solver=linear_solver))
    sim.add_grasp(MESH.end_nodes(axis=0, side=-1, width=0.015), IDENTITY)
    sim.add_grasp(MESH.end_nodes(axis=0, side=+1, width=0.015), IDENTITY)
    target = np.stack([IDENTITY, IDENTITY])[None].copy()
    states = []
    for step in range(12):  # 1.5 mm per step: stretch and lift one end, then press it down onto the table
        target[0, 1, :3] += 0.0015 * (np.array([0.8, 0.0, 0.6]) if step < 6 else np.array([0.0, 0.3, -1.0]))
        status = sim.solve(target)
        assert status.all_converged, status.message
        assert status.residual[0] <= sim.settings.residual_tol
        states.append(sim.positions[0])
    return np.array(states), sim.energy().contact[0]


@pytest.mark.parametrize("linear_solver", [
    "scipy_reused_lu",
    pytest.param("cholmod_reused", marks=pytest.mark.skipif(not cholmod_available(), reason="no scikit-sparse"))])
def test_reused_factorization_matches_full_newton_along_a_control_sequence(linear_solver):
    (reused, contact_energy), (full, _) = trajectory(linear_solver), trajectory("scipy_cg")
    assert contact_energy > 0  # the sponge was pressed onto the table
    motion = np.abs(full - MESH.vertices).max()
    assert np.abs(reused - full).max() < 1e-4 * motion
