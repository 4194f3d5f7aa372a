"""Cut features under load (the slit opens, the hole widens) and contact with the table and a block."""

import numpy as np
import pytest

from dom_tasks.softbody import SoftBodySim, StaticBox, TablePlane, sponge_slit, sponge_square_hole, voxel_sponge

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


def stretched_states(mesh, pulls, gravity=(0.0, 0.0, 0.0)):
    """Node positions (N, 3) with the x-ends grasped and each pulled apart by pull/2, in order."""
    sim = SoftBodySim(mesh, gravity=gravity)
    sim.add_grasp(mesh.end_nodes(axis=0, side=-1, width=0.015), IDENTITY)
    sim.add_grasp(mesh.end_nodes(axis=0, side=+1, width=0.015), IDENTITY)
    states = []
    for pull in pulls:
        target = np.stack([IDENTITY, IDENTITY])[None].copy()
        target[0, 0, 0], target[0, 1, 0] = -pull / 2, pull / 2
        status = sim.solve(target)
        assert status.all_converged, status.message
        states.append(sim.positions[0])
    return states


def test_slit_opens_monotonically_with_stretch():
    mesh = sponge_slit()
    v = mesh.vertices.astype(np.float64)
    mouth = np.flatnonzero(np.isclose(v[:, 0], 0.0, atol=1e-7) & np.isclose(v[:, 1], -0.06, atol=1e-7))
    assert len(mouth) == 2 * 5  # the two faces of the slit at the open edge, 5 nodes through the thickness
    order = np.lexsort((v[mouth, 2],))
    minus, plus = mouth[order][0::2], mouth[order][1::2]
    gaps = []
    for x in stretched_states(mesh, [0.0, 0.005, 0.01, 0.02, 0.03]):
        gaps.append(np.abs(x[plus, 0] - x[minus, 0]).mean())
    assert gaps[0] == pytest.approx(0.0, abs=1e-9)
    assert np.all(np.diff(gaps) > 1e-4), gaps
    # the slit carries no load: its faces open by much more than the material strain would
    assert gaps[-1] > 0.1 * 0.03


def test_square_hole_widens_along_the_stretch():
    mesh = sponge_square_hole()
    v = mesh.vertices.astype(np.float64)
    inner = np.abs(v[:, 1]) < 0.015
    left = np.flatnonzero(inner & np.isclose(v[:, 0], -0.02, atol=1e-7))
    right = np.flatnonzero(inner & np.isclose(v[:, 0], 0.03, atol=1e-7))
    widths = [x[right, 0].mean() - x[left, 0].mean() for x in stretched_states(mesh, [0.0, 0.01, 0.02])]
    assert widths[0] == pytest.approx(0.05, abs=1e-7)
    assert widths[0] < widths[1] < widths[2]


def test_sponge_rests_on_the_table_without_sinking():
    mesh = voxel_sponge((0.20, 0.06, 0.02), 0.01)
    sim = SoftBodySim(mesh, obstacles=(TablePlane(0.0),))
    sim.set_positions(mesh.vertices[None] + [0.0, 0.0, 0.002])
    sim.add_grasp(mesh.end_nodes(axis=0, side=-1, width=0.015), np.concatenate([[0, 0, 0.002], IDENTITY[3:]]))
    status = sim.solve(np.concatenate([[0, 0, 0.002], IDENTITY[3:]])[None, None])
    assert status.all_converged, status.message
    x = sim.positions[0]
    assert x[:, 2].min() > -2e-4  # penetration below the tolerance (a free cantilever would drop ~5 cm)
    far_bottom = mesh.nodes_in_box([0.05, -1, -1], [1, 1, 1e-6])
    np.testing.assert_allclose(x[far_bottom, 2], 0.0, atol=5e-4)  # lying on the table


def test_pressing_onto_a_block_wraps_the_sponge_around_it():
    mesh = voxel_sponge((0.20, 0.06, 0.02), 0.01)
    block = StaticBox(center=(0.0, 0.0, 0.015), half_extents=(0.02, 0.05, 0.015))
    lift = np.array([0.0, 0.0, 0.03])
    sim = SoftBodySim(mesh, obstacles=(TablePlane(0.0), block))
    sim.set_positions(mesh.vertices[None] + lift)
    start = np.concatenate([lift, IDENTITY[3:]])
    sim.add_grasp(mesh.end_nodes(axis=0, side=-1, width=0.015), start)
    sim.add_grasp(mesh.end_nodes(axis=0, side=+1, width=0.015), start)
    down = np.stack([start, start])[None].copy()
    down[0, :, 2] = 0.01  # ends pressed 2 cm below the block's top face
    status = sim.solve(down)
    assert status.all_converged, status.message
    x = sim.positions[0]
    bottom = np.isclose(mesh.vertices[:, 2], 0.0, atol=1e-7)
    over_block = bottom & (np.abs(mesh.vertices[:, 0]) < 0.015)
    assert x[over_block, 2].min() > 0.03 - 5e-4  # held up by the block's top
    ends = bottom & (np.abs(mesh.vertices[:, 0]) > 0.09)
    np.testing.assert_allclose(x[ends, 2], 0.01, atol=1e-9)  # grasped ends went down
    inside = np.all(np.abs(x - block.center) < np.array(block.half_extents) - 5e-4, axis=1)
    assert not inside.any()
    # between block and grasp the sponge bends down towards the ends
    beside = bottom & np.isclose(np.abs(mesh.vertices[:, 0]), 0.06, atol=1e-7)
    assert np.all(x[beside, 2] < 0.03 - 2e-3) and np.all(x[beside, 2] > 0.01)
