"""RL baseline: the feature env's reward and observations, PPO/SAC smoke training and resuming, checkpoint round
trip, and the ``rl`` controller's actions."""

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import control_plugins
from control_plugins import ControlObservation
from control_plugins.rl.checkpoint import (
    PolicyMetadata,
    load_checkpoint,
    load_metadata,
    restore_training,
    save_checkpoint,
)
from dom_experiments.config import CONFIG_DIR, register_resolvers
from dom_experiments.rl_training.batched_env import make_batched_policy_env
from dom_experiments.rl_training.curves import read_curves, summarize_run
from dom_experiments.rl_training.env import make_feature_env
from dom_experiments.rl_training.export import export_policy, trained_seeds
from dom_experiments.rl_training.reward import PolicyReward
from dom_experiments.rl_training.training import train_policy
from dom_tasks.agents import flat_qpos

register_resolvers()
ROOT = Path(__file__).resolve().parents[1]
TOOL = importlib.util.spec_from_file_location("rl_curves", ROOT / "tools" / "rl_curves.py")
rl_curves = importlib.util.module_from_spec(TOOL)
TOOL.loader.exec_module(rl_curves)
STATE = dict(obs_mode="state", sim_backend="physx_cpu", render_backend="none")
SPEED = 0.03  # rad/s, the tasks' joint speed clip
TASK_REWARD = PolicyReward(progress_weight=0.0, terminate_on_success=True)  # the task's own dense reward and episodes
TINY = ["n_envs=1", "max_episode_steps=16", "checkpoint_every=32", "eval.every=32", "eval.episodes=1", "verbose=0"]


def train_config(overrides):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = OmegaConf.to_container(compose("train_rl", overrides=TINY + overrides), resolve=True)
    cfg.pop("resume"), cfg.pop("torch_threads")
    return cfg


@pytest.fixture(scope="module")
def env():
    env = make_feature_env("DOM-SlitOpen-v1", STATE, "features", TASK_REWARD, "oracle", max_episode_steps=32)
    yield env
    env.close()


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    """32 PPO steps on Task A (episodes of 16 steps; the batched env), then resumed up to 64."""
    run_dir = tmp_path_factory.mktemp("ppo")
    ppo = ["algo=ppo", "ppo.n_steps=32", "ppo.batch_size=32", "ppo.n_epochs=1"]
    train_policy(train_config(ppo + ["total_timesteps=32"]), run_dir)
    first = read_curves(run_dir)
    final = train_policy(train_config(ppo + ["total_timesteps=64"]), run_dir)
    return run_dir, final, first


def test_env_passes_sb3_checker_and_reward_is_minus_the_observed_feature_error(env):
    check_env(env, warn=False)
    obs, info = env.reset(seed=1)
    assert env.observation_space.shape == (50,) and obs.dtype == np.float32
    errors, rewards = [], []
    rng = np.random.default_rng(0)
    for step in range(1, 13):
        action = np.ones(12) if step <= 6 else rng.uniform(-1, 1, 12)
        obs, reward, terminated, truncated, info = env.step(action)
        p, p_star, q = obs[:18], obs[18:36], obs[36:48]
        error = float(np.linalg.norm(p.astype(np.float64) - p_star))  # the oracle features are the ROI points
        assert not info["success"] and not terminated and not truncated
        assert reward == pytest.approx(-error, abs=1e-6)
        assert reward == pytest.approx(-info["error_norm"], abs=1e-9)
        np.testing.assert_allclose(q, flat_qpos(env.unwrapped.agent)[0].numpy(), atol=1e-6)
        assert obs[48] == 0 and obs[49] == pytest.approx(0.1 * step)  # stage, time since the stage started (s)
        errors.append(error)
        rewards.append(reward)
    order = np.argsort(errors)
    assert np.ptp(errors) > 0.005, "the actions moved the sponge: states with errors 5 mm or more apart"
    assert np.all(np.diff(np.asarray(rewards)[order]) < 0), "a larger error gives a smaller reward"


