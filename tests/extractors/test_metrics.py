"""Consistency metrics on constructed sequences whose answers are known by hand."""

import numpy as np
import pytest

import perception
from perception.common.dataset import CloudDataset, file_hash
from perception.common.metrics import (
    coverage,
    distance_to_material,
    evaluate,
    inclusivity,
    inference_latency_ms,
    jitter,
    material_space_drift,
    pck,
    roughness,
)

T = 11
REST = np.stack([np.arange(0.0, 0.2, 0.01), np.zeros(20), np.zeros(20)], axis=1)  # 20 points, 1 cm apart on x


def sliding_material():
    """The material translates by +1 mm in x per frame: after 10 frames it has moved one spacing."""
    return np.stack([REST + [0.001 * t, 0.0, 0.0] for t in range(T)])


def test_keypoints_glued_to_material_points_score_perfectly():
    material = sliding_material()
    keypoints = material[:, [3, 8, 15]] + [0.0, 0.002, 0.0]  # 2 mm off the line, carried along
    assert material_space_drift(keypoints, material, REST) == pytest.approx(np.zeros(3), abs=1e-12)
    assert distance_to_material(keypoints, material) == pytest.approx(np.full((T, 3), 0.002))
    assert jitter(keypoints, material) == pytest.approx(0.0, abs=1e-12)
    assert pck(keypoints, material, [0.001, 0.003]) == {0.001: 0.0, 0.003: 1.0}


def test_keypoints_fixed_in_space_slip_over_the_sliding_material():
    material = sliding_material()
    keypoints = np.repeat(REST[None, [3, 8]] + [0.0004, 0.0, 0.0], T, axis=0)  # never move
    # nearest material index goes from 3 to 2 once 0.001 t - 0.0004 > 0.0104 - 0.001 t, i.e. t > 5.4: 5 frames
    drift = material_space_drift(keypoints, material, REST)
    assert drift == pytest.approx(np.full(2, 0.01 * 5 / T))
    assert jitter(keypoints, material) == pytest.approx(0.001)
    error = np.abs(0.0004 - 0.001 * np.arange(T))  # distance to the frame-0 material point as it moves away
    assert pck(keypoints, material, [0.0035])[0.0035] == pytest.approx(np.mean(error < 0.0035))


def test_inclusivity_and_coverage():
    cloud = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0]]])
    keypoints = np.array([[[0.0, 0.0, 0.0], [0.5, 0.5, 0.5], [0.001, 0.0, 0.0], [0.5, 0.0, 0.0]]])
    assert inclusivity(keypoints, cloud, threshold=0.01) == pytest.approx(0.5)
    assert coverage(keypoints, cloud) == pytest.approx(0.5 * 0.5 * 0.5)  # box [0, .5]^3 inside [0, 1]^3
    flat_cloud, flat_keypoints = cloud * [1.0, 1.0, 0.0], keypoints * [1.0, 1.0, 0.0]
    assert coverage(flat_keypoints, flat_cloud) == pytest.approx(0.5 * 0.5)  # a planar cloud: areas
    assert coverage(flat_keypoints * 0.0, flat_cloud) == 0.0  # keypoints collapsed to one point


def test_evaluate_runs_an_extractor_over_the_sequences_of_a_dataset(tmp_path, build_small, boxes):
    clouds = boxes(6, points=64, seed=4)
    dataset = CloudDataset(clouds=clouds, material_points=clouds[:, :20], config={"task": "synthetic"},
                           sequence=[0, 0, 0, 1, 1, 1], rest_material_points=clouds[0, :20])
    path = dataset.save(tmp_path / "eval")
    loaded = CloudDataset.load(path)
    assert loaded.config == {"task": "synthetic"} and len(file_hash(path)) == 64
    assert [(s.start, s.stop) for s in loaded.sequences()] == [(0, 3), (3, 6)]
    scores = evaluate(build_small("keygrid"), loaded)
    assert set(scores) >= {"drift_mm", "jitter_mm", "roughness_mm", "material_roughness_mm", "cloud_roughness_mm",
                           "inclusivity", "coverage", "pck@10mm"}
    assert all(np.isfinite(v) for v in scores.values())
    assert inference_latency_ms(build_small("keygrid"), clouds[0], repeats=3, warmup=1) > 0
    with pytest.raises(ValueError, match="reads 'material_points'"):
        evaluate(perception.make("oracle", num_keypoints=20), loaded)


def test_dataset_rejects_bad_arrays():
    with pytest.raises(ValueError, match="material_points must be"):
        CloudDataset(clouds=np.zeros((2, 5, 3)), material_points=np.zeros((3, 4, 3)))
    with pytest.raises(ValueError, match="consecutive"):
        CloudDataset(clouds=np.zeros((3, 5, 3)), material_points=np.zeros((3, 4, 3)), sequence=[0, 1, 0])
    with pytest.raises(ValueError, match="NaN"):
        CloudDataset(clouds=np.full((1, 5, 3), np.nan), material_points=np.zeros((1, 4, 3)))
    with pytest.raises(ValueError, match="subsets must be"):
        CloudDataset(clouds=np.zeros((2, 5, 3)), material_points=np.zeros((2, 4, 3)), subsets=np.zeros((2, 1, 4, 3)))
    with pytest.raises(ValueError, match="subsets contain NaN"):
        CloudDataset(clouds=np.zeros((2, 5, 3)), material_points=np.zeros((2, 4, 3)),
                     subsets=np.full((2, 1, 5, 3), np.inf))


def test_dataset_subsets_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    dataset = CloudDataset(clouds=rng.random((3, 5, 3)), material_points=rng.random((3, 4, 3)),
                           subsets=rng.random((3, 2, 5, 3)))
    loaded = CloudDataset.load(dataset.save(tmp_path / "train"))
    np.testing.assert_array_equal(loaded.subsets, dataset.subsets.astype(np.float32))
    assert CloudDataset(clouds=dataset.clouds, material_points=dataset.material_points).subsets is None


def test_roughness_is_zero_at_constant_velocity_and_the_acceleration_otherwise():
    t = np.arange(6, dtype=np.float64)[:, None, None]
    start, velocity = np.random.default_rng(3).normal(size=(2, 4, 3))
    assert roughness(start + velocity * t) == pytest.approx(0.0, abs=1e-12)
    acceleration = np.array([0.0, 3e-4, 4e-4])  # m per frame^2: second difference of 0.5 a t^2 is a
    assert roughness(start + 0.5 * acceleration * t**2) == pytest.approx(5e-4)
    with pytest.raises(ValueError, match="at least 3 frames"):
        roughness(start[None].repeat(2, axis=0))
