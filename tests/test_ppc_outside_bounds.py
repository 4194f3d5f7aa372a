"""PPC whose stage starts outside its bounds, and the adaptive law on clipped errors (issue 16, finding A).

Before the fix, a stage that started with ``|e_i(0)| >= mu_i0`` stalled on the analytic plant: the error was
clipped at every step, eq. 21 learned from the clipped transient variable (huge and of one sign) and the
weights drifted until the command no longer reduced the error (max |e(0)| = 0.2 m with Task A's mu0 = 0.1 m:
``|e|`` 0.362 -> 0.335 m, a bound violation on every one of 600 steps). The controller now widens ``mu0`` of
such components for that stage (reported in ``diagnostics()`` and ``stats``) or, with ``start_outside="refuse"``,
refuses at the stage start; and eq. 21 stops learning for the rest of a stage once an error is clipped in it
(freezing only the clipped components' rows was not enough: the same start stalled at |e| = 0.20 m).
"""

import copy

import numpy as np
import pytest
from scipy.optimize import brentq

from control_plugins.common.command import damped_pinv, saturate_speed
from control_plugins.common.controller import ControlObservation
from control_plugins.ppc import PPCController
from control_plugins.ppc.transformed_error import clip_into_bounds, eta_gain, transient_variable
from dom_experiments.analysis.analytic_plant import rollout

DT = 0.1
STEPS = 600  # 60 s
LONG = 1200  # 120 s, a task's trial length: from 2x outside the speed limit needs more than 60 s
MU0, MU_INF = 0.1, 0.01  # Task A, every axis


def target_at(plant, seed, max_error):
    """A reachable target ``f(q0 + s d)`` (``d`` a random joint direction) with ``max_i |e_i(0)| = max_error`` m."""
    direction = np.random.default_rng(seed).uniform(-1.0, 1.0, 12)
    p0 = plant.features(plant.start)
    gap = lambda s: np.abs(plant.features(plant.start + s * direction) - p0).max() - max_error  # noqa: E731
    return plant.features(plant.start + brentq(gap, 1e-6, 3.0) * direction)


def calibrated(controller, calibration):
    controller.calibrate(calibration)
    return controller


@pytest.mark.parametrize(("seed", "max_error"), [(0, 0.105), (0, 2 * MU0), (2, 2 * MU0)])
def test_ppc_started_outside_its_bounds_widens_them_and_converges(plant, calibration, seed, max_error):
    p_star = target_at(plant, seed, max_error)
    controller = calibrated(PPCController(), calibration)
    run = rollout(controller, plant, plant.start, p_star, LONG, DT)
    norms = np.linalg.norm(run.error, axis=1)
    print(f"seed {seed}, max|e(0)| {max_error} m: |e| {norms[0]:.3f} -> {norms[100]:.3f} (10 s) -> "
          f"{norms[300]:.4f} (30 s) -> {norms[600]:.2e} (60 s) -> {norms[-1]:.2e} m (120 s); {controller.stats}")
    assert np.abs(run.error[-1]).max() < 0.1 * MU_INF, norms[::100]
    assert controller.stats["clipped"] > 0 and not controller.diagnostics().adapting  # eq. 21 stopped at a clip
    outside = np.abs(run.error[0]) > (1 - controller.clip_eps) * MU0
    assert controller.stats["widened_components"] == outside.sum() > 0
    info = controller.diagnostics()
    assert info.widened == outside.sum()
    np.testing.assert_array_equal(info.mu0 > MU0, outside)  # only the components outside were widened
    np.testing.assert_allclose(info.mu0[outside], np.abs(run.error[0][outside]) / (1 - controller.widen_margin))


def test_refuse_names_the_component_and_its_bound(plant, calibration):
    p_star = target_at(plant, 0, 2 * MU0)
    controller = calibrated(PPCController(start_outside="refuse"), calibration)
    worst = int(np.argmax(np.abs(plant.features(plant.start) - p_star)))
    with pytest.raises(ValueError, match=rf"ppc: stage 0 starts outside its bounds.*component {worst} "
                                         rf"\(keypoint {worst // 3}, {'xyz'[worst % 3]}\): \|e\| = 0.2000 m.*"
                                         r"mu0 = 0.1000 m.*start_outside='widen'"):
        rollout(controller, plant, plant.start, p_star, 5, DT)
    with pytest.raises(ValueError, match="start_outside must be"):
        PPCController(start_outside="ignore")


