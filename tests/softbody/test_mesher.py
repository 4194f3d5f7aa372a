"""Voxel mesher: positive volumes, closed manifold outward surfaces, the topology of each cut, duplicated
slit nodes, exact sizes and clear errors."""

import numpy as np
import pytest

from dom_tasks.softbody import RemoveBox, Slit, TetMesh, sponge_l, sponge_slit, sponge_square_hole, voxel_sponge


def surface_edges(surface):
    edges = np.concatenate([surface[:, [0, 1]], surface[:, [1, 2]], surface[:, [2, 0]]])
    return edges


def euler_characteristic(surface):
    edges = np.unique(np.sort(surface_edges(surface), axis=1), axis=0)
    return len(np.unique(surface)) - len(edges) + len(surface)


def enclosed_volume(vertices, surface):
    """Divergence theorem: the volume enclosed by an outward-oriented closed surface."""
    a, b, c = (vertices[surface[:, i]].astype(np.float64) for i in range(3))
    return np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0


MESHES = {
    "box": (lambda: voxel_sponge((0.2, 0.12, 0.04), 0.01), 2, 0.2 * 0.12 * 0.04),
    "slit": (sponge_slit, 2, 0.2 * 0.12 * 0.04),
    "hole": (sponge_square_hole, 0, 0.2 * 0.15 * 0.04 - 0.05 * 0.05 * 0.04),
    "L": (sponge_l, 2, (0.2 * 0.05 + 0.07 * 0.05) * 0.04),
}


@pytest.mark.parametrize("name", MESHES)
def test_mesh_is_valid_closed_and_has_the_right_topology(name):
    build, chi, volume = MESHES[name]
    mesh = build()
    assert mesh.vertices.dtype == np.float32 and mesh.vertices.shape[1] == 3
    assert mesh.tets.dtype == np.int32 and mesh.surface.dtype == np.int32
    a, b, c, d = (mesh.vertices[mesh.tets[:, i]].astype(np.float64) for i in range(4))
    signed = np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0
    assert signed.min() > 0
    assert signed.sum() == pytest.approx(volume, rel=1e-5)
    # closed and manifold: every directed edge appears once and its reverse once (consistent orientation)
    directed = surface_edges(mesh.surface)
    keys = directed[:, 0].astype(np.int64) * mesh.num_nodes + directed[:, 1]
    reverse = directed[:, 1].astype(np.int64) * mesh.num_nodes + directed[:, 0]
    assert len(np.unique(keys)) == len(keys)
    assert np.array_equal(np.sort(keys), np.sort(reverse))
    assert euler_characteristic(mesh.surface) == chi
    # outward: the enclosed volume is positive and equals the tet volume
    assert enclosed_volume(mesh.vertices, mesh.surface) == pytest.approx(volume, rel=1e-5)
    # every surface triangle is a face of a tet
    tet_faces = {tuple(sorted(f)) for t in mesh.tets for f in ((t[0], t[1], t[2]), (t[0], t[1], t[3]),
                                                              (t[0], t[2], t[3]), (t[1], t[2], t[3]))}
    assert all(tuple(sorted(f)) in tet_faces for f in mesh.surface)


def test_box_sizes_and_node_counts():
    mesh = voxel_sponge((0.2, 0.12, 0.04), 0.01)
    assert mesh.num_nodes == 21 * 13 * 5 and mesh.num_tets == 6 * 20 * 12 * 4
    lo, hi = mesh.bounds()
    np.testing.assert_allclose(lo, [-0.1, -0.06, 0.0], atol=1e-7)
    np.testing.assert_allclose(hi, [0.1, 0.06, 0.04], atol=1e-7)


def test_slit_duplicates_the_cut_nodes_up_to_the_crack_front():
    length = 0.06
    mesh = sponge_slit(slit_length=length)
    v = mesh.vertices.astype(np.float64)
    _, inverse, counts = np.unique(np.round(v / 1e-6).astype(np.int64), axis=0, return_inverse=True,
                                   return_counts=True)
    doubled = v[counts[inverse.ravel()] == 2]
    assert np.all(counts <= 2)
    np.testing.assert_allclose(doubled[:, 0], 0.0, atol=1e-7)  # all on the slit plane x = 0
    assert doubled[:, 1].max() < -0.06 + length - 1e-4  # the crack front (y = -0.06 + length) is shared
    assert len(doubled) == 2 * 6 * 5  # 6 node rows along the slit x 5 through the thickness, twice
    # a partial-depth slit from the top keeps the bottom layer shared
    partial = voxel_sponge((0.2, 0.12, 0.04), 0.01, [Slit(x=0.0, length=length, depth=0.02)])
    assert partial.num_nodes == voxel_sponge().num_nodes + 6 * 2
    assert euler_characteristic(partial.surface) == 2


def test_region_helpers_pick_the_expected_nodes():
    mesh = voxel_sponge((0.2, 0.12, 0.04), 0.01)
    left = mesh.end_nodes(axis=0, side=-1, width=0.015)
    assert len(left) == 2 * 13 * 5 and np.all(mesh.vertices[left, 0] < -0.084)
    top = mesh.nodes_in_box([-np.inf, -np.inf, 0.04], [np.inf, np.inf, np.inf])
    assert len(top) == 21 * 13
    assert set(mesh.surface_node_ids) == set(np.unique(mesh.surface))
    local = mesh.surface_faces_local()
    np.testing.assert_array_equal(mesh.surface_node_ids[local], mesh.surface)


def test_bad_input_raises_value_error():
    with pytest.raises(ValueError):
        voxel_sponge((0.2, -0.1, 0.04))
    with pytest.raises(ValueError):
        voxel_sponge((0.2, 0.1, 0.04), 0.01, [RemoveBox((-1, -1, -1), (1, 1, 1))])
    with pytest.raises(ValueError):
        voxel_sponge((0.2, 0.1, 0.04), 0.01, [Slit(x=0.0, length=0.2)])
    with pytest.raises(ValueError):
        sponge_l(arm_width=0.2)
    with pytest.raises(ValueError):
        TetMesh.from_tets(np.zeros((4, 3)), np.array([[0, 1, 2, 3]]))
