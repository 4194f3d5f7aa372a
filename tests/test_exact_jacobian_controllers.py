"""Controllers acting through the exact Jacobian (``jacobian="exact"``, issue 35's oracle bound) on the analytic plant,
whose Jacobian is known, and the scores of an estimate against the exact one (dom_experiments.loop.jacobian_score)."""

import numpy as np
import pytest

import control_plugins
from control_plugins import ControlObservation
from dom_experiments.analysis.analytic_plant import rollout
from dom_experiments.loop.jacobian_score import score_jacobian

DT = 0.1


@pytest.mark.parametrize("name", ["ppc", "pinv_p", "gmlc"])
def test_the_exact_jacobian_needs_no_calibration_and_drives_the_plant_to_its_target(plant, name):
    p_star = plant.features(plant.start + np.random.default_rng(3).uniform(-0.1, 0.1, 12))
    controller = control_plugins.make({"name": name, "jacobian": "exact"})
    assert controller.needs_exact_jacobian and not controller.needs_calibration
    run = rollout(controller, plant, plant.start, p_star, 600, DT)
    start, end = np.linalg.norm(run.error[0]), np.linalg.norm(run.error[-1])
    assert end < 1e-3 < start, (start, end)  # m: within 1 mm of a target 1-10 cm away
    assert controller.jacobian_estimate(ControlObservation(t=0.0, dt=DT, q=plant.start, p=p_star, p_star=p_star)) \
        is None  # it holds no estimate to score


def test_an_exact_jacobian_controller_without_the_jacobian_and_bad_options_are_refused(plant):
    controller = control_plugins.make({"name": "pinv_p", "jacobian": "exact"})
    controller.reset({"stage": 0})
    p = plant.features(plant.start)
    with pytest.raises(RuntimeError, match="needs obs.jacobian"):
        controller.act(ControlObservation(t=0.0, dt=DT, q=plant.start, p=p, p_star=p))
    with pytest.raises(ValueError, match=r"jacobian must be a finite \(18, 12\)"):
        ControlObservation(t=0.0, dt=DT, q=plant.start, p=p, p_star=p, jacobian=np.zeros((18, 11)))
    with pytest.raises(ValueError, match="jacobian must be one of"):
        control_plugins.make({"name": "ppc", "jacobian": "learned"})


def test_the_rbf_estimate_is_scored_as_it_stands_before_the_step(plant, calibration):
    controller = control_plugins.make({"name": "ppc"})
    controller.calibrate(calibration)
    controller.reset({"stage": 0})
    p = plant.features(plant.start)
    obs = ControlObservation(t=0.0, dt=DT, q=plant.start, p=p, p_star=p + 0.01)
    estimate = controller.jacobian_estimate(obs)
    np.testing.assert_array_equal(estimate, controller.estimator.jacobian(controller.estimator_features(obs)))
    score = score_jacobian(estimate, plant.jacobian(plant.start))
    assert 0 < score.relative_error < 0.5 and score.sign_agreement > 0.5  # calibrated near the start


def test_scores_read_as_their_definitions_say():
    rng = np.random.default_rng(0)
    exact = rng.normal(size=(18, 12))
    assert score_jacobian(exact, exact) == pytest.approx((0.0, 0.0, 1.0), abs=1e-6)
    flipped = score_jacobian(-exact, exact)
    assert flipped.relative_error == pytest.approx(2.0) and flipped.sign_agreement == 0.0
    assert flipped.principal_angle_deg == pytest.approx(0.0, abs=1e-5)  # the same column space
    mixed = exact @ rng.normal(size=(12, 12))  # the same column space, another map
    assert score_jacobian(mixed, exact).principal_angle_deg == pytest.approx(0.0, abs=1e-4)
    rows = exact.copy()
    rows[:3] *= -1
    assert score_jacobian(rows, exact).sign_agreement == pytest.approx(15 / 18)
    blind = exact.copy()
    blind[:, 0] = 0.0  # a column missed: that feature motion outside the estimate's span
    assert score_jacobian(blind, exact).principal_angle_deg > 10.0
    with pytest.raises(ValueError, match="same"):
        score_jacobian(exact[:, :11], exact)
