"""Overload cases (2x pull, 50 % compression, 180 degree twist), failure handling, batching over envs,
input validation and the output views."""

import numpy as np
import pytest
import torch
import warp as wp

from dom_tasks.softbody import SoftBodySim, SolverSettings, voxel_sponge
from dom_tasks.softbody.mesh import signed_volumes

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
MESH = voxel_sponge((0.20, 0.06, 0.04), 0.01)


def two_grasp_sim(num_envs=1, settings=None):
    sim = SoftBodySim(MESH, num_envs=num_envs, settings=settings)
    sim.add_grasp(MESH.end_nodes(axis=0, side=-1, width=0.015), IDENTITY)
    sim.add_grasp(MESH.end_nodes(axis=0, side=+1, width=0.015), IDENTITY)
    return sim


def overload_target(case):
    target = np.stack([IDENTITY, IDENTITY])[None].copy()
    if case == "pull 2x":
        target[0, 0, 0], target[0, 1, 0] = -0.10, 0.10
    elif case == "compress 50%":
        target[0, 0, 0], target[0, 1, 0] = 0.05, -0.05
    else:  # one grasp turned 180 degrees about the bar's axis
        target[0, 1, 3:] = [0.0, 1.0, 0.0, 0.0]
    return target


@pytest.mark.parametrize("case", ["pull 2x", "compress 50%", "twist 180"])
def test_overload_keeps_tets_positive_energy_finite_and_reports_status(case):
    # one try and no clock: these overloads in one solve take seconds (near the default time budget on a busy
    # machine); retries and the budget are tested in test_failed_solves.py
    sim = two_grasp_sim(settings=SolverSettings(max_substeps=1, time_budget=None))
    before = sim.positions
    status = sim.solve(overload_target(case))
    assert status.wall_time < 60.0
    x = sim.positions[0]
    assert np.all(np.isfinite(x)) and np.isfinite(sim.energy().total[0])
    volumes = signed_volumes(x, MESH.tets) / MESH.rest_volumes()
    assert volumes.min() > 0 and volumes.min() == pytest.approx(status.min_volume_ratio[0], rel=1e-9)
    if status.all_converged:
        assert status.residual[0] <= sim.settings.residual_tol and status.message == ""
        np.testing.assert_allclose(sim.grasp_poses, overload_target(case), atol=1e-12)
    else:  # reported, and the previous state kept
        assert status.message
        np.testing.assert_array_equal(x, before[0])
    if case != "compress 50%":  # pulling and twisting must converge; compression may crease (reported)
        assert status.all_converged, status.message
        assert status.substeps > 1


def test_failed_solve_keeps_the_previous_state_and_poses():
    sim = two_grasp_sim(settings=SolverSettings(max_iterations=1))
    before, poses = sim.positions, sim.grasp_poses
    status = sim.solve(overload_target("pull 2x"))
    assert not status.all_converged and "not converged" in status.message
    np.testing.assert_array_equal(sim.positions, before)
    np.testing.assert_array_equal(sim.grasp_poses, poses)


def test_envs_are_independent_and_match_single_env_solves():
    offsets = [0.0, 0.002, -0.004]
    batch = two_grasp_sim(num_envs=3)
    target = np.tile(np.stack([IDENTITY, IDENTITY]), (3, 1, 1))
    target[:, 1, 0] = offsets
    target[:, 1, 2] = 0.001
    assert batch.solve(target).all_converged
    for env in range(len(offsets)):
        single = two_grasp_sim()
        assert single.solve(target[env:env + 1]).all_converged
        np.testing.assert_allclose(batch.positions[env], single.positions[0], atol=2e-7)


def test_views_and_outputs_have_the_documented_shapes():
    sim = two_grasp_sim(num_envs=2)
    sim.solve(np.tile(np.stack([IDENTITY, IDENTITY]), (2, 1, 1)))
    view = sim.positions_torch()
    assert view.shape == (2, MESH.num_nodes, 3) and view.dtype == torch.float64
    assert sim.positions_warp.shape == (2, MESH.num_nodes)
    np.testing.assert_array_equal(view.numpy(), sim.positions)
    shifted = sim.positions + 0.01
    sim.set_positions(shifted)
    np.testing.assert_array_equal(view.numpy(), shifted)  # zero-copy: the view follows the state
    assert sim.surface_vertices().shape == (2, len(MESH.surface_node_ids), 3)
    assert sim.energy().total.shape == (2,)
    assert sim.grasp_forces().shape == (2, 2, 3)
    sim.reset()
    np.testing.assert_allclose(sim.positions[1], MESH.vertices, atol=1e-7)


def test_bad_input_raises_value_error():
    sim = two_grasp_sim()
    with pytest.raises(ValueError, match="shape"):
        sim.solve(np.zeros((1, 3, 7)))
    bad = np.stack([IDENTITY, IDENTITY])[None].copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        sim.solve(bad)
    with pytest.raises(ValueError, match="another grasp"):
        sim.add_grasp(MESH.end_nodes(axis=0, side=-1, width=0.015), IDENTITY)
    with pytest.raises(ValueError):
        SoftBodySim(MESH, num_envs=0)
    with pytest.raises(ValueError, match="linear solver"):
        SoftBodySim(MESH, settings=SolverSettings(linear_solver="magic"))
    assert wp.get_device(sim.device).is_cpu
