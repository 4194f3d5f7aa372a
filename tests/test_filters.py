"""The feature filters against their theory: none passes through, the EMA's noise reduction and lag match their
formulas, the constant-velocity Kalman filter's match the steady-state Riccati solution; their noise levels are
measured; a real trial with the Kalman filter logs raw and filtered features."""

import json

import numpy as np
import pytest
import scipy.linalg
import yaml

from dom_experiments import run_experiment
from dom_experiments.config import compose_experiment
from dom_experiments.loop.filters import (
    ConstantVelocityKalman,
    EmaFilter,
    FilterConfig,
    PassThrough,
    arm_motion,
    ramp_lag,
    static_jitter,
)
from dom_experiments.loop.metrics import summarize, trial_metrics
from dom_experiments.loop.runner import check_resume
from dom_experiments.loop.trial import TrialConfig

DT = 0.1
SIGMA = 2.8e-3  # m, the reading noise of the synthetic signals
PLANT_DT = 0.1  # s, the control period of the analytic plant's calibration (tests/conftest.py)


def run(feature_filter, readings):
    """The filter's estimates ``(T, m)`` of readings ``(T, m)``."""
    return np.array([feature_filter.reset(readings[0])] + [feature_filter.update(p) for p in readings[1:]])


def ramps(steps, size, rng, speed=0.01):
    """``size`` constant-velocity coordinates (random offsets, velocities up to ``speed`` m/s) ``(T, m)``, m."""
    t = np.arange(steps)[:, None] * DT
    return rng.uniform(-0.1, 0.1, size) + rng.uniform(-speed, speed, size) * t


def test_none_passes_the_features_through_value_for_value():
    readings = np.random.default_rng(0).normal(size=(50, 18))
    none = PassThrough()
    estimates = run(none, readings)
    none.stage_switched()
    np.testing.assert_array_equal(estimates, readings)
    assert ramp_lag(none, 18, DT) == 0.0


@pytest.mark.parametrize("weight", [0.25, 0.5])
def test_the_ema_reduces_white_noise_and_lags_a_ramp_as_its_formulas_say(weight):
    rng = np.random.default_rng(1)
    noise = rng.normal(0.0, SIGMA, (4000, 200))
    estimates = run(EmaFilter(weight), noise)[100:]  # past the start-up transient
    assert estimates.std() / SIGMA == pytest.approx(np.sqrt(weight / (2 - weight)), rel=0.02)
    truth = ramps(200, 18, rng)
    behind = (truth - run(EmaFilter(weight), truth))[-1]  # the steady state: v dt (1 - w) / w
    velocity = (truth[1] - truth[0]) / DT
    np.testing.assert_allclose(behind, velocity * DT * (1 - weight) / weight, rtol=1e-6, atol=1e-12)
    assert ramp_lag(EmaFilter(weight), 18, DT) == pytest.approx(DT * (1 - weight) / weight, rel=1e-6)


def steady_state_error_std(dt, measurement_std, accel_std):
    """Theory: the position error std of the steady-state Kalman filter on a constant-velocity signal plus white
    noise (the discrete algebraic Riccati equation for the gain, a Lyapunov equation for the error)."""
    f, h = np.array([[1.0, dt], [0.0, 1.0]]), np.array([[1.0, 0.0]])
    g = np.array([[dt ** 2 / 2], [dt]])
    prior = scipy.linalg.solve_discrete_are(f.T, h.T, accel_std ** 2 * g @ g.T, np.array([[measurement_std ** 2]]))
    gain = prior @ h.T / (h @ prior @ h.T + measurement_std ** 2)
    a = (np.eye(2) - gain @ h) @ f  # e_k = A e_(k-1) - K w_k: the signal has no acceleration, only noise enters
    error = scipy.linalg.solve_discrete_lyapunov(a, measurement_std ** 2 * gain @ gain.T)
    return float(np.sqrt(error[0, 0]))


