"""PPC building blocks (paper eq. 7-21) against values worked out by hand or by an independent route."""

import numpy as np
import pytest

from control_plugins.common.calibration import CalibrationData, collect_calibration
from control_plugins.common.command import damped_pinv, saturate_speed
from control_plugins.common.controller import ControlObservation
from control_plugins.common.rbf_jacobian import RBFJacobian
from control_plugins.ppc import PPCController
from control_plugins.ppc.performance import TABLE_I, AxisBounds, Bounds, performance, performance_rate
from control_plugins.ppc.transformed_error import (
    clip_into_bounds,
    eta_gain,
    transformed_error,
    transformed_error_rate,
    transient_variable,
)


def symmetric(mu, mu_dot=0.0):
    mu = np.atleast_1d(np.asarray(mu, dtype=float))
    rate = np.broadcast_to(mu_dot, mu.shape).astype(float)
    return Bounds(lower=-mu, upper=mu, lower_rate=-rate, upper_rate=rate)


def test_performance_function_and_rate_by_hand():
    # Task A: mu(5) = 0.09 e^-1 + 0.01 = 0.0431091; mu_dot(5) = -0.2 * 0.09 e^-1 = -0.00662183.
    assert performance(5.0, 0.1, 0.01, 0.2) == pytest.approx(0.04310915, rel=1e-6)
    assert performance_rate(5.0, 0.1, 0.01, 0.2) == pytest.approx(-0.006621831, rel=1e-6)
    assert performance(0.0, 0.1, 0.01, 0.2) == pytest.approx(0.1)
    assert performance(1e4, 0.1, 0.01, 0.2) == pytest.approx(0.01)
    rate_fd = (performance(5.0 + 1e-6, 0.1, 0.01, 0.2) - performance(5.0 - 1e-6, 0.1, 0.01, 0.2)) / 2e-6
    assert performance_rate(5.0, 0.1, 0.01, 0.2) == pytest.approx(rate_fd, rel=1e-7)


def test_axis_bounds_expand_per_axis_and_match_table_i():
    b = AxisBounds.from_spec("task_c").at(0.0, 6)
    np.testing.assert_allclose(b.upper, [0.15, 0.15, 0.05, 0.15, 0.15, 0.05])
    np.testing.assert_allclose(b.lower, -b.upper)
    later = AxisBounds.from_spec("task_b", delta=2.0).at(10.0, 3)
    mu_x = 0.085 * np.exp(-0.5) + 0.015
    np.testing.assert_allclose(later.upper[0], 2.0 * mu_x)
    np.testing.assert_allclose(later.upper_rate[0], -2.0 * 0.05 * 0.085 * np.exp(-0.5))
    assert TABLE_I["task_b"]["z"] == (0.15, 0.015, 0.02)
    with pytest.raises(ValueError, match="Table I presets"):
        AxisBounds.from_spec("task_d")
    with pytest.raises(ValueError, match="mu0 must exceed mu_inf"):
        AxisBounds.from_spec({"x": (0.01, 0.1, 0.2), "y": (0.1, 0.01, 0.2), "z": (0.1, 0.01, 0.2)})


def test_transformed_error_and_transient_variable_by_hand():
    b = Bounds(lower=np.array([-0.05, -0.05, -0.1]), upper=np.array([0.1, 0.1, 0.1]),
               lower_rate=np.zeros(3), upper_rate=np.zeros(3))
    e = np.array([0.05, -0.025, 0.0])
    np.testing.assert_allclose(transformed_error(e, b), [0.5, 0.5, 0.0])
    z = transient_variable(e, b)
    # e > 0: 0.05 / (0.01 - 0.0025) = 6.6667; e < 0 uses phi_a: -0.025 / (0.0025 - 0.000625) = -13.333; e = 0 -> 0.
    np.testing.assert_allclose(z, [6.666666667, -13.33333333, 0.0])
    xi = transformed_error(e[:2], Bounds(b.lower[:2], b.upper[:2], b.lower_rate[:2], b.upper_rate[:2]))
    np.testing.assert_allclose(z[:2], xi**2 / ((1 - xi**2) * e[:2]))  # the paper's form, where it is defined


