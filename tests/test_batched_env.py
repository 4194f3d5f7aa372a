"""The batched env (issue 19) against the ManiSkill env it batches: the same task, step for step.

The arms are the one thing modelled differently (kinematic here, PhysX velocity drives there), so the
comparison is in two parts: with the same joint-velocity sequence, joint positions, TCP poses and material
points agree within the drives' tracking gap (measured below); with the arms replaying PhysX's joint positions,
the rest of a step (kinematics, FEM, stage switch, success, reward) gives the ManiSkill env's values to float
round-off. Then the batch itself: N envs with N seeds are N single envs, a reset of some envs leaves the
others, counts, refusals, failed solves, and the SB3 and gymnasium adapters. Last the ``pointcloud`` mode: the
ray-cast sponge cloud against the ManiSkill env's rendered one, and per env in a batch.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.error import ResetNeeded

import dom_tasks.envs  # noqa: F401  (registers the tasks)
from dom_tasks.agents import flat_qpos, tcp_poses
from dom_tasks.batched import BatchedGymVectorEnv, BatchedSB3VecEnv, BatchedSpongeEnv
from dom_tasks.batched.arms import KinematicArms
from dom_tasks.batched.kinematics import JOINT_LIMITS, DualArmKinematics
from dom_tasks.tasks.scripted import joint_line_action

STATE = dict(obs_mode="state", sim_backend="physx_cpu", render_backend="none")

SHORT = dict(q=5e-4, tcp=2e-4, material=1e-4)
"""Bounds of the gaps over the fast test's 16 steps (rad, m, m): PhysX's joints trail or lead the integrated
command (its velocity drives reach a new target in ~5 ms, then run up to ~1 % off it); measured on Task A:
q 1.8e-4 rad, TCP 8.0e-5 m, material points 9.0e-5 m (the issue's 0.1 mm)."""
LONG = dict(q=1e-3, tcp=3e-4, material=4e-4)
"""Bounds over 40 scripted and 100 random steps: the gap grows with the motion (measured, N = 1 and 3 alike:
Task A q 4.5e-4 rad, TCP 1.4e-4 m, material points 1.6e-4 m; B 3.5e-4, 1.5e-4, 1.7e-4; C 5.7e-4, 1.7e-4,
2.6e-4): over that long the issue's 0.1 mm
is not met by kinematic arms against PhysX's drives (with the arms replaying PhysX the sponge agrees to
:data:`REPLAY_GAP`)."""
REPLAY_GAP = 2e-6
"""m: material points with the arms replaying PhysX's joints (float32 TCP poses against float64 kinematics,
and the FEM's residual tolerance)."""


def quaternion_gap(a: torch.Tensor, b: torch.Tensor) -> float:
    """Largest difference of the (..., 4) quaternions, either sign (q and -q are the same rotation)."""
    return float(torch.minimum((a - b).abs().amax(-1), (a + b).abs().amax(-1)).max())


def motion(task, step: int, rng: np.random.Generator, scripted: int) -> np.ndarray:
    """The test's joint velocities (12,) rad/s: the scripted line to the target for ``scripted`` steps, then
    random ones up to 0.04 rad/s (some beyond the 0.03 limit: clipped and counted)."""
    return joint_line_action(task) if step < scripted else rng.uniform(-0.04, 0.04, 12)


def compare_with_maniskill(task_id: str, sizes: tuple[int, ...], steps: int, scripted: int, seed: int = 3,
                           fem_time_budget_s: float | None = None, **options) -> dict[int, list[dict]]:
    """Run the ManiSkill env and batched envs of each of ``sizes`` envs side by side (env 0 with the ManiSkill
    env's seed and actions, the others their own seeds and random actions); returns, per size, env 0's
    per-step gaps and both envs' (stage, success, clipped count, terminated) sequences. Checks on the way that
    the targets are the ManiSkill env's, and that forward kinematics of PhysX's joint positions gives PhysX's
    TCP poses (to float32 round-off) and inverse kinematics returns to them. The solves' wall-time budget is
    off by default, so that the machine's load cannot end an episode of one env and not the other's."""
    options = dict(options, fem_time_budget_s=fem_time_budget_s)
    env = gym.make(task_id, **STATE, **options)
    task = env.unwrapped
    batches = {size: BatchedSpongeEnv(task_id, num_envs=size, **options) for size in sizes}
    kinematics = DualArmKinematics(task.layout.base_poses())
    try:
        _, info_m = env.reset(seed=seed)
        for size, batched in batches.items():
            _, info_b = batched.reset(seed=[seed, *range(100, 100 + size - 1)])
            torch.testing.assert_close(info_b["material_points"][0], info_m["material_points"][0], rtol=0, atol=1e-6)
            for target, drawn in zip(task.targets, batched.targets[0].stages, strict=True):
                np.testing.assert_allclose(drawn.material_points, target["material_points"], atol=1e-6)
                np.testing.assert_allclose(drawn.tcp_poses[:, :3], target["tcp_poses"][:, :3], atol=1e-6)
                quaternions = torch.as_tensor(drawn.tcp_poses[:, 3:]), torch.as_tensor(target["tcp_poses"][:, 3:])
                assert quaternion_gap(*quaternions) < 1e-6
                np.testing.assert_allclose(drawn.qpos, target["qpos"], atol=2e-5)  # Pinocchio's IK stops at 1e-6
        rng, others = np.random.default_rng(seed), np.random.default_rng(seed + 1)
        rows = {size: [] for size in sizes}
        for step in range(steps):
            action = motion(task, step, rng, scripted)
            _, reward_m, terminated_m, _, info_m = env.step(action)
            q, physx = flat_qpos(task.agent).double(), tcp_poses(task.agent).double()
            poses = kinematics.tcp_poses(q)
            assert float((poses[..., :3] - physx[..., :3]).abs().max()) < 1e-6  # float32 PhysX, float64 here
            assert quaternion_gap(poses[..., 3:], physx[..., 3:]) < 1e-6
            solved = kinematics.solve_ik(physx, q + 0.01)
            assert bool(solved.reached.all()) and float((solved.q - q).abs().max()) < 1e-5
            for size, batched in batches.items():
                actions = np.concatenate([action[None], others.uniform(-0.03, 0.03, (size - 1, 12))])
                _, reward_b, terminated_b, _, info_b = batched.step(actions)
                rows[size].append(dict(
                    q=float((q[0] - batched.arms.q[0]).abs().max()),
                    tcp=float((physx[0, :, :3] - info_b["tcp_poses"][0, :, :3]).abs().max()),
                    material=float((info_m["material_points"][0] - info_b["material_points"][0]).abs().max()),
                    maniskill=(int(info_m["stage"][0]), bool(info_m["success"][0]),
                               int(info_m["clipped_actions"][0]), bool(terminated_m[0])),
                    batched=(int(info_b["stage"][0]), bool(info_b["success"][0]), int(info_b["clipped_actions"][0]),
                             bool(terminated_b[0]))))
        return rows
    finally:
        env.close()


def assert_follows(rows, bounds: dict[str, float]) -> None:
    worst = {key: max(abs(row[key]) for row in rows) for key in bounds}
    print(f"worst gaps over {len(rows)} steps: q {worst['q']:.2e} rad, TCP {worst['tcp']:.2e} m, "
          f"material points {worst['material']:.2e} m")
    assert all(worst[key] <= bound for key, bound in bounds.items()), (worst, bounds)
    assert [row["batched"] for row in rows] == [row["maniskill"] for row in rows]  # stage, success, clips, done


def test_the_batched_env_follows_the_maniskill_env_for_the_same_joint_velocities():
    """N = 1 and N = 3, Task A, 8 scripted and 8 random steps (the slow test below: 40 and 100, all tasks)."""
    for rows in compare_with_maniskill("DOM-SlitOpen-v1", (1, 3), steps=16, scripted=8).values():
        assert_follows(rows, SHORT)
        assert rows[-1]["maniskill"][2] > 0  # the random steps were clipped, and counted alike


@pytest.mark.slow
@pytest.mark.parametrize("task_id", ["DOM-SlitOpen-v1", "DOM-SquareGrab-v1", "DOM-LetterShape-v1"])
def test_the_batched_env_follows_the_maniskill_env_over_a_scripted_motion_and_100_random_steps(task_id):
    for rows in compare_with_maniskill(task_id, (1, 3), steps=140, scripted=40).values():
        assert_follows(rows, LONG)


def test_with_the_arms_replaying_physx_the_step_is_the_maniskill_step():
    """Task B, small targets so that the stage switches early: the stage, success, error and reward sequences
    are the ManiSkill env's, the material points its to float round-off."""
    options = dict(target_scale=0.5)
    env = gym.make("DOM-SquareGrab-v1", **STATE, **options)
    task = env.unwrapped
    batched = BatchedSpongeEnv("DOM-SquareGrab-v1", num_envs=1, **options)
    try:
        env.reset(seed=1)
        batched.reset(seed=1)
        replayed = batched.arms.step

        def replay(checked, active=None):
            counts = replayed(checked, active)
            batched.arms.q = flat_qpos(task.agent).double()
            return counts

        batched.arms.step = replay
        stages = []
        for _ in range(12):
            action = joint_line_action(task)
            _, reward_m, _, _, info_m = env.step(action)
            _, reward_b, _, _, info_b = batched.step(action)
            assert float((info_m["material_points"][0] - info_b["material_points"][0]).abs().max()) < REPLAY_GAP
            assert (int(info_b["stage"][0]), bool(info_b["success"][0])) == (int(info_m["stage"][0]),
                                                                               bool(info_m["success"][0]))
            assert float(info_b["error_norm"][0]) == pytest.approx(float(info_m["error_norm"][0]), abs=REPLAY_GAP)
            assert float(reward_b[0]) == pytest.approx(float(reward_m[0]), abs=1e-5)
            stages.append(int(info_b["stage"][0]))
        assert stages[0] == 0 and stages[-1] == 1, stages  # the switch happened, at the same step in both
    finally:
        env.close()


@pytest.fixture(scope="module")
def batch():
    """Three envs of Task C with seeds 11, 12, 13."""
    env = BatchedSpongeEnv("DOM-LetterShape-v1", num_envs=3)
    env.reset(seed=[11, 12, 13])
    return env


def test_n_envs_with_n_seeds_are_n_single_envs(batch):
    batch.reset(seed=[11, 12, 13])
    singles = [BatchedSpongeEnv("DOM-LetterShape-v1", num_envs=1) for _ in range(3)]
    for single, seed in zip(singles, (11, 12, 13), strict=True):
        single.reset(seed=seed)
    actions = np.random.default_rng(0).uniform(-0.03, 0.03, (4, 3, 12))
    for action in actions:
        _, reward, terminated, _, info = batch.step(action)
        for index, single in enumerate(singles):
            _, reward_1, terminated_1, _, info_1 = single.step(action[index:index + 1])
            torch.testing.assert_close(info["q"][index], info_1["q"][0], rtol=0, atol=0)
            torch.testing.assert_close(info["material_points"][index], info_1["material_points"][0], rtol=0,
                                       atol=1e-6)  # the FEM's residual tolerance (one solve for all, or each)
            assert int(info["stage"][index]) == int(info_1["stage"][0])
            assert bool(terminated[index]) == bool(terminated_1[0])
            assert float(reward[index]) == pytest.approx(float(reward_1[0]), abs=1e-5)
    for index, single in enumerate(singles):
        for mine, theirs in zip(batch.targets[index].stages, single.targets[0].stages, strict=True):
            np.testing.assert_array_equal(mine.positions, theirs.positions)


def test_a_reset_of_some_envs_leaves_the_others_untouched(batch):
    batch.step(np.full((3, 12), 0.02))
    q, positions = batch.arms.q.clone(), batch.sim.positions
    steps, stage = batch.elapsed_steps.clone(), batch.stage.clone()
    _, info = batch.reset(seed=[21], env_ids=[1])
    assert info["reset"].tolist() == [False, True, False]
    others = [0, 2]
    torch.testing.assert_close(batch.arms.q[others], q[others], rtol=0, atol=0)
    np.testing.assert_array_equal(batch.sim.positions[others], positions[others])
    assert batch.elapsed_steps[others].tolist() == steps[others].tolist() and batch.elapsed_steps[1] == 0
    assert batch.stage[others].tolist() == stage[others].tolist()
    torch.testing.assert_close(batch.arms.q[1], batch.start_q, rtol=0, atol=0)
    np.testing.assert_array_equal(batch.sim.positions[1], batch.start_positions)
    assert batch.targets[1].seed == 21 and batch.targets[0].seed == 11
    _, _, _, _, info = batch.step(np.zeros((3, 12)))
    assert bool(info["fem_converged"].all())


def test_clipped_components_and_joint_limits_are_counted_per_env(batch):
    batch.reset(seed=[11, 12, 13])
    action = np.zeros((3, 12))
    action[0, :3] = 0.05  # three beyond the limit in env 0
    action[2, 5] = -1.0  # one in env 2
    _, _, _, _, info = batch.step(action)
    assert info["clipped_actions"].tolist() == [3, 0, 1]
    torch.testing.assert_close(batch.arms.q[0, :3] - batch.start_q[:3], torch.full((3,), 0.003, dtype=torch.float64),
                               rtol=0, atol=1e-9)  # clipped to 0.03 rad/s for 0.1 s
    arms = KinematicArms(batch.geometry.layout, 2, 0.03, 10)
    arms.q[0, 2] = JOINT_LIMITS[2] - 0.001  # the elbow 1 mrad from its limit (pi)
    arms.q[1, 7] = -JOINT_LIMITS[7] + 0.01
    counts = arms.step(arms.check(np.full((2, 12), 0.03) * np.array([[1.0], [-1.0]])))
    assert counts.at_limit.tolist() == [1, 0] and counts.clipped.tolist() == [0, 0]
    assert float(arms.q[0, 2]) == float(JOINT_LIMITS[2])


@pytest.mark.parametrize("action, error, match", [
    (np.zeros((2, 12)), ValueError, r"expected an array of shape \(12,\) or \(3, 12\) .* got an array of shape "
                                    r"\(2, 12\)"),
    (np.zeros(13), ValueError, r"got an array of shape \(13,\)"),
    (np.r_[np.nan, np.zeros(11)], ValueError, r"non-finite \(NaN or inf\) at component\(s\) \[\(0, 0\), \(1, 0\), "),
    (np.full((3, 12), np.inf), ValueError, r"non-finite"),
    (np.r_[1e300, np.zeros(11)], ValueError, r"more than 1e\+06 times the bound"),
    ("fast", TypeError, r"action must be an array of real numbers .* got str 'fast'"),
    (None, TypeError, r"got NoneType None"),
    ({"ur3-0": np.zeros(6)}, ValueError, r"got a dict with keys \['ur3-0'\]"),
])
def test_bad_actions_are_refused_before_anything_moves(batch, action, error, match):
    q, steps, clipped = batch.arms.q.clone(), batch.elapsed_steps.clone(), batch.clipped_actions.clone()
    with pytest.raises(error, match=match):
        batch.step(action)
    torch.testing.assert_close(batch.arms.q, q, rtol=0, atol=0)
    assert batch.elapsed_steps.tolist() == steps.tolist() and batch.clipped_actions.tolist() == clipped.tolist()


def test_a_failed_solve_ends_those_episodes_and_is_recorded(batch):
    batch.reset(seed=[11, 12, 13])
    batch.step(np.full((3, 12), 0.01))
    q = batch.arms.q.clone()
    batch.sim.solver.inject_failure()
    _, _, terminated, _, info = batch.step(np.full((3, 12), 0.02))
    assert info["fail"].all() and terminated.all() and not info["success"].any()
    assert not info["fem_converged"].any() and all("injected failure" in text for text in info["fem_message"])
    assert batch.fem_failed_at.tolist() == [2, 2, 2]
    torch.testing.assert_close(batch.arms.q, q, rtol=0, atol=0)  # the step was undone
    with pytest.raises(RuntimeError, match=r"env\(s\) \[0, 1, 2\] ended on a failed FEM solve .* reset them"):
        batch.step(np.zeros((3, 12)))
    batch.reset(seed=[11, 12, 13])
    assert batch.fem_failed_at.tolist() == [-1, -1, -1]
    _, _, _, _, info = batch.step(np.zeros((3, 12)))
    assert info["fem_converged"].all()


def test_bad_construction_and_reset_arguments_are_refused(batch):
    with pytest.raises(ValueError, match=r"reset: 2 seeds for 3 env\(s\) being reset"):
        batch.reset(seed=[1, 2])
    with pytest.raises(ValueError, match=r"env_ids must be indices in \[0, 3\) or a bool mask"):
        batch.reset(env_ids=[3])
    with pytest.raises(ValueError, match="options are not used"):
        batch.reset(options={"reconfigure": True})
    with pytest.raises(ValueError, match=r"task must be one of \[.*'DOM-SlitOpen-v1'.*got 'DOM-Nothing-v1'"):
        BatchedSpongeEnv("DOM-Nothing-v1")
    with pytest.raises(ValueError, match="num_envs must be a positive integer"):
        BatchedSpongeEnv("DOM-SlitOpen-v1", num_envs=0)
    with pytest.raises(ValueError, match=r"obs_mode must be one of \('state', 'features', 'pointcloud'\), got 'rgb'"):
        BatchedSpongeEnv("DOM-SlitOpen-v1", obs_mode="rgb")
    with pytest.raises(TypeError, match=r"unknown task option\(s\) \['speed'\]"):
        BatchedSpongeEnv("DOM-SlitOpen-v1", speed=1.0)
    with pytest.raises(ValueError, match="joint_speed_clip must be a finite number"):
        BatchedSpongeEnv("DOM-SlitOpen-v1", joint_speed_clip="fast")


def test_a_step_before_the_first_reset_is_refused_and_names_the_envs():
    """As gymnasium's order enforcing refuses the ManiSkill env's: an env that was never reset has no targets,
    so its step (or stage advance) would score a made-up episode; the adapters pass the error on."""
    env = BatchedSpongeEnv("DOM-SlitOpen-v1", num_envs=2)
    with pytest.raises(ResetNeeded, match=r"step: env\(s\) \[0, 1\] never reset: call reset\(\) first"):
        env.step(np.zeros((2, 12)))
    with pytest.raises(ResetNeeded, match=r"step: env\(s\) \[0, 1\] never reset"):
        BatchedGymVectorEnv(env).step(np.zeros((2, 12), np.float32))
    with pytest.raises(ResetNeeded, match=r"step: env\(s\) \[0, 1\] never reset"):
        BatchedSB3VecEnv(env).step(np.zeros((2, 12)))
    assert env.elapsed_steps.tolist() == [0, 0]  # nothing moved
    env.reset(seed=[4], env_ids=[0])
    with pytest.raises(ResetNeeded, match=r"step: env\(s\) \[1\] never reset: call reset\(env_ids=\[1\]\)"):
        env.step(np.zeros((2, 12)))
    with pytest.raises(ResetNeeded, match=r"advance_stage: env\(s\) \[1\] never reset"):
        env.advance_stage()
    with pytest.raises(ValueError, match="already in the last stage"):  # env 0 has its episode (one stage)
        env.advance_stage(env_ids=[0])
    env.reset(seed=[5], env_ids=[1])
    _, _, _, _, info = env.step(np.zeros((2, 12)))
    assert info["elapsed_steps"].tolist() == [1, 1]


def test_sb3_vec_env_resets_finished_envs_and_trains():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor

    env = BatchedSpongeEnv("DOM-SlitOpen-v1", num_envs=2, max_episode_steps=2)
    vec = BatchedSB3VecEnv(env)
    vec.seed(5)
    obs = vec.reset()
    assert obs.shape == (2, 64) and obs.dtype == np.float32 and vec.observation_space.contains(obs[0])
    assert env.targets[0].seed == 5 and env.targets[1].seed == 6
    vec.step(np.zeros((2, 12)))
    obs, rewards, dones, infos = vec.step(np.zeros((2, 12)))
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)
    assert infos[0]["terminal_observation"][-1] == pytest.approx(0.2)  # the last observation's time, s
    assert obs[0, -1] == 0.0 and rewards.dtype == np.float32  # the new episode's first observation
    checked = VecMonitor(VecCheckNan(vec, raise_exception=True))
    model = PPO("MlpPolicy", checked, n_steps=4, batch_size=8, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=8)


