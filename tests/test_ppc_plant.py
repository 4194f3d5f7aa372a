"""PPC on a plant whose answer is known: p = f(q) of two UR3s holding a strip (plants).

Targets are reachable (``p* = f(q*)``) and ``q*`` is at most 0.1 rad per joint from the start, so the
0.03 rad/s speed limit can close the gap in about 3.3 s, while Task A's bounds take ~11 s to shrink to
2 mu_inf: the bounds are physically trackable. Bounds are re-derived here from eq. 11 directly.
"""

import copy

import numpy as np
import pytest

import control_plugins
from control_plugins.common.rbf_jacobian import RBFJacobian
from control_plugins.pinv_p import PseudoInversePController
from control_plugins.ppc import PPCController
from control_plugins.ppc.performance import performance
from dom_experiments.analysis.analytic_plant import rollout
from dom_experiments.config import compose_experiment, group_config

DT = 0.1
STEPS = 600  # 60 s
MU0, MU_INF, ALPHA = 0.1, 0.01, 0.2  # Task A, every axis


def target(plant, seed, amplitude=0.1):
    return plant.features(plant.start + np.random.default_rng(seed).uniform(-amplitude, amplitude, 12))


def bound_ratio(run):
    """``|e_i(t)| / mu_i(t)`` ``(K + 1, 18)`` from eq. 11 (Task A, delta = 1)."""
    return np.abs(run.error) / performance(run.t, MU0, MU_INF, ALPHA)[:, None]


def calibrated(controller, calibration):
    controller.calibrate(calibration)
    return controller


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ppc_keeps_every_error_inside_its_bounds_and_ends_below_mu_inf(plant, calibration, seed):
    p_star = target(plant, seed)
    assert np.abs(plant.features(plant.start) - p_star).max() < MU0  # the premise: e(0) inside mu0
    run = rollout(calibrated(PPCController(), calibration), plant, plant.start, p_star, STEPS, DT)
    assert bound_ratio(run).max() < 1.0
    assert np.abs(run.error[-1]).max() < MU_INF


def thirty_percent_wrong(estimator, x0, seed):
    """``W[k] -> W[k] M`` with ``M = I + s G`` scaled so that ``||J_hat' - J_hat||_F = 0.3 ||J_hat||_F`` at x0."""
    wrong = copy.deepcopy(estimator)
    jac = estimator.jacobian(estimator.features(x0))
    g = np.random.default_rng(seed).standard_normal((12, 12))
    scale = 0.3 * np.linalg.norm(jac) / np.linalg.norm(jac @ g)
    wrong.weights = estimator.weights @ (np.eye(12) + scale * g)
    return wrong


@pytest.mark.parametrize("prediction_step", [0.0, 0.5], ids=["paper", "composite"])
@pytest.mark.parametrize("seed", [0, 1])
def test_ppc_converges_from_a_jacobian_thirty_percent_wrong(plant, calibration, prediction_step, seed):
    x0 = np.concatenate([plant.start, plant.features(plant.start)])
    good = RBFJacobian.fit(calibration, width=1.0)
    wrong = thirty_percent_wrong(good, x0, seed)
    true_jac = plant.jacobian(plant.start)
    wrong_jac = wrong.jacobian(wrong.features(x0))
    assert np.linalg.norm(wrong_jac - true_jac) / np.linalg.norm(true_jac) > 0.28
    controller = PPCController(prediction_step=prediction_step)
    controller.set_estimator(wrong)
    run = rollout(controller, plant, plant.start, target(plant, seed), STEPS, DT)
    assert bound_ratio(run).max() < 1.0
    assert np.abs(run.error[-1]).max() < MU_INF


def test_pinv_p_breaks_fast_shrinking_bounds_that_ppc_keeps(plant, calibration):
    """What PPC buys: the same slow linear gain (0.2 1/s) in both, bounds shrinking at alpha = 1 1/s.

    The proportional law decays like exp(-0.2 t) whatever the bound does; PPC's transient variable z and
    gain eta grow as an error nears its bound and pull it back inside. (With the paper's K1 = 2 1/s and
    Task A's alpha = 0.2 1/s both stay inside on this plant: the speed limit is not the bottleneck there.)
    """
    fast = (MU0, MU_INF, 1.0)
    ppc_ratios, pinv_ratios = [], []
    for seed in range(3):
        p_star = target(plant, seed)
        for controller, ratios in ((PPCController(bounds=dict.fromkeys("xyz", fast), k1=0.2), ppc_ratios),
                                   (PseudoInversePController(gain=0.2), pinv_ratios)):
            run = rollout(calibrated(controller, calibration), plant, plant.start, p_star, 400, DT)
            ratios.append((np.abs(run.error) / performance(run.t, *fast)[:, None]).max())
    assert max(ppc_ratios) < 1.0, ppc_ratios
    assert max(pinv_ratios) > 1.0, pinv_ratios


