"""FPFH: pair angles computed by hand, histograms of a plane, invariance to rigid motion, tracking by matching."""

import numpy as np
import pytest

import perception
from perception.common.dataset import CloudDataset
from perception.common.metrics import evaluate
from perception.fpfh import FPFHExtractor, pair_features


def rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def box_surface(points: int = 1500, seed: int = 0) -> np.ndarray:
    """``(points, 3)`` m: random points on the top and the four sides of a 12 x 8 x 3 cm box (a sponge seen from
    above), with a 2 cm bump on the top so the surface has distinctive places."""
    rng = np.random.default_rng(seed)
    half = np.array([0.06, 0.04, 0.015])
    areas = np.array([4 * half[0] * half[1], 4 * half[0] * half[2], 4 * half[1] * half[2]])
    weights = np.r_[areas[0], areas[1], areas[1], areas[2], areas[2]]
    face = rng.choice(5, size=points, p=weights / weights.sum())
    cloud = rng.uniform(-1, 1, size=(points, 3)) * half
    cloud[face == 0, 2] = half[2]
    cloud[face == 1, 1], cloud[face == 2, 1] = half[1], -half[1]
    cloud[face == 3, 0], cloud[face == 4, 0] = half[0], -half[0]
    top = face == 0
    cloud[top, 2] += 0.02 * np.exp(-np.sum((cloud[top, :2] - [0.03, 0.01]) ** 2, axis=1) / 0.02 ** 2)
    return cloud


def test_pair_angles_match_a_hand_computed_pair():
    """n1 = z at the origin, p2 one unit along x with n2 tilted by a about y: n2 is closer to the joining line,
    so the pair is swapped (source n2, line -x): theta = a, alpha = 0, phi = -sin(a)."""
    a = 0.3
    z = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(pair_features(np.zeros(3), z, np.array([1.0, 0, 0]), z), [0.0, 0.0, 0.0], atol=1e-12)
    tilted = np.array([np.sin(a), 0.0, np.cos(a)])
    np.testing.assert_allclose(pair_features(np.zeros(3), z, np.array([1.0, 0, 0]), tilted),
                               [a, 0.0, -np.sin(a)], atol=1e-12)
    np.testing.assert_allclose(pair_features(np.zeros(3), z, np.zeros(3), z), 0.0)  # coincident points


def test_a_plane_puts_every_pair_in_the_middle_bins():
    """On a flat grid every pair has theta = alpha = phi = 0: each interior FPFH is 200 in bins 5, 16 and 27."""
    x, y = np.meshgrid(np.arange(30) * 0.003, np.arange(30) * 0.003)
    plane = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    descriptors = FPFHExtractor(radius=0.01).descriptors(plane)
    interior = np.all((plane[:, :2] > 0.02) & (plane[:, :2] < 0.067), axis=1)
    expected = np.zeros(33)
    expected[[5, 16, 27]] = 200.0
    np.testing.assert_allclose(descriptors[interior], np.broadcast_to(expected, (interior.sum(), 33)), atol=1e-9)


def test_descriptors_do_not_change_under_a_rotation_about_the_camera_axis_and_a_shift():
    cloud = box_surface()
    moved = cloud @ rotation_z(0.7).T + [0.3, -0.2, 0.05]
    extractor = FPFHExtractor()
    np.testing.assert_allclose(extractor.descriptors(moved), extractor.descriptors(cloud), atol=1e-6)


def test_keypoints_follow_a_rigidly_moved_and_reshuffled_cloud():
    """Matching descriptors to the template's finds the same surface points after the motion."""
    cloud = box_surface()
    extractor = perception.make({"name": "fpfh"})
    extractor.start_sequence(cloud)
    first = extractor(cloud)
    rotation, shift = rotation_z(0.4), np.array([0.05, 0.02, 0.0])
    order = np.random.default_rng(1).permutation(len(cloud))
    moved = (cloud @ rotation.T + shift)[order]
    np.testing.assert_allclose(extractor(moved), first @ rotation.T + shift, atol=1e-6)
    assert len({tuple(k) for k in np.round(first, 6)}) == 32, "unambiguous template points match themselves"
    batch = extractor(np.stack([cloud, moved]))
    np.testing.assert_allclose(batch[0], first, atol=1e-6)


def test_bad_options_and_templates_are_refused():
    with pytest.raises(ValueError, match="radius > 0"):
        FPFHExtractor(radius=0.0)
    with pytest.raises(ValueError, match="template needs"):
        FPFHExtractor().start_sequence(np.zeros((10, 3)))


def test_evaluation_starts_a_template_per_sequence_and_scores_rigid_tracking_perfectly():
    """Two sequences, each a box surface turning and shifting rigidly (its points are the material points):
    the tracked keypoints stay on their material points, and each sequence has its own template."""
    frames, sequence = [], []
    for index, seed in enumerate((0, 1)):
        cloud = box_surface(800, seed=seed)
        frames += [cloud @ rotation_z(0.1 * t).T + [0.004 * t, 0.0, 0.0] for t in range(4)]
        sequence += [index] * 4
    clouds = np.stack(frames).astype(np.float32)
    dataset = CloudDataset(clouds=clouds, material_points=clouds, rest_material_points=clouds[0],
                           sequence=sequence)
    extractor = FPFHExtractor()
    scores = evaluate(extractor, dataset)
    assert scores["drift_mm"] == pytest.approx(0.0, abs=1e-6)
    assert scores["pck@5mm"] == 1.0 and scores["jitter_mm"] == pytest.approx(0.0, abs=1e-3)
    last = FPFHExtractor()
    last.start_sequence(clouds[4])
    np.testing.assert_allclose(extractor.template, last.template)


def test_fpfh_names_the_points_it_needs_and_maps_an_empty_batch_to_an_empty_one():
    extractor = FPFHExtractor(num_keypoints=6, normal_neighbours=16)
    assert extractor.min_points == 16
    with pytest.raises(ValueError, match="FPFHExtractor: a cloud needs at least 16 points, got 5"):
        extractor(np.random.default_rng(0).uniform(size=(5, 3)))
    assert extractor(np.zeros((0, 64, 3))).shape == (0, 6, 3) and extractor.template is None
    assert FPFHExtractor(num_keypoints=40, normal_neighbours=16).min_points == 40