def test_gymnasium_vector_env_follows_the_vector_api():
    from gymnasium.utils.passive_env_checker import check_action_space, check_observation_space

    env = BatchedGymVectorEnv(BatchedSpongeEnv("DOM-SlitOpen-v1", num_envs=2, max_episode_steps=2))
    check_observation_space(env.single_observation_space)
    check_action_space(env.single_action_space)
    obs, info = env.reset(seed=7)
    again, _ = env.reset(seed=7)
    np.testing.assert_array_equal(obs, again)  # seeded resets are deterministic
    assert env.observation_space.contains(obs) and env.env.targets[1].seed == 8
    obs, rewards, terminated, truncated, infos = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and rewards.shape == (2,) and not truncated.any()
    obs, rewards, terminated, truncated, infos = env.step(np.zeros((2, 12), np.float32))
    assert truncated.all() and infos["_final_obs"].all() and infos["final_obs"][0][-1] == pytest.approx(0.2)
    assert infos["final_info"][1]["elapsed_steps"] == 2 and obs[0, -1] == 0.0


def test_features_observation_is_the_maniskill_info():
    env = BatchedSpongeEnv("DOM-SlitOpen-v1", num_envs=2, obs_mode="features")
    obs, info = env.reset(seed=[0, 1])
    assert env.single_observation_space.contains({key: value[0].numpy() for key, value in obs.items()})
    torch.testing.assert_close(obs["features"], info["material_points"][:, env.geometry.roi].reshape(2, -1))
    torch.testing.assert_close(obs["target_features"], info["target_features"])


