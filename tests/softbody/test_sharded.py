"""The envs of one soft body spread over Ray actors (ShardedSoftBodySim): the same equilibria, statuses and
resets as one SoftBodySim of all the envs, and the batched env's steps the same with its FEM spread over two
processes."""

import numpy as np
import pytest
import ray

from dom_tasks.softbody import SoftBodySim, SolverSettings, voxel_sponge
from dom_tasks.softbody.sharded import ShardedSoftBodySim

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
MESH = voxel_sponge((0.12, 0.04, 0.03), 0.01)
ENVS = 3  # shards of 2 and 1 envs


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def two_grasps(sim):
    sim.add_grasp(MESH.end_nodes(axis=0, side=-1, width=0.015), IDENTITY)
    sim.add_grasp(MESH.end_nodes(axis=0, side=+1, width=0.015), IDENTITY)
    return sim


def targets(step):
    """Grasp 1 pulled and lifted, each env at its own rate."""
    poses = np.tile(np.stack([IDENTITY, IDENTITY]), (ENVS, 1, 1))
    poses[:, 1, :3] += 0.002 * step * np.array([[1.0, 0.0, 0.5], [0.5, 0.2, 1.0], [1.0, -0.3, 0.0]])
    return poses


def test_shards_reach_the_equilibria_of_one_sim_of_all_envs_and_reset_only_their_envs():
    settings = SolverSettings(time_budget=None)
    one = two_grasps(SoftBodySim(MESH, num_envs=ENVS, settings=settings))
    sharded = two_grasps(ShardedSoftBodySim(MESH, num_envs=ENVS, settings=settings, workers=2))
    assert list(sharded.bounds) == [0, 2, 3] and sharded.num_grasps == 2
    np.testing.assert_array_equal(sharded.positions, one.positions)
    for step in range(1, 5):
        expected, status = one.solve(targets(step)), sharded.solve(targets(step))
        assert status.all_converged and status.converged.shape == (ENVS,), status.message
        np.testing.assert_allclose(sharded.positions, one.positions, rtol=0, atol=1e-9)  # m
        np.testing.assert_allclose(status.residual, expected.residual, rtol=1e-3, atol=1e-12)
        assert status.factorizations == expected.factorizations > 0 if step == 1 else True  # the first: all fresh
        assert sharded.shard_wall_times.shape == (2,) and 0 < sharded.shard_wall_times.max() <= status.wall_time
    np.testing.assert_array_equal(sharded.grasp_poses, one.grasp_poses)
    np.testing.assert_array_equal(sharded.positions_torch().numpy(), sharded.positions)
    moved = sharded.positions
    sharded.reset([1, 2], positions=MESH.vertices)  # one env in each shard
    after = sharded.positions
    np.testing.assert_array_equal(after[0], moved[0])
    np.testing.assert_array_equal(after[1:], np.broadcast_to(MESH.vertices, (2, *MESH.vertices.shape)))
    np.testing.assert_array_equal(sharded.grasp_poses[1:], np.tile(np.stack([IDENTITY, IDENTITY]), (2, 1, 1)))


def test_a_failed_solve_in_one_shard_is_that_envs_and_its_message_names_them():
    # (as tests/softbody/test_failed_solves.py: one sub-step, eight Newton steps, too few for a fast motion)
    settings = SolverSettings(time_budget=None, max_substeps=1, max_iterations=8, max_substep_motion=100.0,
                              max_substep_rotation=100.0)
    sharded = two_grasps(ShardedSoftBodySim(MESH, num_envs=ENVS, settings=settings, workers=2))
    assert sharded.solve(targets(0)).all_converged  # settled under gravity
    before = sharded.positions
    poses = targets(1)
    poses[2, 1, :3] = [0.03, 0.0, 0.03]
    poses[2, 1, 3:] = [np.cos(np.radians(30.0)), np.sin(np.radians(30.0)), 0.0, 0.0]  # turned 60 degrees
    status = sharded.solve(poses)
    assert list(status.converged) == [True, True, False]
    assert status.message.startswith("envs 2-2: ") and "Newton iterations" in status.message
    np.testing.assert_array_equal(sharded.positions[2], before[2])  # kept exactly, as a SoftBodySim keeps it


def test_shard_counts_out_of_range_or_beyond_the_rays_cpus_are_refused():
    for workers in (0, ENVS + 1, 1.5):
        with pytest.raises(ValueError, match="workers"):
            ShardedSoftBodySim(MESH, num_envs=ENVS, workers=workers)
    with pytest.raises(ValueError, match="the running Ray has 2"):  # the fixture's Ray: 2 CPUs
        ShardedSoftBodySim(MESH, num_envs=ENVS, workers=3)


def test_the_batched_env_steps_the_same_with_its_fem_over_two_processes():
    from dom_tasks.batched.benchmark import pattern
    from dom_tasks.batched.env import BatchedSpongeEnv

    envs = [BatchedSpongeEnv("DOM-SlitOpen-v1", num_envs=2, fem_workers=workers, mesh_pitch=0.02)
            for workers in (1, 2)]
    observations = [env.reset(seed=[3, 4])[0] for env in envs]
    for step in range(3):
        (one, reward_one, *_), (two, reward_two, *_) = (env.step(pattern(step, 2)) for env in envs)
        np.testing.assert_allclose(two.numpy(), one.numpy(), rtol=0, atol=1e-6)
        np.testing.assert_allclose(reward_two.numpy(), reward_one.numpy(), rtol=0, atol=1e-6)
    np.testing.assert_allclose(observations[1].numpy(), observations[0].numpy(), rtol=0, atol=0)
    with pytest.raises(ValueError, match="fem_workers"):
        BatchedSpongeEnv("DOM-SlitOpen-v1", num_envs=2, fem_workers=3)


def test_shards_that_ray_cannot_start_are_reported_not_waited_for(monkeypatch):
    import dom_tasks.softbody.sharded as sharded

    holder = ShardedSoftBodySim(MESH, num_envs=2, workers=2)  # both of the fixture Ray's CPUs
    monkeypatch.setattr(sharded, "SCHEDULE_TIMEOUT_S", 2.0)
    with pytest.raises(RuntimeError, match="did not start the 1 shards in 2 s: 0 of its 2 CPUs are free"):
        ShardedSoftBodySim(MESH, num_envs=1, workers=1)
    del holder
