"""The tasks' deformation Jacobians d features / d q (issue 35, :mod:`dom_tasks.tasks.feature_jacobian`): the
arms' TCP Jacobians against their forward kinematics, the batched env's against central differences of its
own steps (its arms are their kinematics, so that is exact) on all three tasks, the ManiSkill env's against
the batched env's at the same state, after reset, steps and a state restore, and the refusals."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.error import ResetNeeded

from dom_tasks.agents import flat_qpos
from dom_tasks.batched import BatchedSpongeEnv
from dom_tasks.batched.kinematics import DualArmKinematics, pose_error
from dom_tasks.envs import TASK_IDS

STATE = dict(obs_mode="state", sim_backend="physx_cpu", render_backend="none")
ACTION = 0.03 * np.sin(np.arange(12) + 1.0)  # rad/s: every joint moves
FD_AGREEMENT = 1e-2
"""The issue's bound on the relative (Frobenius) gap to central differences; measured 2-3e-8 on the three tasks
after three steps (docs/softbody.md)."""


def tight(sim) -> None:
    """Solve ``sim`` to 1e-11 where it stands, and keep that tolerance: central differences of its equilibria
    are then exact to ~1e-8."""
    sim.solver.settings = replace(sim.solver.settings, residual_tol=1e-11, linear_rtol_min=1e-11,
                                  predictor_rtol=1e-11, time_budget=None)
    assert sim.solve(sim.grasp_poses).all_converged


def central_differences(env: BatchedSpongeEnv, h: float = 1e-4) -> torch.Tensor:
    """(E, 3 R, 12) central differences of the ROI features (float64, from the FEM's positions) along each
    joint, each solve from the env's state (put back after)."""
    sim, q = env.sim, env.arms.q.clone()
    start = sim.state.copy()
    points, roi = env.geometry.material_points, env.task_core.roi
    columns = []
    for joint in range(12):
        ends = []
        for sign in (1.0, -1.0):
            sim.state.assign(start)
            sim.solver.forget()
            moved = q.clone()
            moved[:, joint] += sign * h
            assert sim.solve(env.arms.kinematics.tcp_poses(moved).cpu().numpy()).all_converged
            ends.append(points.positions(sim.positions)[:, roi].reshape(env.num_envs, -1))
        columns.append((ends[0] - ends[1]) / (2 * h))
    sim.state.assign(start)
    sim.solver.forget()
    return torch.from_numpy(np.stack(columns, axis=-1))


def relative(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(np.asarray(b)))


def test_tcp_jacobians_match_central_differences_and_are_block_diagonal():
    """Each arm's 6 x 6 geometric Jacobian (TCP linear velocity, then angular, world frame) is the derivative of
    its forward kinematics, and an arm's joints do not move the other arm's TCP."""
    env = BatchedSpongeEnv("DOM-SlitOpen-v1")  # for its layout
    kinematics = DualArmKinematics(env.geometry.layout.base_poses())
    q = env.start_q[None] + 0.1 * torch.sin(torch.arange(12, dtype=torch.float64))[None]
    jacobians = kinematics.tcp_jacobians(q)[0]  # (2, 6, 6)
    h = 1e-6
    full = torch.zeros(2, 6, 12, dtype=torch.float64)
    for joint in range(12):
        step = torch.zeros(1, 12, dtype=torch.float64)
        step[0, joint] = h
        plus, minus = (kinematics.tcp_matrices(q + s * step)[0] for s in (1.0, -1.0))
        # the twist taking minus to plus, over the step
        full[:, :, joint] = pose_error(plus[:, :3, 3], plus[:, :3, :3], minus) / (2 * h)
    assert relative(full[0, :, :6], jacobians[0]) < 1e-8 and relative(full[1, :, 6:], jacobians[1]) < 1e-8
    assert float(full[0, :, 6:].abs().max()) == 0.0 and float(full[1, :, :6].abs().max()) == 0.0


@pytest.mark.parametrize("task", TASK_IDS)
def test_batched_feature_jacobian_matches_central_differences(task):
    """After a reset and three steps (stretched, with the table's contact as the solver has it), every column
    equals the central differences of the solver's equilibria at the perturbed joints."""
    env = BatchedSpongeEnv(task, fem_time_budget_s=None)
    env.reset(seed=0)
    for _ in range(3):
        env.step(torch.from_numpy(ACTION)[None])
    tight(env.sim)
    jacobian = env.feature_jacobian()
    roi_size = env.task_spec.roi_size
    assert jacobian.shape == (1, 3 * roi_size, 12) and jacobian.dtype == torch.float64
    assert relative(jacobian, central_differences(env)) < FD_AGREEMENT
    material = env.material_jacobian()
    assert material.shape == (1, 3 * env.task_spec.num_material_points, 12)
    rows = (3 * torch.from_numpy(env.task_core.roi)[:, None] + torch.arange(3)).reshape(-1)
    torch.testing.assert_close(material[:, rows], jacobian, rtol=0, atol=0)


def test_maniskill_feature_jacobian_is_the_batched_one_after_reset_steps_and_a_state_restore():
    """Task B: the ManiSkill env's Jacobian (PhysX arms) is the batched env's with the arms replaying PhysX's
    joints, at reset and after steps (to the FEM's tolerance); after ``set_state`` it is the saved state's again."""
    env = gym.make("DOM-SquareGrab-v1", **STATE)
    task = env.unwrapped
    batched = BatchedSpongeEnv("DOM-SquareGrab-v1")
    try:
        env.reset(seed=2)
        batched.reset(seed=2)
        assert relative(task.feature_jacobian(), batched.feature_jacobian()[0]) < 1e-4
        for _ in range(3):
            env.step(ACTION)
            batched.step(torch.from_numpy(ACTION)[None])
            batched.arms.q = flat_qpos(task.agent).double()
            assert batched.sim.solve(batched.arms.tcp_poses().cpu().numpy()).all_converged
        saved_state, saved = task.get_state(), task.feature_jacobian()
        assert saved.shape == (3 * task.task_spec.roi_size, 12)
        assert relative(saved, batched.feature_jacobian()[0]) < 1e-3
        for _ in range(2):
            env.step(ACTION)
        assert relative(task.feature_jacobian(), saved) > 1e-4  # it moved on
        task.set_state(saved_state)
        np.testing.assert_allclose(task.feature_jacobian(), saved, rtol=0, atol=1e-12)
    finally:
        env.close()


def test_a_reset_gives_the_start_jacobian_back_and_leaves_the_other_envs():
    env = BatchedSpongeEnv("DOM-LetterShape-v1", num_envs=2)
    env.reset(seed=[5, 6])
    start = env.feature_jacobian()
    np.testing.assert_allclose(start[0], start[1], rtol=0, atol=1e-12)  # one start state for every seed
    env.step(torch.from_numpy(np.stack([ACTION, -ACTION])))
    stepped = env.feature_jacobian(env_ids=[1])
    assert relative(stepped[0], start[1]) > 1e-3
    env.reset(seed=7, env_ids=[0])
    np.testing.assert_allclose(env.feature_jacobian(env_ids=[0]), start[:1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(env.feature_jacobian(env_ids=[1]), stepped, rtol=0, atol=1e-12)


def test_refusals_before_reset_and_after_a_failed_solve():
    batched = BatchedSpongeEnv("DOM-LetterShape-v1", num_envs=2)
    with pytest.raises(ResetNeeded, match="feature_jacobian"):
        batched.feature_jacobian()
    batched.reset(seed=0)
    batched.sim.solver.inject_failure()
    assert batched.step(torch.from_numpy(ACTION))[4]["fail"].all()
    with pytest.raises(RuntimeError, match=r"material_jacobian: env\(s\) \[0, 1\] ended on a failed FEM solve"):
        batched.material_jacobian()
    env = gym.make("DOM-LetterShape-v1", **STATE)
    try:
        env.reset(seed=0)
        task = env.unwrapped
        task.sponge_sim.solver.inject_failure()
        assert env.step(ACTION)[4]["fail"].all()
        with pytest.raises(RuntimeError, match="feature_jacobian: the episode ended on a failed FEM solve"):
            task.feature_jacobian()
        env.reset(seed=0)
        assert np.all(np.isfinite(task.feature_jacobian()))
    finally:
        env.close()