# ---------------------------------------------------------------------------------------------------- pointcloud


def chamfer_mm(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Chamfer distance, mm: the mean of the two clouds' mean nearest-neighbour distances."""
    from scipy.spatial import cKDTree

    return 500.0 * (cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())


@pytest.fixture(scope="module")
def pointcloud_single():
    """One env of Task A in ``pointcloud`` mode."""
    return BatchedSpongeEnv("DOM-SlitOpen-v1", num_envs=1, obs_mode="pointcloud", fem_time_budget_s=None)


def test_the_ray_cast_cloud_is_the_maniskill_env_rendered_cloud(pointcloud_single):
    """The same seed and 4 scripted joint-velocity steps: the batched env's ray-cast sponge cloud against the
    ManiSkill env's rendered one (its top camera, the arms in front of the sponge), at reset and after each step."""
    env = gym.make("DOM-SlitOpen-v1", obs_mode="pointcloud", sim_backend="physx_cpu", render_backend="sapien_cpu",
                   fem_time_budget_s=None)
    task = env.unwrapped
    try:
        obs_m, _ = env.reset(seed=3)
        obs_b, _ = pointcloud_single.reset(seed=3)
        gaps = [chamfer_mm(pointcloud_single.sponge_cloud(obs_b), task.sponge_cloud(obs_m))]
        for _ in range(4):
            action = joint_line_action(task)
            obs_m, *_ = env.step(action)
            obs_b, *_ = pointcloud_single.step(action[None])
            gaps.append(chamfer_mm(pointcloud_single.sponge_cloud(obs_b), task.sponge_cloud(obs_m)))
    finally:
        env.close()
    print(f"Chamfer ray-cast vs rendered, mm: {np.round(gaps, 3).tolist()}")
    assert len(task.sponge_cloud(obs_m)) > 1000 and max(gaps) <= 2.0
    mine, theirs = pointcloud_single.sponge_pixels(obs_b), task.sponge_pixels(obs_m)  # the pixels that see it
    assert len(mine) == len(pointcloud_single.sponge_cloud(obs_b))
    assert len(np.intersect1d(mine, theirs)) / len(np.union1d(mine, theirs)) > 0.99
    torch.testing.assert_close(obs_b["state"][0, -1], torch.tensor(0.4))  # the state beside it: 4 steps at 10 Hz


def test_n_pointcloud_envs_are_n_single_envs(pointcloud_single):
    seeds = (3, 21, 22)
    batch = BatchedSpongeEnv("DOM-SlitOpen-v1", num_envs=3, obs_mode="pointcloud", fem_time_budget_s=None)
    actions = np.random.default_rng(1).uniform(-0.03, 0.03, (3, 3, 12))
    obs, _ = batch.reset(seed=list(seeds))
    assert batch.single_observation_space.contains({key: value[0].numpy() for key, value in obs.items()})
    for action in actions:
        obs, *_ = batch.step(action)
    for index, seed in enumerate(seeds):
        single_obs, _ = pointcloud_single.reset(seed=seed)
        for action in actions:
            single_obs, *_ = pointcloud_single.step(action[index:index + 1])
        mine, theirs = batch.sponge_cloud(obs, index), pointcloud_single.sponge_cloud(single_obs)
        assert len(mine) > 1000 and chamfer_mm(mine, theirs) < 0.01, (index, len(mine), len(theirs))
        np.testing.assert_array_equal(obs["state"][index], single_obs["state"][0])
    with pytest.raises(IndexError, match="env_index"):
        batch.sponge_cloud(obs, 3)
    with pytest.raises(ValueError, match="pointcloud"):
        batch.sponge_cloud(obs["state"], 0)