def test_the_batched_policy_env_gives_the_maniskill_wrappers_observations(env):
    """Same seed, same unit actions: the batched env's policy observations are the ManiSkill wrapper's (the
    kinematic arms' gap to PhysX's drives aside), its episodes end and restart with the stage clock at 0."""
    batched = make_batched_policy_env("DOM-SlitOpen-v1", 2, STATE, 5, "features", TASK_REWARD, max_episode_steps=4)
    assert batched.observation_space.shape == (50,) and batched.get_attr("speed_limit") == [SPEED, SPEED]
    first = batched.reset()
    np.testing.assert_allclose(first[0], env.reset(seed=5)[0], atol=1e-6)
    np.testing.assert_allclose(first[1], env.reset(seed=6)[0], atol=1e-6)
    env.reset(seed=5)
    rng = np.random.default_rng(7)
    for _ in range(4):
        action = rng.uniform(-1.5, 1.5, 12)  # beyond the box too: clipped to the speed limit by both
        batched.step_async(np.stack([action, -action]))
        obs, rewards, dones, infos = batched.step_wait()
        expected, reward, _, truncated, info = env.step(action)
        got = infos[0]["terminal_observation"] if dones[0] else obs[0]
        np.testing.assert_allclose(got[:36], expected[:36], atol=2e-4)  # p, p* m
        np.testing.assert_allclose(got[36:48], expected[36:48], atol=1e-3)  # q rad
        np.testing.assert_allclose(got[48:], expected[48:], atol=1e-6)  # stage, t s
        assert rewards[0] == pytest.approx(reward, abs=2e-4) and not infos[0]["fem_failure"]
    assert dones.all() and infos[0]["TimeLimit.truncated"], "4 steps: the episodes' time limit"
    assert obs[0][48:].tolist() == [0.0, 0.0] and not np.allclose(obs[0], got), "restarted, the clock at 0"


def test_the_error_layout_is_the_feature_error_the_joints_and_the_stage_on_both_envs(env):
    """Goal-conditioned observations ``[e = p - p*, q, stage]`` (no clock), the batched env's as the ManiSkill
    wrapper's, whose ``features`` layout holds the parts."""
    batched = make_batched_policy_env("DOM-SlitOpen-v1", 1, STATE, 5, "error", PolicyReward(), max_episode_steps=8)
    wrapper = make_feature_env("DOM-SlitOpen-v1", STATE, "error", PolicyReward(), "oracle", max_episode_steps=8)
    assert batched.observation_space.shape == wrapper.observation_space.shape == (31,)
    full, got, wrapped = env.reset(seed=5)[0], batched.reset()[0], wrapper.reset(seed=5)[0]
    rng = np.random.default_rng(8)
    for _ in range(4):
        np.testing.assert_allclose(got[:18], full[:18].astype(np.float64) - full[18:36], atol=2e-4)  # e, m
        np.testing.assert_allclose(got[18:30], full[36:48], atol=1e-3)  # q, rad
        assert got[30] == full[48] == 0
        np.testing.assert_allclose(wrapped, got, atol=2e-4)
        action = rng.uniform(-1, 1, 12)
        batched.step_async(action[None])
        got = batched.step_wait()[0][0]
        full, wrapped = env.step(action)[0], wrapper.step(action)[0]
    assert np.linalg.norm(got[:18]) > 0.01, "a real error, not zeros"
    wrapper.close()


@pytest.mark.parametrize("terminate", [True, False])
def test_success_ends_an_episode_only_when_asked_and_each_successful_step_earns_the_bonus(terminate):
    """``target_scale=0``: the start is the target, so every step is a success. Terminating, the episode ends at the
    first; not, it runs to its time limit (3 steps) and each step's reward is ``-w e + bonus``, on both envs."""
    reward = PolicyReward(error_weight=2.0, success_bonus=0.5, terminate_on_success=terminate)
    kwargs = {**STATE, "target_scale": 0.0}
    batched = make_batched_policy_env("DOM-SlitOpen-v1", 1, kwargs, 0, "error", reward, max_episode_steps=3)
    wrapper = make_feature_env("DOM-SlitOpen-v1", kwargs, "error", reward, "oracle", max_episode_steps=3)
    batched.reset(), wrapper.reset(seed=0)
    for step in range(1, 4):
        batched.step_async(np.zeros((1, 12)))
        _, rewards, dones, infos = batched.step_wait()
        _, wrapped, terminated, truncated, info = wrapper.step(np.zeros(12))
        assert infos[0]["is_success"] and info["is_success"]
        assert rewards[0] == pytest.approx(-2.0 * infos[0]["error_norm"] + 0.5, abs=1e-6)
        assert wrapped == pytest.approx(-2.0 * info["error_norm"] + 0.5, abs=1e-9)
        assert dones[0] == (terminate or step == 3) and terminated == terminate and truncated == (step == 3)
        if terminate:
            break
    wrapper.close()