def test_transient_variable_near_the_bound_and_clipping_is_counted():
    b = symmetric([0.01, 0.01, 0.01])
    e = np.array([0.0099, -0.012, 0.002])  # near, beyond (below), inside
    with pytest.raises(ValueError, match="clip first"):
        transient_variable(e, b)
    clipped = clip_into_bounds(e, b, eps=0.02)
    np.testing.assert_allclose(clipped.error, [0.0098, -0.0098, 0.002])
    np.testing.assert_array_equal(clipped.clipped, [True, True, False])
    np.testing.assert_array_equal(clipped.violated, [False, True, False])
    # 0.0098 / (1e-4 - 0.0098^2) = 0.0098 / 3.96e-6 = 2474.75 1/m: large, finite.
    np.testing.assert_allclose(transient_variable(clipped.error, b)[0], 2474.747475, rtol=1e-9)


def test_transformed_error_rate_matches_finite_differences():
    ab = AxisBounds.from_spec("task_a")
    e_of_t = lambda t: np.array([0.03 * np.cos(t), -0.02 + 0.001 * t, 0.01 * t])  # noqa: E731
    e_dot = np.array([-0.03 * np.sin(2.0), 0.001, 0.01])
    xi = lambda t: transformed_error(e_of_t(t), ab.at(t, 3))  # noqa: E731
    numeric = (xi(2.0 + 1e-6) - xi(2.0 - 1e-6)) / 2e-6
    np.testing.assert_allclose(transformed_error_rate(e_of_t(2.0), e_dot, ab.at(2.0, 3)), numeric, rtol=1e-6)


def test_eta_by_hand():
    b = symmetric([0.1, 0.05], mu_dot=[-0.02, 0.0])
    # sqrt(2 (0.02 / 0.1)^2 + 0.5) = sqrt(0.58); a constant bound gives sqrt(0.5).
    np.testing.assert_allclose(eta_gain(b, 0.5), [np.sqrt(0.58), np.sqrt(0.5)])


def test_damped_pinv_matches_pinv_when_well_conditioned_and_stays_finite_when_singular():
    rng = np.random.default_rng(0)
    j = rng.standard_normal((18, 12))
    np.testing.assert_allclose(damped_pinv(j, 1e-6), np.linalg.pinv(j), atol=1e-9)
    singular = j.copy()
    singular[:, 3] = 0.0  # a joint that moves nothing
    inv = damped_pinv(singular, 1e-2)
    assert np.isfinite(inv).all() and np.abs(inv[3]).max() < 1e-9
    np.testing.assert_allclose(inv, np.linalg.solve(singular.T @ singular + 1e-4 * np.eye(12), singular.T), atol=1e-9)


def test_saturation_keeps_direction_and_limit():
    q_dot, scaled = saturate_speed(np.array([0.06, -0.03] + [0.0] * 10), 0.03)
    assert scaled and q_dot[0] == pytest.approx(0.03) and q_dot[1] == pytest.approx(-0.015)
    same, scaled = saturate_speed(np.full(12, 0.01), 0.03)
    assert not scaled and np.array_equal(same, np.full(12, 0.01))


def linear_plant_data(j_true, seed=0, hold_steps=1, noise_m=0.0):
    """Calibration of ``p = J q`` (features read with Gaussian noise of ``noise_m`` m per coordinate)."""
    p0 = np.zeros(j_true.shape[0])
    state = {"q": np.zeros(12)}
    rng = np.random.default_rng(seed + 1000)

    def step(q_dot):
        state["q"] = state["q"] + 0.1 * q_dot
        return state["q"], p0 + j_true @ state["q"] + noise_m * rng.standard_normal(p0.shape)

    return collect_calibration(step, np.zeros(12), p0, dt=0.1, hold_steps=hold_steps, seed=seed)


def test_calibration_records_measured_pairs_within_the_speed_limit():
    j_true = np.random.default_rng(1).standard_normal((18, 12)) * 0.3
    data = linear_plant_data(j_true)
    assert data.q.shape == (100, 12) and data.p.shape == (100, 18) and data.num_features == 18
    np.testing.assert_allclose(data.dp, data.dq @ j_true.T, atol=1e-12)
    assert np.abs(data.dq).max() <= 0.03 * 0.1 + 1e-12
    np.testing.assert_allclose(data.q[1:], data.q[:-1] + data.dq[:-1])
    with pytest.raises(ValueError, match=r"\(S, 3n\)"):
        CalibrationData(q=data.q, p=data.p[:, :4], dq=data.dq, dp=data.dp[:, :4])