@pytest.mark.parametrize("accel_std", [0.01, 0.04, 0.15])  # m/s^2: around the arms' measured 0.03-0.16
def test_the_kalman_filter_reduces_noise_by_the_factor_theory_predicts(accel_std):
    rng = np.random.default_rng(2)
    truth = ramps(700, 300, rng)
    kalman = ConstantVelocityKalman(DT, SIGMA, accel_std, initial_speed_std=0.01)
    error = (run(kalman, truth + rng.normal(0.0, SIGMA, truth.shape)) - truth)[200:]  # the filter settled
    predicted = steady_state_error_std(DT, SIGMA, accel_std)
    assert predicted < 0.9 * SIGMA  # it filters at all
    assert error.std() == pytest.approx(predicted, rel=0.03)
    assert abs(error.mean()) < 0.02 * SIGMA  # a ramp is tracked without a steady-state lag


def test_the_kalman_filter_tracks_a_ramp_from_rest_with_bounded_lag():
    size, speed = 18, 0.01
    kalman = ConstantVelocityKalman(DT, SIGMA, accel_std=0.04, initial_speed_std=0.01)
    lag = ramp_lag(kalman, size, DT)
    assert 0 < lag < 0.15, "the velocity estimate catches up within a fraction of the EMA's 0.3 s"
    rest = np.zeros((100, size))
    ramp = speed * DT * np.arange(1, 101)[:, None] * np.ones(size)
    behind = np.vstack([rest, ramp]) - run(kalman, np.vstack([rest, ramp]))
    assert behind.max() / speed == pytest.approx(lag, rel=1e-6)  # ramp_lag ran a copy: the same numbers
    assert np.abs(behind[-1]).max() < 0.01 * speed * DT  # and the steady state has none
    assert ramp_lag(ConstantVelocityKalman(DT, SIGMA, accel_std=0.01, initial_speed_std=0.01), size, DT) > lag


def test_a_stage_switch_keeps_the_estimates_and_reopens_the_velocity():
    rng = np.random.default_rng(3)
    readings = ramps(60, 6, rng) + rng.normal(0.0, SIGMA, (60, 6))
    for feature_filter in (EmaFilter(0.25), ConstantVelocityKalman(DT, SIGMA, 0.04, initial_speed_std=0.01)):
        run(feature_filter, readings[:30])
        before = feature_filter.estimate.copy() if isinstance(feature_filter, EmaFilter) else \
            feature_filter.position.copy()
        feature_filter.stage_switched()
        after = feature_filter.estimate if isinstance(feature_filter, EmaFilter) else feature_filter.position
        np.testing.assert_array_equal(after, before)
    assert np.all(feature_filter.covariance[:, 1, 1] >= 0.01 ** 2)
    assert np.all(np.linalg.eigvalsh(feature_filter.covariance) > 0)


def test_filters_check_their_inputs():
    with pytest.raises(RuntimeError, match="reset"):
        EmaFilter().update(np.zeros(3))
    kalman = ConstantVelocityKalman(DT, np.full(4, SIGMA), 0.04, 0.01)
    with pytest.raises(ValueError, match="4 values for 6 features"):
        kalman.reset(np.zeros(6))
    kalman.reset(np.zeros(4))
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        kalman.update(np.zeros(5))
    with pytest.raises(ValueError, match="NaN"):
        kalman.update(np.array([0, 0, np.nan, 0]))
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="weight"):
            EmaFilter(bad)
    with pytest.raises(ValueError, match="measurement_std"):
        ConstantVelocityKalman(DT, 0.0, 0.04, 0.01)


