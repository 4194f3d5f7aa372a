"""The Controller and KeypointExtractor interfaces reject wrong shapes and values with clear errors."""

import numpy as np
import pytest
import torch

import control_plugins
import perception
from control_plugins import Controller, ControlObservation
from perception import KeypointExtractor


def observation(**changes):
    fields = dict(t=0.5, dt=0.1, q=np.zeros(12), p=np.zeros(18), p_star=np.full(18, 0.01), stage=0)
    fields.update(changes)
    return ControlObservation(**fields)


def test_observation_error_is_p_minus_p_star():
    obs = observation(p=np.arange(18.0), p_star=np.ones(18))
    np.testing.assert_allclose(obs.error, np.arange(18.0) - 1.0)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"q": np.zeros(11)}, r"q must have shape \(12,\), got \(11,\)"),
        ({"q": np.zeros((2, 6))}, r"q must have shape \(12,\)"),
        ({"p": np.zeros(17), "p_star": np.zeros(17)}, r"p must have shape \(3n,\)"),
        ({"p": np.zeros(0), "p_star": np.zeros(0)}, r"p must have shape \(3n,\) with n >= 1"),
        ({"p_star": np.zeros(15)}, r"p_star must have shape \(18,\)"),
        ({"p": np.full(18, np.nan)}, "p contains NaN"),
        ({"q": np.r_[np.zeros(11), np.inf]}, "q contains NaN or inf"),
        ({"dt": 0.0}, "dt must be finite and > 0"),
        ({"t": -1.0}, "t must be finite and >= 0"),
        ({"stage": -1}, "stage must be a non-negative int, got -1"),
        ({"stage": "x"}, "stage must be a non-negative int, got 'x'"),
        ({"stage": True}, "stage must be a non-negative int, got True"),
        ({"stage": 1.0}, "stage must be a non-negative int, got 1.0"),
        ({"stage": None}, "stage must be a non-negative int, got None"),
        ({"stage": np.int64(-2)}, "stage must be a non-negative int, got -2"),
    ],
)
def test_observation_rejects_bad_fields(changes, message):
    with pytest.raises(ValueError, match=message):
        observation(**changes)


def test_observation_takes_numpy_integer_stages_as_int():
    for stage in (np.int64(2), np.uint8(2), 2):
        obs = observation(stage=stage)
        assert obs.stage == 2 and type(obs.stage) is int


class Returns(Controller):
    def __init__(self, command):
        self.command = command

    def compute(self, obs):
        return self.command


def test_act_checks_the_command_shape_and_values():
    assert Returns(np.ones(12)).act(observation()).shape == (12,)
    with pytest.raises(RuntimeError, match=r"returned q_dot \(6,\), expected \(12,\)"):
        Returns(np.ones(6)).act(observation())
    with pytest.raises(RuntimeError, match="non-finite"):
        Returns(np.full(12, np.nan)).act(observation())
    with pytest.raises(TypeError, match="takes a ControlObservation"):
        Returns(np.ones(12)).act({"q": np.zeros(12)})


def test_hold_commands_zero():
    ctrl = control_plugins.make("hold")
    ctrl.reset({"stage": 0})
    np.testing.assert_array_equal(ctrl.act(observation()), np.zeros(12))


class Centroid(KeypointExtractor):
    """One keypoint: the centroid (a reference answer is trivial to compute)."""

    num_keypoints = 1

    def extract_batch(self, cloud):
        return cloud.mean(dim=1, keepdim=True)


class WrongCount(Centroid):
    num_keypoints = 2


def test_extractor_unbatched_and_batched_numpy_and_torch():
    rng = np.random.default_rng(0)
    cloud = rng.normal(size=(4, 50, 3)).astype(np.float32)
    single = Centroid()(cloud[0])
    assert isinstance(single, np.ndarray) and single.shape == (1, 3)
    np.testing.assert_allclose(single[0], cloud[0].mean(axis=0), rtol=1e-5, atol=1e-6)
    batched = Centroid()(torch.from_numpy(cloud))
    assert isinstance(batched, torch.Tensor) and batched.shape == (4, 1, 3)
    torch.testing.assert_close(batched[:, 0], torch.from_numpy(cloud.mean(axis=1)))