def test_sigma_modification_bounds_the_weights_in_open_loop():
    """Constant excitation: eq. 21 settles at ``W* = Gamma theta z q_dot^T / gamma``; without the leak it grows."""
    rng = np.random.default_rng(0)
    theta, z, q_dot = rng.uniform(0, 1, 4), rng.standard_normal(18), rng.uniform(-0.03, 0.03, 12)
    leaky, plain = (RBFJacobian(np.zeros((4, 30)), 1.0, np.zeros((4, 18, 12))) for _ in range(2))
    for _ in range(2000):
        leaky.adapt(theta, q_dot, z, dt=0.1, gain=1.0, leak=0.5)
        plain.adapt(theta, q_dot, z, dt=0.1, gain=1.0, leak=0.0)
    steady = 1.0 * theta[:, None, None] * np.multiply.outer(z, q_dot)[None] / 0.5
    np.testing.assert_allclose(leaky.weights, steady, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(plain.weights, 2000 * 0.1 * steady * 0.5, rtol=1e-9)


def test_weights_stay_below_the_sigma_modification_bound_over_a_long_run(plant, calibration):
    """300 s with the paper's learning gain (Gamma = 1) and gamma = 0.05 1/s.

    From eq. 21, d||W||/dt <= Gamma |theta| |z| |q_dot| - gamma ||W||, and clipping and saturation cap |z|
    and |q_dot|, so ||W|| <= max(||W(0)||, Gamma sqrt(m) z_max q_dot_max / gamma) for all time.
    """
    controller = calibrated(PPCController(adapt_gain=1.0, leak=0.05), calibration)
    run = rollout(controller, plant, plant.start, target(plant, 0), 3000, DT)
    limit = 1 - controller.clip_eps
    z_max = np.sqrt(18) * limit * MU_INF / (MU_INF**2 * (1 - limit**2))
    bound = max(run.weight_norm[0], 1.0 * np.sqrt(10) * z_max * 0.03 * np.sqrt(12) / 0.05)
    assert np.isfinite(run.weight_norm).all() and run.weight_norm.max() < bound


def conditioned_and_paper_ppc(calibration):
    """``controller=ppc`` as it composes (the paper's constants), and the ``keygrid`` preset's PPC without its
    composite step (damping and Kz conditioned for learned features), both with Task A's bounds."""
    paper = group_config("controller", "ppc", ["task=slit_open"])
    conditioned = compose_experiment(["experiment=keygrid", "controller.prediction_step=0", "task=slit_open"])
    assert {k for k in paper if paper[k] != conditioned["controller"][k]} == {"damping", "kz"}
    return [calibrated(control_plugins.make(config), calibration) for config in (paper, conditioned["controller"])]


@pytest.mark.parametrize("seed", [0, 1])
def test_the_conditioned_ppc_settles_where_the_paper_gains_chatter_at_the_speed_limit(plant, calibration, seed):
    """With Kz = 1 m^2/s the barrier term is ~1e4 e inside a 1 cm bound, so the command sits at the 0.03 rad/s
    limit even at the target: the arms chatter around it for ever and feature noise walks them away. The
    conditioned PPC of the keygrid preset (Kz = 1e-4 m^2/s, damping 0.05 m/rad) keeps every error inside its bounds
    as well, comes to rest at the target, and under 0.3 mm of feature noise travels and wanders less. Last 20 s of
    60."""
    p_star = target(plant, seed)
    for noise in (0.0, 3e-4):
        readings = np.random.default_rng(seed).normal(0.0, noise, (STEPS, 18))  # m, per coordinate and step
        travel, final, saturated = [], [], []
        for controller in conditioned_and_paper_ppc(calibration):
            run = rollout(controller, plant, plant.start, p_star, STEPS, DT, feature_noise=readings)
            assert bound_ratio(run).max() < 1.0
            last = run.t[1:] > 40.0
            saturated.append((np.abs(run.q_dot[last]).max(axis=1) > 0.0299).mean())
            travel.append(np.abs(np.diff(run.q[1:][last], axis=0)).sum())  # rad, summed over joints
            final.append(np.linalg.norm(run.error[-1]))
        (paper_travel, conditioned_travel), (paper_final, conditioned_final) = travel, final
        assert saturated[0] > 0.9 and saturated[1] < 0.05
        if noise == 0.0:
            assert paper_travel > 1.0 and conditioned_travel < 1e-3 and conditioned_final < 1e-6 < paper_final
        else:
            assert conditioned_travel < 0.5 * paper_travel and conditioned_final < 0.3 * paper_final