def test_the_filter_config_group():
    for option, name in (("none", "none"), ("ema", "ema"), ("kalman", "kalman")):
        cfg = compose_experiment([f"filter={option}"])
        assert TrialConfig.from_experiment(cfg, 0).filter.name == name
    assert compose_experiment([])["filter"] == {"name": "none"}  # the default keeps today's results
    assert compose_experiment(["filter=ema"])["filter"]["weight"] == 0.25
    assert FilterConfig.from_mapping(None) == FilterConfig()  # a config from before the filter stage
    with pytest.raises(ValueError, match="'ema' takes weight, not \\['jitter_readings'\\]"):
        FilterConfig.from_mapping({"name": "ema", "jitter_readings": 3})
    with pytest.raises(ValueError, match="filter.name must be one of"):
        FilterConfig.from_mapping({"name": "median"})


def with_reading_noise(calibration, std, seed):
    """``calibration`` with its features read with i.i.d. noise of ``std`` m (the joints measured exactly)."""
    noise = np.random.default_rng(seed).normal(0.0, std, (len(calibration.q) + 1, calibration.num_features))
    return type(calibration)(q=calibration.q, p=calibration.p + noise[:-1], dq=calibration.dq,
                             dp=calibration.dp + np.diff(noise, axis=0))


def test_arm_motion_measures_the_jacobian_and_the_motion_of_the_calibration(plant, calibration):
    truth = plant.jacobian(plant.start)
    clean = arm_motion(calibration, PLANT_DT)
    assert np.linalg.norm(clean.jacobian - truth) / np.linalg.norm(truth) < 0.03
    velocity = calibration.dq @ clean.jacobian.T / PLANT_DT  # (S, 3n), pooled per axis below
    per_axis = lambda v: np.tile(np.sqrt((v ** 2).mean(axis=0).reshape(-1, 3).mean(axis=0)), 6)  # noqa: E731
    np.testing.assert_allclose(clean.speed_std, per_axis(velocity))
    np.testing.assert_allclose(clean.accel_std, per_axis(np.diff(velocity, axis=0)) / PLANT_DT)
    held = arm_motion(calibration, PLANT_DT, hold_steps=4)  # the same motions, said to be held 4 periods each
    np.testing.assert_allclose(held.accel_std, clean.accel_std / 4 ** 1.5)
    # read with 1 mm noise: the fit's noise inflates the motion; knowing the reading noise takes it out again
    noisy = [with_reading_noise(calibration, 1e-3, seed) for seed in range(6)]
    inflated = np.mean([arm_motion(c, PLANT_DT).accel_std / clean.accel_std for c in noisy])
    corrected = np.mean([arm_motion(c, PLANT_DT, reading_std=1e-3).accel_std / clean.accel_std for c in noisy])
    assert inflated > 1.1 and corrected == pytest.approx(1.0, abs=0.08)
    # the positions' fit is less noisy than the finite differences'
    fitted = arm_motion(noisy[0], PLANT_DT).jacobian
    from_differences = np.linalg.lstsq(noisy[0].dq, noisy[0].dp, rcond=None)[0].T
    assert np.linalg.norm(fitted - truth) < 0.7 * np.linalg.norm(from_differences - truth)


class NoisyOracleReader:
    """What :func:`static_jitter` reads of a FeatureReader: the oracle's path, features with known noise."""

    class extractor:  # noqa: N801
        input_key = "material_points"

    def __init__(self, noise):
        self.noise, self.roi, self.rng = noise, np.arange(6), np.random.default_rng(5)

    def features(self, obs, info):
        return np.linspace(0, 1, 18) + self.rng.normal(0.0, self.noise)


def test_static_jitter_measures_the_reading_noise_per_axis():
    noise = np.tile([1e-3, 2e-3, 4e-3], 6)
    measured = static_jitter(NoisyOracleReader(noise), None, None, readings=400)
    np.testing.assert_allclose(measured, noise, rtol=0.06)  # 6 x 399 degrees of freedom per axis
    assert static_jitter(NoisyOracleReader(np.zeros(18)), None, None).min() > 0  # floored: never 0