@pytest.mark.parametrize(
    ("cloud", "message"),
    [
        (np.zeros((10, 2)), r"expected points \(N, 3\) or \(B, N, 3\), got \(10, 2\)"),
        (np.zeros(3), r"got \(3,\)"),
        (np.zeros((0, 3)), "empty point set"),
        (np.full((5, 3), np.nan), "NaN or inf"),
    ],
)
def test_extractor_rejects_bad_clouds(cloud, message):
    with pytest.raises(ValueError, match=message):
        Centroid()(cloud)


def test_extractor_takes_nested_lists_like_numpy():
    cloud = np.random.default_rng(2).normal(size=(3, 20, 3)).astype(np.float32)
    for points in (cloud.tolist(), cloud[0].tolist(), [tuple(p) for p in cloud[0]]):
        out = Centroid()(points)
        assert isinstance(out, np.ndarray) and out.dtype == np.float32
        np.testing.assert_array_equal(out, Centroid()(np.asarray(points, dtype=np.float32)))
    with pytest.raises(ValueError, match=r"Centroid: points must be numbers shaped \(N, 3\) or \(B, N, 3\)"):
        Centroid()([[0.0, 0.0, 0.0], [1.0, 2.0]])  # ragged
    with pytest.raises(ValueError, match="Centroid: points must be numbers"):
        Centroid()([["a", "b", "c"]])


def test_extractor_maps_an_empty_batch_to_an_empty_batch():
    out = Centroid()(np.zeros((0, 50, 3)))
    assert isinstance(out, np.ndarray) and out.shape == (0, 1, 3) and out.dtype == np.float32
    tensor = Centroid()(torch.zeros(0, 50, 3, dtype=torch.float64))
    assert isinstance(tensor, torch.Tensor) and tensor.shape == (0, 1, 3) and tensor.dtype == torch.float32
    with pytest.raises(ValueError, match=r"expected points \(N, 3\) or \(B, N, 3\), got \(0,\)"):
        Centroid()([])
    with pytest.raises(ValueError, match="empty point set"):
        Centroid()(np.zeros((0, 0, 3)))


class NeedsFive(Centroid):
    min_points = 5


def test_extractor_names_its_minimum_number_of_points():
    assert NeedsFive()(np.zeros((2, 5, 3))).shape == (2, 1, 3)
    with pytest.raises(ValueError, match="NeedsFive: a cloud needs at least 5 points, got 4"):
        NeedsFive()(np.zeros((2, 4, 3)))
    with pytest.raises(ValueError, match="needs at least 5 points, got 4"):
        NeedsFive()(torch.zeros(4, 3))


def test_extractor_output_shape_is_checked():
    with pytest.raises(RuntimeError, match=r"returned \(1, 1, 3\), expected \(1, 2, 3\)"):
        WrongCount()(np.zeros((5, 3)))


def test_oracle_returns_the_material_points_it_is_given():
    oracle = perception.make({"name": "oracle", "num_keypoints": 32})
    assert oracle.input_key == "material_points"
    points = np.random.default_rng(1).uniform(-0.1, 0.1, size=(32, 3)).astype(np.float32)
    np.testing.assert_array_equal(oracle(points), points)
    with pytest.raises(ValueError, match="oracle expects 32 material points, got 31"):
        oracle(points[:31])


def test_only_a_learned_extractor_without_weights_is_untrained(tmp_path):
    assert not perception.make("oracle").untrained
    small = {"name": "pointnet2", "num_keypoints": 4, "levels": [{"centroids": 8, "radii": [0.5], "samples": [4],
                                                                  "mlps": [[8]]}], "propagation": [[8]], "head": [8],
             "decoder": [[8]], "reconstruction_mlp": [8]}
    fresh = perception.make(small)
    assert fresh.untrained
    fresh.save(tmp_path / "x.pt")
    assert not perception.make({**small, "weights": str(tmp_path / "x.pt")}).untrained


def test_untrained_extractor_has_nothing_to_save(tmp_path):
    with pytest.raises(TypeError, match="no trained state"):
        perception.make("oracle").save(tmp_path / "x.pt")