def test_longer_calibration_motions_fit_a_better_jacobian_under_keypoint_jitter():
    j_true = np.random.default_rng(4).standard_normal((18, 12)) * 0.3  # m/rad: ~1 mm of feature per 3 mrad
    held = linear_plant_data(j_true, hold_steps=5)
    assert np.abs(held.dq).max() > 2 * 0.03 * 0.1  # motions of several periods
    np.testing.assert_allclose(held.dp, held.dq @ j_true.T, atol=1e-12)
    errors = {}
    for hold in (1, 5):
        data = linear_plant_data(j_true, hold_steps=hold, noise_m=0.002)
        net = RBFJacobian.fit(data, num_centres=5, width=1.0, ridge=1e-6)
        errors[hold] = np.linalg.norm(net.jacobian(net.features(np.zeros(30))) - j_true) / np.linalg.norm(j_true)
    print(f"relative Jacobian error with 2 mm jitter: hold 1 {errors[1]:.2f}, hold 5 {errors[5]:.2f}")
    assert errors[5] < 0.5 * errors[1]


def test_rbf_fit_recovers_a_constant_jacobian_and_eq_21_by_hand():
    j_true = np.random.default_rng(2).standard_normal((18, 12)) * 0.3
    net = RBFJacobian.fit(linear_plant_data(j_true), num_centres=5, width=1.0, ridge=1e-6)
    x = np.zeros(30)
    theta = net.features(x)
    np.testing.assert_allclose(theta, np.exp(-np.sum(net.centres**2, axis=1)))  # eq. 8 by hand
    assert np.linalg.norm(net.jacobian(theta) - j_true) < 2e-3 * np.linalg.norm(j_true)
    before = net.weights.copy()
    z, q_dot = np.linspace(-1, 1, 18), np.linspace(0.0, 0.03, 12)
    net.adapt(theta, q_dot, z, dt=0.1, gain=2.0, leak=0.5)
    k, a, j = 3, 7, 11
    expected = before[k, a, j] * (1 - 0.05) + 0.1 * 2.0 * theta[k] * z[a] * q_dot[j]
    assert net.weights[k, a, j] == pytest.approx(expected, rel=1e-12)


def test_prediction_update_shrinks_the_prediction_error_by_one_minus_step():
    rng = np.random.default_rng(3)
    net = RBFJacobian(rng.standard_normal((4, 30)), 2.0, rng.standard_normal((4, 18, 12)))
    theta = net.features(np.zeros(30))
    dq, dp = rng.standard_normal(12) * 0.01, rng.standard_normal(18) * 0.003
    before = net.jacobian(theta) @ dq - dp
    net.prediction_update(theta, dq, dp, step=0.5, min_motion=1e-9)
    np.testing.assert_allclose(net.jacobian(theta) @ dq - dp, 0.5 * before, rtol=1e-6)


def test_controller_refuses_bad_use():
    ctrl = PPCController()
    obs = ControlObservation(t=0.0, dt=0.1, q=np.zeros(12), p=np.zeros(18), p_star=np.zeros(18))
    with pytest.raises(RuntimeError, match="calibrate"):
        ctrl.act(obs)
    ctrl.calibrate(linear_plant_data(np.eye(18, 12)))
    with pytest.raises(ValueError, match="stage"):
        ctrl.reset({})
    ctrl.reset({"stage": 0})
    with pytest.raises(ValueError, match="calibrated for 18 features"):
        ctrl.act(ControlObservation(t=0.0, dt=0.1, q=np.zeros(12), p=np.zeros(9), p_star=np.zeros(9)))
    with pytest.raises(ValueError, match="NaN"):
        ctrl.act(ControlObservation(t=0.0, dt=0.1, q=np.zeros(12), p=np.full(18, np.nan), p_star=np.zeros(18)))


def test_controller_step_logs_violations_and_respects_the_speed_limit():
    ctrl = PPCController()
    ctrl.calibrate(linear_plant_data(0.3 * np.eye(18, 12)))
    ctrl.reset({"stage": 0})
    p_star = np.zeros(18)
    p = np.zeros(18)
    p[0], p[5] = 0.15, 0.05  # component 0 outside mu0 = 0.1, component 5 inside
    ctrl.act(ControlObservation(t=0.0, dt=0.1, q=np.zeros(12), p=p_star, p_star=p_star))  # the stage starts inside
    q_dot = ctrl.act(ControlObservation(t=0.0, dt=0.1, q=np.zeros(12), p=p, p_star=p_star))
    assert np.abs(q_dot).max() == pytest.approx(0.03)
    info = ctrl.diagnostics()
    assert info.bound_violations == 1 and info.saturated and ctrl.stats["bound_violations"] == 1
    np.testing.assert_allclose(info.bound, 0.1)
    assert np.isfinite(info.z).all() and info.z[0] > 0
    ctrl.reset({"stage": 0})
    assert ctrl.stats["bound_violations"] == 0
