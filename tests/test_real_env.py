"""The real env's dry run: the Task A sim behind the stand-in and a software RealSense, through the bridge (the
stream, the limits, the start check, pyrealsense2's processing); Ctrl-C stops the arms; the experiment config
takes ``env=real``. Skipped without the extra (pyrealsense2)."""

from __future__ import annotations

import numpy as np
import pytest

from dom_tasks.real.extra import real_extra_missing
from dom_tasks.real.options import RealEnvOptions

MISSING = real_extra_missing(("pyrealsense2",))
needs_extra = pytest.mark.skipif(MISSING is not None, reason=f"the real extra is not installed: {MISSING}")
TASK_KWARGS = dict(obs_mode="pointcloud", sim_backend="physx_cpu", render_backend="sapien_cpu", fem_device="cpu")


@pytest.fixture(scope="module")
def dry_env(tmp_path_factory):
    from dom_tasks.real.env import make_real_env

    log_dir = tmp_path_factory.mktemp("bridge")
    env = make_real_env("DOM-SlitOpen-v1", TASK_KWARGS, RealEnvOptions(dry_run=True, log_dir=str(log_dir)))
    yield env, log_dir
    env.close()


@needs_extra
def test_the_dry_run_sees_the_sims_sponge_and_moves_its_arms(dry_env):
    from dom_tasks.scene.camera import CAMERA_UID, capture_object_cloud

    env, log_dir = dry_env
    obs, info = env.reset(seed=0)
    sim = env.sim_cell.sim
    sim.scene.update_render(update_sensors=True, update_human_render_cameras=False)
    truth = capture_object_cloud(sim.scene.sensors[CAMERA_UID], sim.sponge_render.segmentation_id)
    same = np.isin(obs["pixels"], truth.pixels)
    assert same.mean() > 0.99 and np.isin(truth.pixels, obs["pixels"]).mean() > 0.98  # colour+depth segmentation
    index = np.searchsorted(truth.pixels, obs["pixels"][same])
    assert np.median(np.linalg.norm(obs["cloud"][same] - truth.points[index], axis=1)) < 1e-3
    assert len(info["target_clouds"]) == 1 and len(info["target_pixels"][0]) == len(info["target_clouds"][0])
    assert env.task_options.camera_pixels == 320 * 240 and info["q"].shape == (1, 12)
    q0 = info["q"][0].numpy()
    command = np.r_[-0.02, np.zeros(5), 0.02, np.zeros(5)]
    for _ in range(3):
        obs, _, terminated, _, info = env.step(command)
    assert not terminated and bool(info["fem_converged"][0])
    moved = info["q"][0].numpy() - q0
    assert -0.006 < moved[0] < -0.004 and 0.004 < moved[6] < 0.006  # 3 periods at 0.02 rad/s, ramped up
    np.testing.assert_allclose(env.sim_cell.sim.agent.agents[0].robot.get_qpos()[0, 0].item(), info["q"][0, 0].item(),
                               atol=1e-6)  # the stand-in reads the sim's joints
    sent = env.arms.log.arrays()["command_sent"]
    assert len(sent) == 2 * 3 * 13 and np.abs(sent).max() <= 0.02 + 1e-12
    obs, info = env.reset(seed=0)  # the episode's end stops the arms and writes its log
    np.testing.assert_allclose(info["q"][0].numpy(), q0, atol=1e-6)  # back at the start, at rest (no drift)
    with np.load(log_dir / "bridge_episode_000.npz") as saved:
        assert any(text.startswith("speedStop: episode end") for text in saved["event_text"])
        assert len(saved["command_t"]) == 2 * 3 * 13  # that episode's commands only
    assert len(env.arms.log.commands) == 0


@needs_extra
def test_ctrl_c_in_a_step_stops_the_arms(dry_env, monkeypatch):
    env, _ = dry_env
    env.reset(seed=0)

    def interrupted(period_s):
        raise KeyboardInterrupt

    monkeypatch.setattr(env.sim_cell, "after_period", interrupted)
    with pytest.raises(KeyboardInterrupt):
        env.step(np.zeros(12))
    assert env.arms.stream.stop_reason.startswith("KeyboardInterrupt in step")
    assert all(call.name == "speedStop" for call in (arm.calls[-1] for arm in env.sim_cell.arms))


def test_real_options_refuse_unknown_keys_naming_the_allowed():
    with pytest.raises(ValueError, match=r"real.arms: unknown keys \['nope'\]; ArmsOptions takes"):
        RealEnvOptions.from_mapping({"arms": {"nope": 1}})
    options = RealEnvOptions.from_mapping({"dry_run": True, "arms": {"limits": {"tcp_low": [-0.5, -0.1, 0.05]}}})
    assert options.dry_run and options.arms.limits.tcp_low == (-0.5, -0.1, 0.05)


def test_env_real_composes_and_is_checked_at_the_door():
    from dom_experiments.config import compose_experiment
    from dom_experiments.loop.runner import check_settings

    cfg = compose_experiment(["env=real", "real.dry_run=true", "real.log_dir="])
    assert cfg["real"]["dry_run"] is True
    check_settings(cfg)
    with pytest.raises(ValueError, match="real.camera: unknown keys"):
        check_settings({**cfg, "real": {"camera": {"colour": 1}}})
    assert compose_experiment([])["real"] is None
