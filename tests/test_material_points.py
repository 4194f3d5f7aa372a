"""Material points mean the same material at every mesh pitch: on the default mesh they are its nodes, exactly;
on a coarser one they are embedded in the tets that hold them, on their own side of a slit."""

import numpy as np
import pytest
import torch

from dom_tasks.tasks.letter_shape import LetterShapeEnv
from dom_tasks.tasks.material_points import MaterialPoints
from dom_tasks.tasks.options import SpongeTaskOptions
from dom_tasks.tasks.placement import place_task_sponge
from dom_tasks.tasks.slit_open import SlitOpenEnv
from dom_tasks.tasks.square_grab import SquareGrabEnv

SPECS = {cls.__name__: cls.task_spec for cls in (SlitOpenEnv, SquareGrabEnv, LetterShapeEnv)}


def test_on_the_default_mesh_the_points_are_its_nodes_exactly():
    points = MaterialPoints.of_nodes(np.array([3, 0, 7]))
    x = np.random.default_rng(0).normal(size=(2, 9, 3))
    np.testing.assert_array_equal(points.positions(x), x[:, [3, 0, 7]])
    np.testing.assert_array_equal(points.positions_torch(torch.from_numpy(x)).numpy(), x[:, [3, 0, 7]])
    np.testing.assert_array_equal(points.node_ids, [3, 0, 7])


@pytest.mark.parametrize("name", SPECS)
def test_a_coarse_mesh_holds_the_default_meshes_points_at_rest(name):
    default, coarse = place_task_sponge(SPECS[name]), place_task_sponge(SPECS[name], 0.02)
    assert coarse.mesh.vertices.shape[0] < default.mesh.vertices.shape[0] / 4
    expected = default.material_points.positions(default.mesh.vertices.astype(np.float64))
    np.testing.assert_allclose(coarse.material_points.positions(coarse.mesh.vertices.astype(np.float64)), expected,
                               atol=1e-6)  # m (the float32 vertices)
    assert np.all(coarse.material_points.weights >= 0)
    np.testing.assert_allclose(coarse.material_points.weights.sum(axis=1), 1.0)
    np.testing.assert_array_equal(coarse.roi, default.roi)


def test_a_point_on_a_slit_face_is_embedded_on_its_own_side():
    spec = SPECS["SlitOpenEnv"]
    default_rest, coarse_rest = spec.make_mesh(), spec.make_mesh(pitch=0.02)
    vertices = default_rest.vertices.astype(np.float64)
    sides = np.array([np.sign(round(vertices[default_rest.tets[np.any(default_rest.tets == node, axis=1)]]
                                    .mean(axis=(0, 1))[0], 6)) for node in range(len(vertices))])
    on_slit = np.flatnonzero(np.isclose(vertices[:, 0], 0.0, atol=1e-6) & (sides != 0))  # a slit face's nodes
    assert len(on_slit) >= 2 and {-1.0, 1.0} <= set(sides[on_slit])
    embedded = MaterialPoints.embed(coarse_rest, default_rest, on_slit)
    centres = coarse_rest.vertices[embedded.nodes].astype(np.float64).mean(axis=1)  # of the holding tets
    np.testing.assert_array_equal(np.sign(centres[:, 0]), sides[on_slit])


def test_the_pitch_option_is_checked():
    with pytest.raises(ValueError, match="mesh_pitch"):
        SpongeTaskOptions(mesh_pitch=0.0)
    with pytest.raises(ValueError, match="mesh_pitch"):
        SpongeTaskOptions(mesh_pitch=0.05)


def test_a_batched_env_on_the_coarse_mesh_starts_where_the_default_one_does_and_steps():
    from dom_tasks.batched import BatchedSpongeEnv

    envs = {pitch: BatchedSpongeEnv("DOM-SlitOpen-v1", num_envs=1, obs_mode="state", mesh_pitch=pitch)
            for pitch in (0.01, 0.02)}
    for env in envs.values():
        env.reset(seed=0)
    assert envs[0.02].sim.num_nodes == 240 and envs[0.01].sim.num_nodes == 1395
    start = {pitch: env.material_points()[0].numpy() for pitch, env in envs.items()}
    assert np.abs(start[0.02] - start[0.01]).max() < 1e-4  # m (measured 0.02 mm: both hang between the clamps)
    _, _, terminated, truncated, info = envs[0.02].step(torch.full((1, 12), 0.03))
    assert not terminated.any() and not truncated.any() and not info["fail"].any()
    assert envs[0.02].fem_status.all_converged