def test_a_later_stage_starting_outside_is_widened_afresh(plant, calibration):
    controller = calibrated(PPCController(), calibration)
    p0 = plant.features(plant.start)
    controller.reset({"stage": 0})
    controller.act(ControlObservation(t=0.0, dt=DT, q=plant.start, p=p0, p_star=p0 + 0.01))
    assert controller.diagnostics().widened == 0
    far = p0.copy()
    far[4] += 0.15
    controller.reset({"stage": 1})
    controller.act(ControlObservation(t=0.0, dt=DT, q=plant.start, p=far, p_star=p0, stage=1))
    assert controller.diagnostics().widened == 1 and controller.diagnostics().bound_violations == 0
    assert "stage 1" in controller.diagnostics().notice and "component 4" in controller.diagnostics().notice
    controller.act(ControlObservation(t=DT, dt=DT, q=plant.start, p=far, p_star=p0, stage=1))
    assert controller.diagnostics().widened == 1 and controller.diagnostics().notice is None
    controller.reset({"stage": 2})  # the next stage starts from the paper's mu0 again
    controller.act(ControlObservation(t=0.0, dt=DT, q=plant.start, p=p0, p_star=p0 + 0.01, stage=2))
    assert controller.diagnostics().widened == 0
    np.testing.assert_array_equal(controller.diagnostics().mu0, MU0)


def test_eq_21_stops_learning_for_the_rest_of_a_stage_once_an_error_is_clipped(plant, calibration):
    """Steps inside the bounds learn by eq. 21; from the step where component 0 is beyond its bound (t = 10 s:
    mu = 0.022 m) the weights only leak, also when it is back inside; the next stage learns again."""
    controller = calibrated(PPCController(adapt_gain=1.0, leak=0.05), calibration)
    p0 = plant.features(plant.start)
    inside, beyond = p0 - 0.005, p0 - 0.005
    beyond[0] = p0[0] - 0.05

    def step(t, p_star, stage=0):
        before = controller.estimator.weights.copy()
        obs = ControlObservation(t=t, dt=DT, q=plant.start, p=p0, p_star=p_star, stage=stage)
        theta = controller.estimator.features(np.concatenate([obs.q, obs.p]))
        q_dot = controller.act(obs)
        leaked = before * (1 - DT * 0.05)
        learned = leaked + DT * 1.0 * theta[:, None, None] * np.multiply.outer(controller.diagnostics().z, q_dot)[None]
        return leaked, learned

    controller.reset({"stage": 0})
    _, learned = step(0.0, inside)
    np.testing.assert_allclose(controller.estimator.weights, learned, rtol=1e-12, atol=1e-15)
    assert controller.diagnostics().adapting
    leaked, learned = step(10.0, beyond)
    assert controller.diagnostics().clipped == 1 and controller.diagnostics().bound_violations == 1
    np.testing.assert_array_equal(controller.estimator.weights, leaked)  # frozen: only the leak
    assert np.abs(learned - leaked).max() > 1e-6  # what eq. 21 would have learned from the clipped z
    leaked, _ = step(10.1, inside)
    np.testing.assert_array_equal(controller.estimator.weights, leaked)  # still frozen in this stage
    assert not controller.diagnostics().adapting and controller.stats["frozen_steps"] == 2
    controller.reset({"stage": 1})
    _, learned = step(0.0, inside, stage=1)
    np.testing.assert_allclose(controller.estimator.weights, learned, rtol=1e-12, atol=1e-15)
    assert controller.diagnostics().adapting


def paper_law_rollout(controller, plant, p_star, steps):
    """Eq. 12-21 written out step by step as before issue 16 (no widening, eq. 21 on every component)."""
    estimator = copy.deepcopy(controller.initial_estimator)
    q, commands = plant.start, []
    for k in range(steps):
        obs = ControlObservation(t=k * DT, dt=DT, q=q, p=plant.features(q), p_star=p_star)
        theta = estimator.features(np.concatenate([obs.q, obs.p]))
        bounds = controller.bounds.at(obs.t, obs.p.shape[0])
        z = transient_variable(clip_into_bounds(obs.error, bounds, controller.clip_eps).error, bounds)
        velocity = (controller.k1 + eta_gain(bounds, controller.k_eta)) * obs.error + controller.kz * z
        q_dot, _ = saturate_speed(-damped_pinv(estimator.jacobian(theta), controller.damping) @ velocity,
                                  controller.speed_limit)
        estimator.adapt(theta, q_dot, z, DT, controller.adapt_gain, controller.leak)
        commands.append(q_dot)
        q = q + DT * q_dot
    return np.array(commands)


@pytest.mark.parametrize(("seed", "bounds"), [(0, "task_a"), (1, "task_a"), (2, "task_b")])
def test_trials_that_start_inside_the_bounds_follow_the_paper_law_bit_for_bit(plant, calibration, seed, bounds):
    p_star = plant.features(plant.start + np.random.default_rng(seed).uniform(-0.1, 0.1, 12))
    controller = calibrated(PPCController(bounds=bounds), calibration)
    run = rollout(controller, plant, plant.start, p_star, STEPS, DT)
    assert controller.stats["widened_components"] == 0 and controller.stats["clipped"] == 0
    np.testing.assert_array_equal(run.q_dot, paper_law_rollout(controller, plant, p_star, STEPS))