def test_the_progress_term_rewards_each_steps_fall_in_the_error_on_both_envs():
    """``progress_weight`` k alone: each step's reward is k (error before - error after), so an episode's rewards
    telescope to k (first error - last error); the batched env's as the ManiSkill wrapper's."""
    reward = PolicyReward(error_weight=0.0, progress_weight=10.0, success_bonus=0.0)
    batched = make_batched_policy_env("DOM-SlitOpen-v1", 1, STATE, 4, "error", reward, max_episode_steps=8)
    wrapper = make_feature_env("DOM-SlitOpen-v1", STATE, "error", reward, "oracle", max_episode_steps=8)
    first = float(np.linalg.norm(batched.reset()[0][:18]))
    wrapped_before = wrapper.reset(seed=4)[1]["error_norm"]
    assert wrapped_before == pytest.approx(first, abs=1e-6)
    before, total = first, 0.0
    for _ in range(5):
        action = np.r_[-np.ones(6), np.ones(6)]  # the arms' first joints: the sponge deforms
        batched.step_async(action[None])
        _, rewards, _, infos = batched.step_wait()
        _, wrapped, _, _, info = wrapper.step(action)
        after = infos[0]["error_norm"]
        assert rewards[0] == pytest.approx(10.0 * (before - after), abs=1e-5)
        assert wrapped == pytest.approx(10.0 * (wrapped_before - info["error_norm"]), abs=1e-5)
        assert wrapped == pytest.approx(rewards[0], abs=5e-4)  # the kinematic arms' gap to PhysX's drives
        before, wrapped_before, total = after, info["error_norm"], total + float(rewards[0])
    assert abs(first - after) > 1e-3 and total == pytest.approx(10.0 * (first - after), abs=1e-4)
    wrapper.close()


def test_ending_an_episode_on_a_failed_solve_costs_the_rest_of_it():
    """A failed FEM solve ends the episode; its reward charges the error for every step left to the time limit, so
    that breaking the solver never pays more than staying."""
    batched = make_batched_policy_env("DOM-SlitOpen-v1", 1, STATE, 3, "features", TASK_REWARD, max_episode_steps=10)
    batched.reset()
    for _ in range(3):
        batched.step_async(np.full((1, 12), 0.5))
        _, rewards, dones, infos = batched.step_wait()
    steady = float(rewards[0])
    batched.venv.env.sim.solver.inject_failure()
    batched.step_async(np.full((1, 12), 0.5))
    _, rewards, dones, infos = batched.step_wait()
    assert dones[0] and infos[0]["fem_failure"] and not infos[0]["TimeLimit.truncated"]
    assert rewards[0] == pytest.approx(-infos[0]["error_norm"] * (1 + 10 - 4), rel=1e-5)  # this step and 6 more
    assert rewards[0] < 6 * steady, "worse than the 7 steps it cut short would have been at that error"


def test_unit_actions_are_scaled_to_the_speed_limit(env):
    env.reset(seed=2)
    q0 = env.unwrapped.agent.agents[0].robot.get_qpos()[0].numpy().copy()
    action = np.zeros(12)
    action[0] = 5.0  # beyond the box: clipped to 1, i.e. the speed limit
    for _ in range(10):
        env.step(action)
    moved = env.unwrapped.agent.agents[0].robot.get_qpos()[0].numpy() - q0
    assert moved[0] == pytest.approx(SPEED * 1.0, rel=0.1), "1 s at the speed limit"
    assert np.abs(moved[1:]).max() < 1e-3
    assert env.unwrapped.clipped_actions == 0, "the env never saw a command beyond its clip"


def test_checkpoint_round_trip_gives_the_same_actions(env, tmp_path):
    venv = VecNormalize(DummyVecEnv([lambda: env]))
    rng = np.random.default_rng(3)
    venv.obs_rms.mean = rng.normal(size=50)
    venv.obs_rms.var = rng.uniform(0.01, 4.0, size=50)
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", n_steps=64)
    metadata = PolicyMetadata("ppo", 0, SPEED, 50, "DOM-SlitOpen-v1", "oracle")
    loaded = load_checkpoint(save_checkpoint(tmp_path / "ckpt", model, venv, metadata))
    assert loaded.metadata == metadata
    observations = rng.normal(scale=0.3, size=(20, 50)).astype(np.float32)
    expected, _ = model.predict(venv.normalize_obs(observations), deterministic=True)
    unnormalized, _ = model.predict(observations, deterministic=True)
    assert not np.allclose(expected, unnormalized), "the statistics matter, so the test sees them"
    np.testing.assert_allclose(np.stack([loaded.action(o) for o in observations]), expected, atol=1e-6)
    with pytest.raises(ValueError, match=r"shape \(50,\)"):
        loaded.action(observations[0, :10])
    assert sorted(p.name for p in (tmp_path / "ckpt").iterdir()) == ["normalization.npz", "policy.json", "policy.pt"]

    other_venv = VecNormalize(DummyVecEnv([lambda: env]))
    resumed = PPO("MlpPolicy", other_venv, seed=1, device="cpu", n_steps=64)
    record = restore_training(tmp_path / "ckpt", resumed, other_venv)
    assert record.metadata == metadata and resumed.num_timesteps == 0
    for name, state in model.get_parameters().items():
        got = resumed.get_parameters()[name]
        for key, value in (state.items() if name == "policy" else ()):
            torch.testing.assert_close(got[key], value)
    np.testing.assert_array_equal(other_venv.obs_rms.var, venv.obs_rms.var)
    np.testing.assert_allclose(other_venv.normalize_obs(observations), venv.normalize_obs(observations))


