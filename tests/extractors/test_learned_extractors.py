"""The learned extractors (keygrid, pointnet2, skeleton_merger) on small configs: shapes, gradients, geometry,
save/load."""

import numpy as np
import pytest
import torch
from scipy.spatial import Delaunay

import perception
from perception.common.learned import LearnedExtractor, normalise

PLUGINS = ["keygrid", "pointnet2", "skeleton_merger"]


@pytest.mark.parametrize("name", PLUGINS)
def test_shapes_and_every_parameter_gets_a_gradient(name, build_small, boxes):
    extractor = build_small(name)
    clouds = torch.from_numpy(boxes(3))
    assert extractor(clouds).shape == (3, 6, 3)
    assert extractor(clouds[0].numpy()).shape == (6, 3)
    extractor.net.train()
    losses = extractor.losses(clouds)
    assert all(v.ndim == 0 and torch.isfinite(v) for v in losses.values())
    losses["loss"].backward()
    missing = [n for n, p in extractor.net.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert not missing, f"parameters without gradient: {missing}"


@pytest.mark.parametrize("name", PLUGINS)
def test_keypoints_lie_in_the_convex_hull_of_the_cloud(name, build_small, boxes):
    extractor = build_small(name)
    clouds = boxes(2, seed=5)
    keypoints = extractor(clouds)
    for cloud, kp in zip(clouds, keypoints, strict=True):
        assert (Delaunay(cloud.astype(np.float64)).find_simplex(kp.astype(np.float64), tol=1e-7) >= 0).all()


def test_keypoints_follow_a_translation_and_scaling_of_the_cloud(build_small, boxes):
    extractor = build_small("keygrid")
    clouds = boxes(2, seed=7)
    moved = 3.0 * clouds + np.array([0.5, -1.0, 2.0], dtype=np.float32)
    np.testing.assert_allclose(extractor(moved), 3.0 * extractor(clouds) + np.array([0.5, -1.0, 2.0]), atol=1e-5)


@pytest.mark.parametrize("name", ["keygrid", "pointnet2", "skeleton_merger"])
def test_keypoints_do_not_depend_on_the_order_of_the_points(name, build_small, boxes):
    extractor = build_small(name)
    clouds = boxes(2, seed=8)
    order = np.random.default_rng(9).permutation(clouds.shape[1])
    np.testing.assert_allclose(extractor(clouds[:, order]), extractor(clouds), atol=1e-6)


def test_normalise_maps_into_the_unit_cube_with_one_scale():
    cloud = torch.tensor([[[0.0, 0.0, 0.0], [4.0, 1.0, 0.5], [2.0, 0.0, 0.1]]])
    x, centre, scale = normalise(cloud)
    assert x.abs().max() == pytest.approx(1.0)
    torch.testing.assert_close(centre, torch.tensor([[[2.0, 0.5, 0.25]]]))
    assert scale.item() == pytest.approx(2.0)
    with pytest.raises(ValueError, match="zero extent"):
        normalise(torch.ones(1, 5, 3))


@pytest.mark.parametrize("name", PLUGINS)
def test_save_load_round_trip_gives_identical_keypoints(name, tmp_path, build_small, boxes):
    extractor = build_small(name)
    extractor.net.train()
    extractor.losses(torch.from_numpy(boxes(4)))  # move the BatchNorm running statistics off their init
    extractor.save(tmp_path / "model.pt", dataset_hash="abc")
    clouds = boxes(2, seed=9)
    for loaded in (type(extractor).load(tmp_path / "model.pt"), LearnedExtractor.load(tmp_path / "model.pt")):
        assert type(loaded) is type(extractor) and loaded.dataset_hash == "abc"
        np.testing.assert_array_equal(loaded(clouds), extractor(clouds))
    rebuilt = build_small(name, weights=str(tmp_path / "model.pt"))
    np.testing.assert_array_equal(rebuilt(clouds), extractor(clouds))


def test_loading_checks_the_plugin_and_the_config(tmp_path, build_small):
    build_small("keygrid").save(tmp_path / "model.pt")
    with pytest.raises(ValueError, match="holds a 'keygrid' extractor"):
        type(build_small("pointnet2")).load(tmp_path / "model.pt")
    with pytest.raises(ValueError, match="trained with config"):
        build_small("keygrid", nu=0.02, weights=str(tmp_path / "model.pt"))
    with pytest.raises(FileNotFoundError, match="no checkpoint at .*missing.pt"):
        build_small("keygrid", weights=str(tmp_path / "missing.pt"))


def test_default_configs_build_the_paper_sized_networks():
    for name in PLUGINS:
        extractor = perception.make(name)
        assert extractor.num_keypoints == 32
        assert (extractor.net.encoder.edges is None) == (name == "pointnet2")
        assert [sa.centroids for sa in extractor.net.encoder.backbone.levels] == [1024, 256, 64, 16]


@pytest.mark.parametrize("name", PLUGINS)
def test_too_few_points_an_empty_batch_and_lists_have_clear_answers(name, build_small, boxes):
    extractor = build_small(name)  # its first set-abstraction level samples 32 centroids
    assert extractor.min_points == 32
    with pytest.raises(ValueError, match=rf"{type(extractor).__name__}: a cloud needs at least 32 points, got 20"):
        extractor(boxes(2, points=20))
    with pytest.raises(ValueError, match="needs at least 32 points, got 1"):
        extractor(boxes(1, points=1)[0])
    assert extractor(np.zeros((0, 64, 3), dtype=np.float32)).shape == (0, 6, 3)
    assert extractor(torch.zeros(0, 64, 3)).shape == (0, 6, 3)
    clouds = boxes(2, points=64)
    np.testing.assert_array_equal(extractor(clouds.tolist()), extractor(clouds))
