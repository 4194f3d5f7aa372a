"""The path-consistency diagnosis (dom_experiments/analysis/path_consistency.py): its measures on analytic plants, and
the recording on a real task (the scripted path reaches the target, probes return, a logged path replays); the
feature descent (dom_experiments/analysis/feature_descent.py) with the oracle on that task."""

import gymnasium as gym
import numpy as np
import pytest
import torch

import control_plugins
import dom_tasks.envs  # noqa: F401  (registers the tasks)
import perception
from control_plugins.common.calibration import CalibrationData
from dom_experiments.analysis.feature_descent import descend_features
from dom_experiments.analysis.path_consistency import (
    Frame,
    LoggedPath,
    PathRecording,
    ScriptedPath,
    Waypoint,
    consistency,
    load_recording,
    record_path,
    save_recording,
)
from dom_experiments.loop.features import FeatureReader
from dom_tasks.agents import flat_qpos
from dom_tasks.common.joints import NUM_JOINTS
from dom_tasks.tasks.scripted import joint_line_action

POINTS = 8  # material points of the analytic plant; the first 3 are the ROI
RNG = np.random.default_rng(0)
GAIN = RNG.normal(0.0, 0.05, (3 * POINTS, NUM_JOINTS))  # m/rad
BASE = RNG.uniform(-0.1, 0.1, (POINTS, 3))


def plant_frame(q: np.ndarray, curvature: float = 0.0) -> Frame:
    """The material points of a plant linear in ``q`` (plus ``curvature`` times a quadratic term), m."""
    points = BASE + (GAIN @ q + curvature * np.sum(q**2)).reshape(POINTS, 3)
    return Frame(q=q, cloud=np.empty((0, 3)), pixels=np.empty(0, np.int64), material_points=points.astype(np.float32),
                 roi=points[:3].reshape(-1), nodes=points, stage=0)


