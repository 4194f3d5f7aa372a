"""The oracle with reading noise (``perception.noise_mm``): its standard deviation, its seeding, and that the default
is the exact oracle."""

import gymnasium as gym
import numpy as np
import pytest

import control_plugins
import dom_tasks.envs  # noqa: F401  (registers the tasks)
import perception
from dom_experiments.config import compose_experiment
from dom_experiments.loop.features import FeatureReader
from dom_experiments.loop.trial import TrialConfig, run_trial

POINTS = np.random.default_rng(0).uniform(-0.1, 0.1, size=(32, 3)).astype(np.float32)


def oracle(**options):
    return perception.make({"name": "oracle", "num_keypoints": 32, **options})


def test_the_default_oracle_returns_the_points_bit_for_bit_and_draws_nothing():
    exact = oracle()
    state = exact.rng.bit_generator.state
    np.testing.assert_array_equal(exact(POINTS), POINTS)
    exact.reseed(3)
    np.testing.assert_array_equal(exact(POINTS), POINTS)
    assert compose_experiment(["perception=oracle"])["perception"]["noise_mm"] == 0.0
    assert oracle(noise_mm=0.0).rng.bit_generator.state == state  # never drawn from


def test_the_reading_noise_has_the_configured_std_per_coordinate():
    noisy = oracle(noise_mm=2.8)
    noisy.reseed(0)
    readings = np.stack([noisy(POINTS) for _ in range(3000)]).astype(np.float64) - POINTS  # (3000, 32, 3) m
    count = readings.size
    # the std of a Gaussian sample of size N has a relative standard error 1 / sqrt(2 N); allow 4 of them
    assert readings.std() == pytest.approx(2.8e-3, rel=4 / np.sqrt(2 * count))
    assert abs(readings.mean()) < 4 * 2.8e-3 / np.sqrt(count)
    per_axis = readings.reshape(-1, 3).std(axis=0)
    np.testing.assert_allclose(per_axis, 2.8e-3, rtol=4 / np.sqrt(2 * count / 3))
    # independent between coordinates and between readings
    flat = readings.reshape(len(readings), -1)
    assert np.abs(np.corrcoef(flat[:, :6].T) - np.eye(6)).max() < 0.08
    assert abs(np.corrcoef(flat[1:, 0], flat[:-1, 0])[0, 1]) < 0.08


def test_the_noise_is_seeded_by_the_trial_seed_or_by_noise_seed():
    a, b = oracle(noise_mm=2.8), oracle(noise_mm=2.8)
    a.reseed(7)
    b.reseed(7)
    np.testing.assert_array_equal([a(POINTS) for _ in range(3)], [b(POINTS) for _ in range(3)])
    b.reseed(8)
    assert not np.array_equal(a(POINTS), b(POINTS))
    fixed, other = oracle(noise_mm=2.8, noise_seed=5), oracle(noise_mm=2.8, noise_seed=5)
    fixed.reseed(1)
    other.reseed(2)  # a noise_seed wins over the trial's seed
    np.testing.assert_array_equal(fixed(POINTS), other(POINTS))
    for bad in ({"noise_mm": -1.0}, {"noise_mm": float("nan")}, {"noise_seed": -2}, {"noise_seed": 1.5}):
        with pytest.raises(ValueError, match="oracle: noise"):
            oracle(**bad)


def test_trials_with_the_same_seed_read_the_same_noise_and_the_targets_none():
    env = gym.make("DOM-SlitOpen-v1", obs_mode="state", sim_backend="physx_cpu", render_backend="none",
                   stage_switch="perceived")
    try:
        def trial(seed, **options):
            reader = FeatureReader(oracle(noise_mm=2.8, **options), env)
            return run_trial(env, reader, control_plugins.make({"name": "hold"}),
                             TrialConfig(seed=seed, duration_s=0.3, hold_s=10.0), progress=False)

        first, again = trial(0), trial(0)
        for key in ("p", "p_star", "true_error_norm"):
            np.testing.assert_array_equal(first[key], again[key])
        other = trial(0, noise_seed=11)  # the same scene (seed 0), another noise sequence
        assert not np.array_equal(first["p"], other["p"])
        np.testing.assert_array_equal(first["p_star"], other["p_star"])  # the recorded target is read exactly
        env.reset(seed=0)
        truth = env.unwrapped.evaluate()["features"][0].numpy()  # the ground-truth ROI, under hold: at rest
        deviation = first["p"] - truth
        assert 0.5e-3 < deviation.std() < 6e-3 and np.abs(deviation).max() < 0.02
    finally:
        env.close()
