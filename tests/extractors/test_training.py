"""The training loop: it learns (a small Key-Grid overfits a few clouds), resumes exactly, and logs."""

import csv

import numpy as np
import pytest
import torch

from perception.common.learned import LearnedExtractor
from perception.common.training import TrainConfig, train


def test_small_keygrid_overfits_a_few_deformed_boxes(build_small, boxes, tmp_path):
    extractor = build_small("keygrid")
    assert extractor.untrained
    clouds = boxes(4, seed=11)
    history = train(extractor, clouds, TrainConfig(steps=40, batch_size=4, lr=3e-3, log_every=1, progress=False),
                    tmp_path)
    first, last = np.mean([h["loss"] for h in history[:3]]), np.mean([h["loss"] for h in history[-3:]])
    print(f"keygrid loss over 40 steps: {first:.4f} -> {last:.4f}")
    assert last < 0.6 * first
    assert not extractor.untrained
    assert history[-1]["reconstruction"] < history[0]["reconstruction"]
    assert history[-1]["keypoints"] < history[0]["keypoints"]


def test_resumed_training_matches_an_uninterrupted_run(build_small, boxes, tmp_path):
    clouds = boxes(6, seed=12)
    config = TrainConfig(steps=6, batch_size=2, checkpoint_every=1, log_every=1, progress=False)
    straight = build_small("skeleton_merger")
    train(straight, clouds, config, tmp_path / "straight", dataset_hash="h")

    interrupted = build_small("skeleton_merger")
    train(interrupted, clouds, TrainConfig(**{**vars(config), "steps": 4}), tmp_path / "resumed", dataset_hash="h")
    resumed = build_small("skeleton_merger")  # fresh weights: the checkpoint must replace them
    history = train(resumed, clouds, config, tmp_path / "resumed", dataset_hash="h")

    assert [h["step"] for h in history] == list(range(1, 7))
    for a, b in zip(straight.net.state_dict().values(), resumed.net.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    with (tmp_path / "resumed" / "log.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == list(range(1, 7))
    saved = LearnedExtractor.load(tmp_path / "resumed" / "extractor.pt")
    assert saved.dataset_hash == "h"
    np.testing.assert_array_equal(saved(clouds), resumed(clouds))


def test_resuming_with_other_data_or_settings_is_refused(build_small, boxes, tmp_path):
    clouds = boxes(4)
    train(build_small("pointnet2"), clouds, TrainConfig(steps=1, batch_size=2, progress=False), tmp_path, "h1")
    with pytest.raises(ValueError, match="different run"):
        train(build_small("pointnet2"), clouds, TrainConfig(steps=2, batch_size=2, progress=False), tmp_path, "h2")
    with pytest.raises(ValueError, match="different run"):
        train(build_small("pointnet2"), clouds, TrainConfig(steps=2, batch_size=2, lr=0.1, progress=False), tmp_path,
              "h1")


def test_bad_settings_are_rejected(build_small, boxes, tmp_path):
    with pytest.raises(ValueError, match="at least 2"):
        train(build_small("keygrid"), boxes(4), TrainConfig(batch_size=1), tmp_path)
    with pytest.raises(ValueError, match="fewer than one batch"):
        train(build_small("keygrid"), boxes(3), TrainConfig(batch_size=4), tmp_path)
    with pytest.raises(ValueError, match="unknown optimiser"):
        train(build_small("keygrid"), boxes(4), TrainConfig(batch_size=2, optimiser="sgd"), tmp_path)


def test_a_time_limit_stops_with_a_usable_extractor_and_a_rerun_goes_on(build_small, boxes, tmp_path):
    clouds = boxes(4, seed=13)
    config = TrainConfig(steps=5, batch_size=2, log_every=1, progress=False)
    history = train(build_small("keygrid"), clouds, TrainConfig(**{**vars(config), "time_limit_s": 1e-9}), tmp_path)
    assert [h["step"] for h in history] == [1]
    stopped = LearnedExtractor.load(tmp_path / "extractor.pt")
    assert np.isfinite(stopped(clouds)).all()
    history = train(build_small("keygrid"), clouds, config, tmp_path)
    assert [h["step"] for h in history] == list(range(1, 6))
    elapsed = [h["elapsed_s"] for h in history]
    assert elapsed == sorted(elapsed) and elapsed[0] > 0


def test_a_non_positive_time_limit_is_rejected(build_small, boxes, tmp_path):
    with pytest.raises(ValueError, match="time_limit_s"):
        train(build_small("keygrid"), boxes(4), TrainConfig(batch_size=2, time_limit_s=0), tmp_path)


def farthest_point_views(dense: np.ndarray, points: int, views: int, seed: int = 0) -> np.ndarray:
    """``(S, views, points, 3)``: farthest-point subsets of each of ``dense (S, M, 3)``, each from a random start."""
    from dom_tasks.common.point_ops import farthest_point_sample

    rng = np.random.default_rng(seed)
    clouds = torch.from_numpy(dense)
    out = []
    for _ in range(views):
        start = torch.from_numpy(rng.integers(0, dense.shape[1], len(dense)))
        out.append(np.take_along_axis(dense, farthest_point_sample(clouds, points, start).numpy()[..., None], 1))
    return np.stack(out, axis=1)


def test_the_consistency_term_makes_keypoints_independent_of_the_sampling(build_small, boxes, tmp_path):
    views = farthest_point_views(boxes(6, points=512, seed=13), points=128, views=3)
    config = TrainConfig(steps=40, batch_size=3, lr=3e-3, log_every=1, progress=False)

    def spread(extractor) -> float:
        extractor.net.eval()
        with torch.no_grad():
            return extractor.consistency_loss(torch.from_numpy(views[:, 0]), torch.from_numpy(views[:, 1])).item()

    without, with_term, history = trained_without_and_with(build_small, views[:, 0], config,
                                                           {"consistency_weight": 5.0}, spread, tmp_path,
                                                           subsets=views[:, 1:])
    print(f"keypoint spread between samplings: without the term {without:.4f}, with {with_term:.4f}")
    assert with_term < 0.6 * without
    assert {"consistency", "reconstruction", "keypoints"} <= set(history[-1])
    assert history[-1]["reconstruction"] < history[0]["reconstruction"]  # still learns the shape


def trained_without_and_with(build_small, clouds, config, term, measure, tmp_path, **data):
    """Train two small Key-Grids from the same weights, without and with ``term`` (TrainConfig fields; ``data``:
    what the term needs); ``measure`` of each after training and the second one's history."""
    plain_run, weighted = build_small("keygrid"), build_small("keygrid")
    assert measure(plain_run) == measure(weighted) > 0  # the same initial weights
    train(plain_run, clouds, config, tmp_path / "plain")
    history = train(weighted, clouds, TrainConfig(**{**vars(config), **term}), tmp_path / "weighted", **data)
    return measure(plain_run), measure(weighted), history


def test_the_consistency_term_needs_matching_subsets(build_small, boxes, tmp_path):
    clouds = boxes(4)
    weighted = TrainConfig(steps=1, batch_size=2, progress=False, consistency_weight=1.0)
    with pytest.raises(ValueError, match="needs subsets"):
        train(build_small("pointnet2"), clouds, weighted, tmp_path)
    with pytest.raises(ValueError, match="subsets must be"):
        train(build_small("pointnet2"), clouds, weighted, tmp_path, subsets=clouds[:, None, :10])
    with pytest.raises(ValueError, match=">= 0"):
        train(build_small("pointnet2"), clouds, TrainConfig(batch_size=2, consistency_weight=-1.0), tmp_path)
    identical = torch.from_numpy(clouds)
    assert build_small("pointnet2").consistency_loss(identical, identical).item() == 0.0


def bending_sequences(episodes: int, frames: int, points: int = 128, seed: int = 0) -> np.ndarray:
    """``(episodes * frames, points, 3)`` m: a 10 x 6 x 2 cm box bending at a constant rate in each episode (its
    material moves linearly in time: zero second difference), each frame's surface points drawn afresh (as a
    camera's pixels fall on a moving surface differently each frame)."""
    rng = np.random.default_rng(seed)
    clouds = []
    for _ in range(episodes):
        stretch, shift = rng.uniform(0.8, 1.2, size=3), rng.uniform(-0.2, 0.2, size=3)
        bend = np.linspace(*rng.uniform(-4.0, 4.0, size=2), frames)
        for b in bend:
            unit = rng.uniform(-1.0, 1.0, size=(points, 3))
            face = rng.integers(0, 3, size=points)
            unit[np.arange(points), face] = rng.choice([-1.0, 1.0], size=points)
            xyz = unit * np.array([0.05, 0.03, 0.01]) * stretch
            xyz[:, 2] += b * xyz[:, 0] ** 2
            clouds.append(xyz + shift)
    return np.asarray(clouds, dtype=np.float32)


def test_the_smoothness_term_makes_keypoints_follow_a_smooth_motion_smoothly(build_small, tmp_path):
    clouds = bending_sequences(3, 5, seed=14)
    sequence = np.repeat(np.arange(3), 5)
    config = TrainConfig(steps=40, batch_size=3, lr=3e-3, log_every=1, progress=False)

    def roughness(extractor) -> float:  # mean second difference over every triplet of the motions
        extractor.net.eval()
        t = torch.from_numpy(clouds).reshape(3, 5, -1, 3)
        with torch.no_grad():
            return extractor.smoothness_loss(t[:, :-2].flatten(0, 1), t[:, 1:-1].flatten(0, 1),
                                             t[:, 2:].flatten(0, 1)).item()

    without, with_term, history = trained_without_and_with(build_small, clouds, config, {"smoothness_weight": 20.0},
                                                           roughness, tmp_path, sequence=sequence)
    print(f"keypoint second difference: without the term {without:.4f}, with {with_term:.4f}")
    assert with_term < 0.6 * without
    assert {"smoothness", "reconstruction", "keypoints"} <= set(history[-1])
    assert history[-1]["reconstruction"] < history[0]["reconstruction"]  # still learns the shape


def test_the_smoothness_term_needs_episodes_of_three_frames(build_small, boxes, tmp_path):
    clouds = boxes(4)
    weighted = TrainConfig(steps=1, batch_size=2, progress=False, smoothness_weight=1.0)
    with pytest.raises(ValueError, match="needs each frame's sequence"):
        train(build_small("pointnet2"), clouds, weighted, tmp_path)
    with pytest.raises(ValueError, match=r"sequence must be \(4,\)"):
        train(build_small("pointnet2"), clouds, weighted, tmp_path, sequence=np.zeros(3))
    with pytest.raises(ValueError, match="at least 3 consecutive frames"):
        train(build_small("pointnet2"), clouds, weighted, tmp_path, sequence=np.array([0, 0, 1, 1]))
    with pytest.raises(ValueError, match=">= 0"):
        train(build_small("pointnet2"), clouds, TrainConfig(batch_size=2, smoothness_weight=-1.0), tmp_path)
    still = torch.from_numpy(clouds)
    assert build_small("pointnet2").smoothness_loss(still, still, still).item() == 0.0
