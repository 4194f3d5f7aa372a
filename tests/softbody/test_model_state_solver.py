"""The model / state / control / solver pieces: states copy, assign and reset env by env; a solve depends
only on the state it is given; the SoftBodySim facade and the pieces used directly agree exactly."""

import numpy as np
import pytest

from dom_tasks.softbody import (
    QuasiStaticSolver,
    SoftBodyControl,
    SoftBodyModel,
    SoftBodySim,
    SolverSettings,
    TablePlane,
    voxel_sponge,
)

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
MESH = voxel_sponge((0.12, 0.04, 0.03), 0.01)
LEFT, RIGHT = MESH.end_nodes(axis=0, side=-1, width=0.015), MESH.end_nodes(axis=0, side=+1, width=0.015)
TABLE = (TablePlane(float(MESH.vertices[:, 2].min()) - 0.002),)


def pieces(num_envs=1, settings=None):
    model = SoftBodyModel(MESH, num_envs=num_envs, obstacles=TABLE)
    state = model.state()
    model.add_grasp(LEFT, IDENTITY, state)
    model.add_grasp(RIGHT, IDENTITY, state)
    return model, state, QuasiStaticSolver(model, settings)


def targets(num_envs, steps=3):
    """(steps, num_envs, 2, 7): the right grasp pulls, lifts and turns about x, further in later envs."""
    out = np.tile(np.stack([IDENTITY, IDENTITY]), (steps, num_envs, 1, 1))
    for s in range(steps):
        for e in range(num_envs):
            angle = 0.1 * (s + 1) * (1 + e)
            out[s, e, 1, :3] = 0.003 * (s + 1) * (1 + e) * np.array([0.8, 0.0, 0.6])
            out[s, e, 1, 3:] = [np.cos(angle / 2), np.sin(angle / 2), 0.0, 0.0]
    return out


def solve(solver, state, target):
    status = solver.solve(state, SoftBodyControl(target))
    assert status.all_converged, status.message
    return status


def test_a_copy_is_independent_of_the_original():
    model, state, solver = pieces()
    solve(solver, state, targets(1)[0])
    positions, poses = state.positions(), state.grasp_poses.copy()
    branch = state.copy()
    np.testing.assert_array_equal(branch.positions(), positions)
    np.testing.assert_array_equal(branch.grasp_poses, poses)
    branch.set_positions(positions + 0.01)
    branch.grasp_poses[0, 1, 0] += 0.05
    np.testing.assert_array_equal(state.positions(), positions)
    np.testing.assert_array_equal(state.grasp_poses, poses)
    solver.forget()
    solve(solver, branch, targets(1)[1])  # a solve of the copy leaves the original alone too
    np.testing.assert_array_equal(state.positions(), positions)


def test_assign_copies_values_in_place_and_shares_no_arrays():
    model, state, solver = pieces()
    other = model.state()
    solve(solver, state, targets(1)[0])
    live = other.node_positions
    other.assign(state)
    assert other.node_positions is live  # views of the target stay live
    np.testing.assert_array_equal(other.positions(), state.positions())
    np.testing.assert_array_equal(other.grasp_poses, state.grasp_poses)
    expected = state.positions()
    state.set_positions(expected + 0.01)
    state.grasp_poses[0, 0, 0] = 1.0
    np.testing.assert_array_equal(other.positions(), expected)
    assert other.grasp_poses[0, 0, 0] == 0.0
    with pytest.raises(ValueError, match="same model"):
        other.assign(pieces()[1])


def test_reset_of_one_env_restores_rest_and_initial_grasps_and_keeps_the_other():
    model, state, solver = pieces(num_envs=2)
    for target in targets(2):
        solve(solver, state, target)
    deformed, poses = state.positions(), state.grasp_poses.copy()
    assert np.abs(deformed - MESH.vertices).max(axis=(1, 2)).min() > 1e-3  # both envs moved
    state.reset([0])
    x = state.positions()
    np.testing.assert_array_equal(x[0], model.rest_positions)
    np.testing.assert_array_equal(state.grasp_poses[0], np.stack([IDENTITY, IDENTITY]))
    np.testing.assert_array_equal(x[1], deformed[1])
    np.testing.assert_array_equal(state.grasp_poses[1], poses[1])


def test_a_solve_depends_only_on_the_state_it_is_given():
    model, state, solver = pieces(num_envs=2)
    solve(solver, state, targets(2)[0])
    branch = state.copy()
    solver.forget()  # from here on, no factorisation or warm start from before the copy
    steps = targets(2)[1:]
    for target in steps:
        solve(solver, state, target)
    # the same solver, told to forget again, and a fresh solver both repeat the trajectory exactly from the copy
    for again in (solver, QuasiStaticSolver(model)):
        again.forget()
        replay = branch.copy()
        for target in steps:
            solve(again, replay, target)
        np.testing.assert_array_equal(replay.positions(), state.positions())
        np.testing.assert_array_equal(replay.grasp_poses, state.grasp_poses)


@pytest.mark.parametrize("linear_solver", ["scipy_reused_lu", "scipy_cg"])
def test_facade_and_pieces_give_identical_results(linear_solver):
    settings = SolverSettings(linear_solver=linear_solver)
    sim = SoftBodySim(MESH, num_envs=2, obstacles=TABLE, settings=settings)
    sim.add_grasp(LEFT, IDENTITY)
    sim.add_grasp(RIGHT, IDENTITY)
    model, state, solver = pieces(num_envs=2, settings=settings)
    for target in targets(2):
        facade_status = sim.solve(target)
        status = solve(solver, state, target)
        np.testing.assert_array_equal(sim.positions, state.positions())
        np.testing.assert_array_equal(facade_status.residual, status.residual)
        assert (facade_status.iterations, facade_status.linear_iterations) == (status.iterations,
                                                                             status.linear_iterations)
    np.testing.assert_array_equal(sim.energy().total, solver.potential.energy(state.node_positions)[0].total)
    np.testing.assert_array_equal(sim.grasp_forces(), solver.potential.grasp_forces(state.node_positions))


def test_a_grasp_added_later_becomes_a_state_column_and_the_solver_follows_it():
    model, state, solver = pieces()
    solve(solver, state, targets(1)[0])
    middle = np.setdiff1d(MESH.end_nodes(axis=0, side=-1, width=0.065), MESH.end_nodes(axis=0, side=-1, width=0.045))
    held = state.positions()[0, middle]
    pose = IDENTITY.copy()
    pose[2] = 0.01
    assert model.add_grasp(middle, pose, state) == 2 and model.num_grasps == 3
    np.testing.assert_array_equal(state.grasp_poses[0, 2], pose)
    target = np.concatenate([targets(1)[0], pose[None, None]], axis=1)
    target[0, 2, 2] += 0.004
    solve(solver, state, target)
    np.testing.assert_allclose(state.positions()[0, middle], held + [0.0, 0.0, 0.004], atol=1e-9)
    with pytest.raises(ValueError, match="another model"):
        solver.solve(pieces()[1], SoftBodyControl(target))
