"""Pose helpers: the rotation matrix of a quaternion rotates as the quaternion does, and the grasped nodes'
positions follow their frames."""

import numpy as np

from dom_tasks.softbody import SoftBodySim, voxel_sponge
from dom_tasks.softbody.poses import quat_rotate, quat_to_matrix


def test_the_rotation_matrix_of_a_quaternion_rotates_as_the_quaternion():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(4, 5, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    v = rng.normal(size=(4, 5, 3))
    np.testing.assert_allclose(np.einsum("...ij,...j->...i", quat_to_matrix(q), v), quat_rotate(q, v), atol=1e-14)
    rotation = quat_to_matrix(q)
    np.testing.assert_allclose(rotation @ np.swapaxes(rotation, -1, -2), np.broadcast_to(np.eye(3), rotation.shape),
                               atol=1e-14)


def test_grasped_nodes_follow_their_frames():
    mesh = voxel_sponge((0.1, 0.04, 0.02), 0.01)
    sim = SoftBodySim(mesh, num_envs=2)
    ends = [mesh.end_nodes(axis=0, side=s, width=0.015) for s in (-1, 1)]
    identity = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    for nodes in ends:
        sim.add_grasp(nodes, identity)
    half = np.radians(30.0) / 2
    poses = np.tile(identity, (2, 2, 1))
    poses[1, 1] = [0.01, -0.02, 0.03, np.cos(half), 0.0, np.sin(half), 0.0]  # env 1, grasp 1: moved and turned
    moved = sim.solver.model.grasps.node_positions(poses)
    rest = mesh.vertices[np.concatenate(ends)]
    np.testing.assert_allclose(moved[0], rest, atol=1e-15)
    k = len(ends[0])
    np.testing.assert_allclose(moved[1, :k], rest[:k], atol=1e-15)
    expected = poses[1, 1, :3] + quat_rotate(np.broadcast_to(poses[1, 1, 3:], (len(ends[1]), 4)), rest[k:])
    np.testing.assert_allclose(moved[1, k:], expected, atol=1e-15)