def plant_recording(curvature: float = 0.0, steps: int = 60, delta: float = 0.01) -> PathRecording:
    q0, q_end = np.zeros(NUM_JOINTS), RNG.uniform(-0.2, 0.2, NUM_JOINTS)
    path = [plant_frame(q0 + (q_end - q0) * k / steps, curvature) for k in range(steps + 1)]

    def waypoint(index: int) -> Waypoint:
        q = path[index].q
        return Waypoint(index=index, plus=[plant_frame(q + delta * e, curvature) for e in np.eye(NUM_JOINTS)],
                        minus=[plant_frame(q - delta * e, curvature) for e in np.eye(NUM_JOINTS)])

    samples = 30
    calibration_q = q0 + RNG.uniform(-0.03, 0.03, (samples + 1, NUM_JOINTS))
    calibration = CalibrationData(q=calibration_q[:-1], p=np.c_[np.arange(samples), np.zeros((samples, 2))],
                                  dq=np.diff(calibration_q, axis=0), dp=np.c_[np.ones(samples), np.zeros((samples, 2))])
    end = path[-1]
    reset_info = {"target_material_points": torch.from_numpy(end.material_points[None, None])}
    return PathRecording(task="plant", seed=0, kind="scripted", reset_info=reset_info, start=path[0], path=path,
                         waypoints=[waypoint(i) for i in (0, steps // 2, steps)], end=[end] * 4,
                         calibration=calibration, calibration_frames=[plant_frame(q, curvature) for q in calibration_q])


class NoEnv:
    unwrapped = None


def oracle_report(recording: PathRecording, noise_mm: float = 0.0):
    reader = FeatureReader(perception.make("oracle", num_keypoints=POINTS, noise_mm=noise_mm, noise_seed=1), NoEnv())
    controller = control_plugins.make({"name": "ppc", "bounds": "task_a"})
    return consistency(recording, reader, controller, progress=False)


def test_exact_features_of_a_linear_plant_are_consistent_everywhere():
    report = oracle_report(plant_recording())
    summary = report.summary()
    assert summary["vs_material"] < 1e-4 and summary["rows_material"] == 1.0  # float32 readings
    assert summary["gain"] == pytest.approx(1.0, abs=1e-4)
    assert summary["explained"] == pytest.approx(1.0, abs=1e-4)
    assert summary["slide_mm"] < 1e-3 and summary["step_jitter_mm"] < 1e-3 and summary["target_mm"] < 1e-3
    # the fit recovers the plant where it was calibrated; farther on its RBF units fade (width 1 in [q; p] units)
    assert report.waypoints[0].vs_controller < 0.05 and summary["rows_controller"] == 1.0


def test_a_curved_plant_is_less_linear_and_leaves_the_calibrated_estimate_behind():
    straight, curved = oracle_report(plant_recording()), oracle_report(plant_recording(curvature=1.0))
    assert curved.summary()["explained"] < straight.summary()["explained"] - 0.01
    # the estimate calibrated at the start fits the start, not the far end
    assert curved.waypoints[-1].vs_controller > 2 * curved.waypoints[0].vs_controller
    assert curved.summary()["vs_material"] < 1e-4  # the oracle still reads the material


def test_step_jitter_estimates_the_standard_deviation_of_iid_reading_noise():
    report = oracle_report(plant_recording(steps=200), noise_mm=2.0)
    assert report.step_jitter_mm == pytest.approx(2.0, rel=0.1)
    summary = report.summary()
    assert summary["vs_material"] > 0.01  # the noisy probes move the Jacobian, and all of that is noise:
    assert 0.7 < summary["vs_material"] / summary["noise"] < 1.4


def test_a_saved_recording_reads_back_the_same_without_pickle(tmp_path):
    recording = plant_recording(steps=20)
    identity = {"task": "plant", "seed": 0, "log": None, "calibration": {"samples": 30, "hold_steps": 5}}
    save_recording(tmp_path / "recording.npz", recording, identity)
    stored = load_recording(tmp_path / "recording.npz")
    assert stored.identity == identity
    again = stored.recording
    assert isinstance(again.reset_info["target_material_points"], torch.Tensor)
    for a, b in [(again.start, recording.start), (again.path[7], recording.path[7]),
                 (again.waypoints[1].plus[3], recording.waypoints[1].plus[3])]:
        assert a.stage == b.stage and all(np.array_equal(getattr(a, k), getattr(b, k))
                                          for k in ("q", "cloud", "pixels", "material_points", "roi", "nodes"))
    np.testing.assert_array_equal(again.calibration.dq, recording.calibration.dq)
    assert oracle_report(again).summary() == oracle_report(recording).summary()


@pytest.fixture(scope="module")
def env():
    env = gym.make("DOM-SlitOpen-v1", obs_mode="pointcloud", stage_switch="perceived", sim_backend="physx_cpu",
                   render_backend="sapien_cpu")
    yield env
    env.close()


def test_a_recorded_scripted_path_reaches_the_target_and_a_logged_path_replays(env, tmp_path):
    recording = record_path(env, ScriptedPath(), seed=3, waypoints=2, probe_steps=1, end_readings=2,
                            calibration_samples=13, calibration_hold_steps=1, progress=False)
    task = env.unwrapped
    target_q = task.targets[0]["qpos"]
    assert np.abs(recording.path[-1].q - target_q).max() < 2e-3
    assert len(recording.calibration_frames) == 14 and recording.calibration.q.shape == (13, NUM_JOINTS)
    for waypoint in recording.waypoints:
        assert len(waypoint.plus) == len(waypoint.minus) == NUM_JOINTS
        moved = np.array([up.q - down.q for up, down in zip(waypoint.plus, waypoint.minus, strict=True)])
        np.testing.assert_allclose(np.diag(moved), 2 * task.task_options.joint_speed_clip * task.control_timestep,
                                   rtol=0.05)
    reader = FeatureReader(perception.make("oracle", num_keypoints=len(recording.start.material_points)), env)
    summary = consistency(recording, reader, control_plugins.make({"name": "ppc", "bounds": "task_a"}),
                          progress=False).summary()
    for waypoint in recording.waypoints:  # the FEM's exact Jacobian recorded at each waypoint
        assert waypoint.exact.shape == (recording.start.roi.shape[0], NUM_JOINTS)
    # the oracle reads the material itself: its probed Jacobian is the probes' central differences of the material,
    # and its gap to the exact one is theirs (measured 1.5-1.7 % with one-period probes: the arms and the sponge)
    assert summary["vs_material"] == pytest.approx(summary["material_fd"], abs=1e-5)
    assert 0 < summary["material_fd"] < 0.05 and summary["slide_mm"] < 1e-3 and summary["target_mm"] < 1.0
    save_recording(tmp_path / "recording.npz", recording, {"seed": 3})  # the env's reset info, target clouds too
    stored = load_recording(tmp_path / "recording.npz").recording
    clouds = [stored.reset_info["target_clouds"], recording.reset_info["target_clouds"]]
    assert [len(c) for c in clouds[0]] == [len(c) for c in clouds[1]]
    assert consistency(stored, reader, control_plugins.make({"name": "ppc", "bounds": "task_a"}),
                       progress=False).summary() == summary

    steps = 10
    log = {"q": np.array([f.q for f in recording.path[:steps]]),
           "q_dot": np.diff([f.q for f in recording.path[:steps + 1]], axis=0) / task.control_timestep,
           "stage": np.zeros(steps, dtype=int)}
    replay = record_path(env, LoggedPath(log, tolerance=1e-3), seed=3, waypoints=2, probe_steps=1,
                         calibration_samples=13, calibration_hold_steps=1, progress=False)
    assert len(replay.path) == steps + 1 and not replay.end
    for original, again in zip(recording.path[:steps + 1], replay.path, strict=True):
        np.testing.assert_allclose(again.roi, original.roi, atol=1e-4)
    with pytest.raises(ValueError, match="left the logged path"):
        record_path(env, LoggedPath({**log, "q": log["q"] + 0.01}), seed=3, waypoints=2, probe_steps=1,
                    calibration_samples=13, calibration_hold_steps=1, progress=False)


def test_the_feature_descent_lowers_the_oracles_error_and_reads_it_as_the_truth(env):
    """Gauss-Newton on the oracle's measured Jacobian from a logged state: the perceived error is the true one,
    and a step along it lowers both."""
    task = env.unwrapped
    env.reset(seed=3)
    q, q_dot = [], []
    for _ in range(6):
        q.append(flat_qpos(task.agent)[0].cpu().numpy().astype(np.float64))
        command = joint_line_action(task)
        q_dot.append(command)
        env.step(command)
    log = {"q": np.array(q), "q_dot": np.array(q_dot), "stage": np.zeros(len(q), dtype=int)}
    reader = FeatureReader(perception.make("oracle"), env)
    steps = descend_features(env, reader, log, from_step=5, iterations=1, seed=3, move_steps=2, probe_steps=1)
    assert [s.iteration for s in steps] == [-1, 0]
    for s in steps:
        assert s.perceived_error == pytest.approx(s.true_error, abs=1e-6)
    assert steps[1].true_error < steps[0].true_error - 1e-4
    assert steps[1].singular_max >= steps[1].singular_min > 0
    with pytest.raises(ValueError, match="from_step must be in"):
        descend_features(env, reader, log, from_step=6, iterations=1, seed=3)
