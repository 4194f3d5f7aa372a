"""Each env of a batched soft body has its own factorisation, refreshed when its own convergence slows: an env
of a batch takes the same Newton steps as the same sponge alone, bit for bit, whatever the other envs do."""

import numpy as np

from dom_tasks.softbody import SoftBodySim, voxel_sponge

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
MESH = voxel_sponge((0.16, 0.06, 0.03), 0.01)
MOTIONS = (np.array([0.8, 0.0, 0.6]), np.array([-0.3, 0.9, 0.2]))  # per env, the moving grasp's direction


def sim(num_envs):
    s = SoftBodySim(MESH, num_envs=num_envs)
    s.add_grasp(MESH.end_nodes(axis=0, side=-1, width=0.015), IDENTITY)
    s.add_grasp(MESH.end_nodes(axis=0, side=+1, width=0.015), IDENTITY)
    return s


def targets(step, envs):
    poses = np.tile(IDENTITY, (len(envs), 2, 1))
    for row, env in enumerate(envs):
        poses[row, 1, :3] += 0.0015 * step * MOTIONS[env] / np.linalg.norm(MOTIONS[env])
    return poses


def test_an_env_of_a_batch_takes_the_steps_it_takes_alone():
    batch, alone = sim(2), [sim(1), sim(1)]
    for step in range(1, 16):
        assert batch.solve(targets(step, [0, 1])).all_converged
        for env, single in enumerate(alone):
            assert single.solve(targets(step, [env])).all_converged
            np.testing.assert_array_equal(batch.positions[env], single.positions[0])
    batch_count = batch.solver._linear.factorizations
    alone_count = sum(single.solver._linear.factorizations for single in alone)
    assert batch_count == alone_count > 2  # each env refreshed on its own schedule, and some did
