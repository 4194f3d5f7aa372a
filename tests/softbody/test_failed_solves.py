"""Nothing silent in a failed solve (issue 16): a solve that fails is retried from the state before it with
more sub-steps, within ``SolverSettings.max_substeps`` and ``time_budget``; a solve that still fails leaves
the state exactly as it was (node positions and grasp poses byte for byte) and says why; the time budget
ends a solve between Newton steps; the fault injection makes chosen solves fail without touching anything."""

import dataclasses

import numpy as np
import pytest

from dom_tasks.softbody import SoftBodySim, SolverSettings, voxel_sponge
from dom_tasks.softbody import solver as solver_module

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
MESH = voxel_sponge((0.12, 0.04, 0.03), 0.01)
# Sub-step limits this loose make the first try move the grasps in one sub-step, too far for fast_target()
# with 8 Newton iterations per sub-step.
COARSE = dict(max_substep_motion=100.0, max_substep_rotation=100.0, max_iterations=8)


def two_grasp_sim(num_envs=1, **settings):
    sim = SoftBodySim(MESH, num_envs=num_envs, settings=SolverSettings(**settings))
    sim.add_grasp(MESH.end_nodes(axis=0, side=-1, width=0.015), IDENTITY)
    sim.add_grasp(MESH.end_nodes(axis=0, side=+1, width=0.015), IDENTITY)
    return sim


def turned(angle, axis=(1.0, 0.0, 0.0)):
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * np.asarray(axis)])


def fast_target(num_envs=1, scale=1.0):
    """The right grasp pulled, lifted and turned about the sponge's axis: fast (one solve), but feasible."""
    target = np.tile(np.stack([IDENTITY, IDENTITY]), (num_envs, 1, 1))
    target[:, 1, :3] = scale * np.array([0.03, 0.0, 0.03])
    target[:, 1, 3:] = turned(scale * np.radians(60.0))
    return target


def snapshot(sim):
    return sim.positions.tobytes(), sim.grasp_poses.tobytes()


def test_a_solve_that_fails_in_one_sub_step_converges_when_retried_with_more():
    without_retry = two_grasp_sim(max_substeps=1, **COARSE)  # as the solver was: one try
    failed = without_retry.solve(fast_target())
    assert not failed.all_converged and failed.substeps == 1 and failed.tries == 1, failed
    sim = two_grasp_sim(**COARSE)
    status = sim.solve(fast_target())
    assert status.all_converged, status.message
    assert status.tries > 1 and status.substeps == 2 ** (status.tries - 1) and status.message == ""
    np.testing.assert_allclose(sim.grasp_poses, fast_target(), atol=1e-12)
    reference = two_grasp_sim()  # the default sub-steps, which need no retry here
    assert reference.solve(fast_target()).tries == 1
    np.testing.assert_allclose(sim.positions, reference.positions, atol=1e-4)


def test_a_solve_that_still_fails_leaves_state_and_poses_byte_identical_and_reports_every_try():
    sim = two_grasp_sim(**COARSE)
    small = fast_target(scale=0.02)
    assert sim.solve(small).all_converged  # a converged solve first: the next one starts with a warm start
    sim.solver.settings = dataclasses.replace(sim.settings, max_iterations=2, max_substeps=4)
    before = snapshot(sim)
    status = sim.solve(fast_target())
    assert not status.converged[0] and status.tries == 3 and status.substeps == 4
    assert status.message.startswith("try 1 (1 sub-steps): sub-step 1/1: ")
    assert "try 3 (4 sub-steps): sub-step" in status.message
    assert snapshot(sim) == before
    # and the solver goes on from there as from any state
    assert sim.solve(small).all_converged


def test_retries_run_only_for_the_envs_that_failed():
    sim = two_grasp_sim(num_envs=2, **COARSE)
    target = np.concatenate([fast_target(scale=0.1), fast_target()])
    status = sim.solve(target)
    assert status.converged.all() and status.tries > 1, status.message
    single = two_grasp_sim(**COARSE)
    assert single.solve(target[:1]).tries == 1
    np.testing.assert_allclose(sim.positions[0], single.positions[0], atol=1e-6)


def test_the_time_budget_ends_a_solve_leaving_the_state_as_it_was():
    sim = two_grasp_sim(time_budget=1e-9)
    before = snapshot(sim)
    status = sim.solve(fast_target())
    assert not status.converged[0] and status.tries == 1  # no retry once the time is spent
    assert "time budget of 1e-09 s exceeded" in status.message
    assert snapshot(sim) == before


def test_the_time_budget_is_checked_before_every_newton_step(monkeypatch):
    clock = {"now": 0.0}

    def tick():  # every reading of the clock is one second later
        clock["now"] += 1.0
        return clock["now"]

    monkeypatch.setattr(solver_module.time, "perf_counter", tick)
    sim = two_grasp_sim(time_budget=4.5)
    status = sim.solve(fast_target())
    assert not status.converged[0] and "time budget of 4.5 s exceeded" in status.message
    assert 1 <= status.iterations <= 4  # cut after a few Newton steps, not at the end of the solve


def test_the_time_budget_bounds_a_slow_solve_in_real_time():
    sim = two_grasp_sim(time_budget=0.05, max_iterations=200, max_substeps=2 ** 20)
    status = sim.solve(fast_target(scale=2.0))
    assert not status.converged[0] and "time budget of 0.05 s exceeded" in status.message
    assert status.wall_time < 1.0


def test_injected_failures_fail_the_chosen_solves_without_touching_anything():
    sim = two_grasp_sim(fail_after=1)
    assert sim.solve(fast_target(scale=0.1)).all_converged
    before = snapshot(sim)
    status = sim.solve(fast_target(scale=0.2))
    assert not status.converged.any() and status.message.startswith("injected failure") and status.tries == 0
    assert snapshot(sim) == before
    assert sim.solve(fast_target(scale=0.2)).all_converged  # fail_count=1: only solve 2 failed
    sim.solver.inject_failure(after=1, count=None)  # relative to now, and for good
    assert sim.solve(fast_target(scale=0.3)).all_converged
    assert all(not sim.solve(fast_target(scale=0.3)).all_converged for _ in range(3))
    assert sim.solver.solve_count == 7 and sim.settings.fail_after == 4 and sim.settings.fail_count is None


def test_an_injected_failure_leaves_the_next_solves_as_without_it():
    plain, injected = two_grasp_sim(), two_grasp_sim(fail_after=1)
    for sim in (plain, injected):
        sim.solve(fast_target(scale=0.1))
    assert not injected.solve(fast_target(scale=0.2)).all_converged
    for scale in (0.2, 0.3):
        plain.solve(fast_target(scale=scale))
        injected.solve(fast_target(scale=scale))
    assert plain.positions.tobytes() == injected.positions.tobytes()


def test_defaults_and_settings_checks():
    settings = SolverSettings()
    assert settings.fail_after is None and not settings.injects_failure(10 ** 9)
    assert settings.max_substeps >= 1 and settings.time_budget > 0 and not settings.signed_rotations
    for bad in (dict(max_substeps=0), dict(max_substeps=2.5), dict(time_budget=0.0), dict(time_budget=np.nan),
                dict(time_budget=np.inf), dict(fail_after=-1), dict(fail_count=0), dict(max_iterations=2.5),
                dict(max_linear_iterations=0), dict(residual_tol=1.0), dict(max_substep_motion=np.nan)):
        with pytest.raises(ValueError, match=next(iter(bad))):
            SolverSettings(**bad)
    assert dataclasses.replace(settings, time_budget=None).time_budget is None