def test_a_checkpoint_names_its_observation_layout_and_one_without_it_reads_features(ppo_run, tmp_path):
    """The policy's layout is in policy.json (the ``rl`` controller builds that observation); a checkpoint written
    before the layout was recorded was trained on ``features``; an unknown layout is refused, naming the known."""
    final = ppo_run[1]
    assert load_metadata(final).observation == "error" and load_metadata(final).observation_size == 31
    old = tmp_path / "old"
    shutil.copytree(final, old)
    meta = json.loads((old / "policy.json").read_text())
    meta.pop("observation")
    (old / "policy.json").write_text(json.dumps(meta))
    assert load_metadata(old).observation == "features"
    meta["observation"] = "pixels"
    (old / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"observation layout 'pixels' \(known: \['error', 'features'\]\)"):
        load_metadata(old)


def test_ppo_smoke_run_trains_checkpoints_and_resumes(ppo_run):
    run_dir, final, first = ppo_run
    meta = json.loads((final / "policy.json").read_text())
    assert meta["num_timesteps"] == 64 and meta["algo"] == "ppo" and meta["speed_limit"] == SPEED
    steps = sorted(p.name for p in (run_dir / "checkpoints").iterdir())
    assert steps == ["step_000000032", "step_000000064"]
    assert [p.name for p in sorted((run_dir / "sessions").iterdir())] == ["000_from_000000000", "001_from_000000032"]
    assert (run_dir / "best" / "policy.pt").exists() and (run_dir / "learning_curve.png").stat().st_size > 0
    assert list((run_dir / "tensorboard").rglob("events.out.tfevents.*"))
    curves = read_curves(run_dir)
    assert len(first.train_steps) == 2 and first.train_steps[-1] == 32, "2 episodes of 16 steps"
    np.testing.assert_array_equal(curves.train_steps, 16 * np.arange(1, 5))
    np.testing.assert_array_equal(curves.eval_steps, [32, 64])
    assert np.all(curves.eval_return < 0) and np.all(curves.eval_success == 0)
    assert curves.train_seeds[0] == 0 and curves.eval_seeds[0, 0] == 10_000, "the first resets' seeds, recorded"
    assert np.all(curves.train_seeds >= 0) and np.all(curves.eval_seeds >= 0)
    assert np.all((curves.train_error > 0.01) & (curves.train_error < 0.5)), "true errors, m"
    assert curves.eval_error.shape == (2, 1) and np.all(np.isfinite(curves.eval_error))
    assert np.all(np.diff(curves.train_wall_s) >= 0) and curves.train_wall_s[-1] > curves.train_wall_s[1], \
        "the resumed session's wall time continues the first's"


def test_an_exported_policy_holds_its_checkpoint_record_and_every_seed_it_used(ppo_run, tmp_path):
    run_dir, final, _ = ppo_run
    exported = export_policy(run_dir, tmp_path / "slit_open", "final")
    assert sorted(p.name for p in exported.iterdir()) == ["learning_curve.png", "policy", "train_rl.yaml",
                                                           "training.json"]
    record = json.loads((exported / "training.json").read_text())
    assert record["policy_steps"] == record["environment_steps"] == 64 and record["wall_time_s"] > 0
    assert [s["start_steps"] for s in record["sessions"]] == [0, 32] and len(record["sessions"][0]["commit"]) == 40
    assert all(s["end_steps"] == end for s, end in zip(record["sessions"], (32, 64), strict=True))
    assert trained_seeds(exported) == set(read_curves(run_dir).train_seeds) | set(read_curves(run_dir).eval_seeds.flat)
    assert {0, 10_000} <= trained_seeds(exported)
    observation = np.zeros(31, dtype=np.float32)
    assert np.array_equal(load_checkpoint(exported / "policy").action(observation),
                          load_checkpoint(final).action(observation))
    with pytest.raises(FileExistsError, match="remove it first"):
        export_policy(run_dir, exported, "final")
    (tmp_path / "again.partial").mkdir()  # an export that was interrupted
    with pytest.raises(FileExistsError, match="interrupted"):
        export_policy(run_dir, tmp_path / "again", "final")
    assert not (tmp_path / "again").exists()


