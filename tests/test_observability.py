"""Observability of the material through the features, on linear plants with known Jacobians."""

import gymnasium as gym
import numpy as np
import pytest

import dom_tasks.envs  # noqa: F401  (registers the tasks)
import perception
from control_plugins.common.calibration import CalibrationData
from dom_experiments.analysis.observability import MaterialAlongside, observability
from dom_experiments.loop.calibration import calibrate
from dom_experiments.loop.features import FeatureReader


def linear_motions(feature_jacobian, material_jacobian, noise=0.0, motions=200, seed=0):
    """CalibrationData of ``p = A q`` (plus reading noise of std ``noise`` m) beside ``m = B q``."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-0.1, 0.1, (motions, 12))
    dq = rng.uniform(-0.02, 0.02, (motions, 12))
    p0, p1 = (x @ feature_jacobian.T + noise * rng.standard_normal((motions, len(feature_jacobian)))
              for x in (q, q + dq))
    m0, m1 = q @ material_jacobian.T, (q + dq) @ material_jacobian.T
    return CalibrationData(q=q, p=np.hstack([p0, m0]), dq=dq, dp=np.hstack([p1 - p0, m1 - m0]))


def test_the_oracle_maps_feature_errors_one_to_one_and_a_blurred_view_amplifies_them():
    rng = np.random.default_rng(1)
    material = rng.standard_normal((18, 12)) * 0.1
    oracle = observability(linear_motions(material, material), num_features=18)
    np.testing.assert_allclose(oracle.amplification[:12], 1.0, atol=1e-9)
    np.testing.assert_allclose(oracle.amplification[12:], 0.0, atol=1e-9)
    assert oracle.isotropic_gain == pytest.approx(1.0)
    assert oracle.feature_residual_mm < 1e-9 and oracle.material_step_mm > 1.0
    # features that see two joint directions 20 x weaker: a feature error there is a 20 x larger material error
    u, s, vt = np.linalg.svd(material, full_matrices=False)
    weak = u @ np.diag(s * np.r_[np.ones(10), 0.05, 0.05]) @ vt
    blurred = observability(linear_motions(weak, material), num_features=18)
    np.testing.assert_allclose(blurred.amplification[:2], 20.0, rtol=1e-6)
    np.testing.assert_allclose(blurred.amplification[2:12], 1.0, atol=1e-6)
    expected = np.linalg.norm(material @ np.linalg.pinv(weak)) / np.sqrt(12)
    assert blurred.isotropic_gain == pytest.approx(expected)


def test_reading_noise_shows_as_the_feature_residual_not_the_material_one():
    rng = np.random.default_rng(2)
    material = rng.standard_normal((18, 12)) * 0.1
    report = observability(linear_motions(material, material, noise=0.002, motions=2000), num_features=18)
    assert report.feature_residual_mm == pytest.approx(2.0 * np.sqrt(2), rel=0.05)  # two readings per motion
    assert report.material_residual_mm < 1e-9


def test_bad_splits_and_too_few_motions_are_refused():
    material = np.random.default_rng(3).standard_normal((18, 12))
    data = linear_motions(material, material, motions=30)
    for bad in (0, 36):
        with pytest.raises(ValueError, match="num_features"):
            observability(data, num_features=bad)
    with pytest.raises(ValueError, match="cannot determine"):
        observability(linear_motions(material, material, motions=8), num_features=18)


def test_on_the_task_env_the_oracle_features_are_the_material_points():
    env = gym.make("DOM-SlitOpen-v1", obs_mode="state", sim_backend="physx_cpu", render_backend="none")
    try:
        reader = FeatureReader(perception.make({"name": "oracle", "num_keypoints": 32}), env)
        obs, info = env.reset(seed=0)
        reader.select_roi(obs, info)
        data = calibrate(env, MaterialAlongside(reader), num_samples=16, hold_steps=1)
    finally:
        env.close()
    np.testing.assert_array_equal(data.dp[:, :18], data.dp[:, 18:])
    report = observability(data, num_features=18)
    assert report.isotropic_gain == pytest.approx(1.0) and report.material_step_mm > 0.1
