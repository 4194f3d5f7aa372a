"""The env benchmark (tools/bench_env.py) measures both envs on the same joint pattern and splits their steps."""

import numpy as np

from dom_tasks.batched.benchmark import bench_batched, bench_maniskill, pattern


def test_the_pattern_is_at_the_speed_limit_and_each_env_has_its_own_phase():
    velocities = np.stack([pattern(step, 3) for step in range(40)])
    assert velocities.shape == (40, 3, 12) and np.abs(velocities).max() <= 0.03 + 1e-12
    assert np.abs(velocities).max() > 0.029 and not np.allclose(velocities[:, 0], velocities[:, 1])


def test_both_envs_are_measured_on_two_steps():
    maniskill = bench_maniskill("DOM-SlitOpen-v1", "state", 2, "none", "cpu")
    assert maniskill["steps_per_s"] > 0 and maniskill["nodes"] == 1395
    assert set(maniskill["median_ms"]) >= {"step", "physx", "fem", "render_mesh", "other"}
    batched = bench_batched("DOM-SlitOpen-v1", "state", 2, 2, "cpu", "none")
    assert batched["failed_envs"] == 0 and batched["env_steps_per_s"] > 0 and batched["mean_env_steps_per_s"] > 0
    assert batched["median_ms"]["fem"] <= batched["median_ms"]["step"]
    assert batched["refreshes_per_step"] >= 0 and np.isnan(batched["shard_ms"]["mean"])  # one process: no shards


def test_an_older_revision_is_measured_from_its_own_tree(tmp_path):
    from dom_tasks.batched.benchmark import bench_batched_in_tree
    from dom_tasks.softbody.benchmark import extract_revision

    tree = extract_revision("HEAD", str(tmp_path / "tree"))
    row = bench_batched_in_tree(tree, "DOM-SlitOpen-v1", 2, 1)
    assert row["source"] == str(tmp_path / "tree" / "dom_tasks") and row["mean_env_steps_per_s"] > 0