def test_a_short_trial_with_the_kalman_filter_and_the_noisy_oracle_logs_raw_and_filtered_features(tmp_path):
    cfg = {
        "task": {"name": "slit_open", "env_id": "DOM-SlitOpen-v1",
                 "env_kwargs": {"obs_mode": "state", "sim_backend": "physx_cpu", "render_backend": "none"}},
        "perception": {"name": "oracle", "num_keypoints": 32, "noise_mm": 2.8, "noise_seed": None},
        "controller": {"name": "ppc", "bounds": "task_a"}, "filter": {"name": "kalman", "jitter_readings": 8},
        "seed": 0, "trials": 1, "duration_s": 2.0, "hold_s": 1.0, "calibration": {"samples": 20, "hold_steps": 1},
        "cloud_sampling": "farthest_point",
        "cloud_resamples": 1, "target_resamples": 1, "stage_switch": "perceived", "force_task_mismatch": False,
    }
    summary = run_experiment(cfg, tmp_path, progress=False)
    assert summary["crashed"] == 0
    trial = tmp_path / "trial_000_seed0"
    log = np.load(trial / "log.npz")
    raw, filtered = log["p_raw"], log["p"]
    assert raw.shape == filtered.shape == (20, 18)
    np.testing.assert_array_equal(filtered[0], raw[0])  # the filter starts at the first reading
    assert not np.array_equal(filtered[1:], raw[1:])
    assert np.abs(filtered - raw).max() < 0.02  # m: it filters 3 mm of noise, it does not wander off
    np.testing.assert_allclose(log["e"], filtered - log["p_star"])  # the controller's error is of the filtered
    metrics = json.loads((trial / "metrics.json").read_text())
    assert 0 < metrics["filter_lag_s"] < 0.3 and metrics["filter_lag_s"] == float(log["filter_lag_s"])
    assert metrics["raw_steady_state_error_cm"] > 0
    assert (trial / "filter.png").stat().st_size > 1000
    table = (tmp_path / "summary.md").read_text()
    assert "slit_open / oracle / ppc / filter kalman" in table and "lags the raw features" in table


def test_filter_metrics_from_a_log_and_their_summary():
    steps = 40
    p_star = np.zeros((steps, 3))
    raw = np.full((steps, 3), 0.004)
    log = {"t": np.arange(steps) * DT, "error_norm": np.full(steps, 0.003), "true_error_norm": np.full(steps, 0.003),
           "stage": np.zeros(steps, int), "success": np.ones(steps, bool), "perceived_success": np.ones(steps, bool),
           "violations": np.zeros(steps, int), "p_raw": raw, "p": raw * 0.75, "p_star": p_star,
           "filter_lag_s": np.asarray(0.3)}
    metrics = trial_metrics(log, threshold=0.013)
    assert metrics["raw_steady_state_error_cm"] == pytest.approx(100 * np.sqrt(3) * 0.004)
    assert metrics["filter_lag_s"] == 0.3 and metrics["steady_state_error_cm"] == pytest.approx(0.3)
    assert summarize([metrics, metrics])["filter_lag_s"]["mean"] == pytest.approx(0.3)
    old = {k: v for k, v in log.items() if k not in ("p_raw", "p", "p_star", "filter_lag_s")}
    before = trial_metrics(old, 0.013)  # a log from before the filter stage: no filter metrics
    assert "filter_lag_s" not in before and "filter_lag_s" not in summarize([before])


def test_a_run_recorded_before_the_filter_stage_resumes_as_filter_none(tmp_path):
    cfg = compose_experiment([])
    recorded = {k: v for k, v in cfg.items() if k not in ("filter", "resume")}
    (tmp_path / "experiment.yaml").write_text(yaml.safe_dump(recorded, sort_keys=True))
    check_resume({k: v for k, v in cfg.items() if k != "resume"}, tmp_path)  # no difference
    with pytest.raises(ValueError, match="filter.name: 'none' -> 'ema'"):
        check_resume({k: v for k, v in compose_experiment(["filter=ema"]).items() if k != "resume"}, tmp_path)