def test_runs_are_compared_by_their_evaluations(ppo_run, tmp_path, capsys):
    run_dir = ppo_run[0]
    summary = summarize_run("ppo", run_dir)
    assert (summary.first_success_steps, summary.final_success, summary.steps) == (None, 0.0, 64)
    assert summary.final_error_m == pytest.approx(read_curves(run_dir).eval_error[-1].mean())
    rl_curves.main([f"ppo={run_dir}", f"again={run_dir}", "--out", str(tmp_path / "cmp.png"), "--task", "slit_open"])
    printed = capsys.readouterr().out
    assert (tmp_path / "cmp.png").stat().st_size > 0 and "| ppo | never | 0 % |" in printed and "| again |" in printed
    with pytest.raises(SystemExit):
        rl_curves.main([str(run_dir), "--out", str(tmp_path / "x.png")])  # no LABEL=


def test_resuming_with_other_settings_is_refused(ppo_run):
    run_dir, _, _ = ppo_run
    with pytest.raises(ValueError, match="differs in ppo"):
        train_policy(train_config(["algo=ppo", "total_timesteps=256"]), run_dir)


def test_sac_smoke_run_keeps_its_replay_buffer(env, tmp_path, capfd):
    cfg = train_config(["env=maniskill", "algo=sac", "observation=features", "total_timesteps=16",
                        "sac.learning_starts=8", "sac.batch_size=8",
                        "sac.buffer_size=1000", "checkpoint_every=16", "eval.every=16"])
    final = train_policy(cfg, tmp_path)
    bar = capfd.readouterr().err
    assert "train_rl: 100%" in bar and "16/16" in bar, "the progress bar reached the total"
    assert json.loads((final / "policy.json").read_text())["algo"] == "sac"
    step = tmp_path / "checkpoints" / "step_000000016"
    assert (step / "replay_buffer.npz").exists() and not (final / "replay_buffer.npz").exists()
    action = load_checkpoint(final).action(np.zeros(50, dtype=np.float32))  # the features layout's
    assert action.shape == (12,) and np.abs(action).max() <= 1

    venv = VecNormalize(DummyVecEnv([lambda: env]), gamma=cfg["sac"]["gamma"])
    sac_kwargs = {k: cfg["sac"][k] for k in ("buffer_size", "learning_starts", "batch_size", "policy_kwargs")}
    resumed = SAC("MlpPolicy", venv, device="cpu", **sac_kwargs)
    restore_training(step, resumed, venv)
    buffer = resumed.replay_buffer
    assert resumed.num_timesteps == 16 and buffer.pos == 16 and not buffer.full
    assert np.abs(buffer.observations[:16]).sum() > 0 and not buffer.observations[16:].any()
    assert resumed.log_ent_coef.requires_grad and resumed.ent_coef_optimizer.param_groups[0]["params"][0] is \
        resumed.log_ent_coef, "the entropy coefficient stays the optimizer's parameter"


def test_rl_controller_acts_within_the_speed_limit(ppo_run):
    controller = control_plugins.make({"name": "rl", "checkpoint": str(ppo_run[1]), "deterministic": False})
    rng = np.random.default_rng(4)
    for scale in (0.01, 1.0, 100.0):  # far outside anything seen in training, too
        obs = ControlObservation(t=scale, dt=0.1, q=rng.normal(size=12), p=rng.normal(scale=scale, size=18),
                                 p_star=rng.normal(size=18))
        q_dot = controller.act(obs)
        assert q_dot.shape == (12,) and np.abs(q_dot).max() <= SPEED + 1e-12


def test_rl_controller_without_checkpoint_builds_but_refuses_to_act():
    controller = control_plugins.make({"name": "rl", "checkpoint": None})
    obs = ControlObservation(t=0.0, dt=0.1, q=np.zeros(12), p=np.zeros(18), p_star=np.zeros(18))
    with pytest.raises(ValueError, match=r"controller\.checkpoint="):
        controller.act(obs)
    with pytest.raises(ValueError, match=r"controller\.checkpoint="):
        controller.prepare()
    missing = control_plugins.make({"name": "rl", "checkpoint": "/nonexistent"})  # read by prepare(), not here
    with pytest.raises(FileNotFoundError, match="/nonexistent is not an RL checkpoint"):
        missing.prepare()
    with pytest.raises(FileNotFoundError, match="not an RL checkpoint"):
        missing.act(obs)
