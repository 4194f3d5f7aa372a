"""The experiment runner: metrics on known logs, a short closed-loop run, resume, crash isolation."""

import json
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import control_plugins
import dom_tasks.envs  # noqa: F401  (registers the tasks)
import perception
from dom_experiments import FeatureReader, run_experiment
from dom_experiments.config import CONFIG_DIR, EXPERIMENT, group_config, register_resolvers
from dom_experiments.loop import runner
from dom_experiments.loop.features import sampling_spread
from dom_experiments.loop.metrics import summarize, trial_metrics
from dom_experiments.loop.runner import rescore
from dom_experiments.loop.trial import TrialConfig, run_trial
from dom_tasks.common.point_ops import farthest_point_sample
from perception import KeypointExtractor


def synthetic_log(norm, stage=None, dt=0.1):
    steps = len(norm)
    return {"t": np.arange(steps) * dt, "error_norm": np.asarray(norm), "true_error_norm": np.asarray(norm),
            "stage": np.zeros(steps, int) if stage is None else np.asarray(stage), "success": np.ones(steps, bool),
            "perceived_success": np.zeros(steps, bool),
            "violations": np.zeros(steps, int)}


def test_convergence_time_is_when_the_error_enters_and_stays_in_the_band():
    norm = [0.05, 0.03, 0.01, 0.02, 0.01] + [0.005] * 30  # enters at 0.2 s, leaves, stays from 0.4 s
    metrics = trial_metrics(synthetic_log(norm), threshold=0.015)
    assert metrics["convergence_time_s"] == pytest.approx(0.4)
    assert metrics["steady_state_error_cm"] == pytest.approx(0.5)
    assert metrics["duration_s"] == pytest.approx(3.5)
    assert not metrics["perceived_success"]
    flickering = {**synthetic_log(norm), "perceived_success": np.arange(len(norm)) % 2 == 0}  # half the steps
    assert trial_metrics(flickering, threshold=0.015)["perceived_success"]
    flickering["perceived_success"][-20:] = np.arange(20) % 3 == 0  # a third of the last 2 s
    assert not trial_metrics(flickering, threshold=0.015)["perceived_success"]


def test_convergence_counts_only_the_final_stage_and_never_is_nan():
    stage = [0] * 10 + [1] * 10
    norm = [0.001] * 10 + [0.05] * 5 + [0.001] * 5
    assert trial_metrics(synthetic_log(norm, stage), 0.015)["convergence_time_s"] == pytest.approx(1.5)
    assert np.isnan(trial_metrics(synthetic_log([0.05] * 20), 0.015)["convergence_time_s"])
    summary = summarize([trial_metrics(synthetic_log(n), 0.015) for n in ([0.05] * 20, [0.001] * 20)])
    assert summary["convergence_time_s"]["n"] == 1 and summary["success_rate"]["mean"] == 1.0


def experiment(controller, trials=2):
    return {
        "task": {"name": "slit_open", "env_id": "DOM-SlitOpen-v1",
                 "env_kwargs": {"obs_mode": "state", "sim_backend": "physx_cpu", "render_backend": "none"}},
        "perception": {"name": "oracle", "num_keypoints": 32},
        "controller": controller, "seed": 0, "trials": trials, "duration_s": 6.0, "hold_s": 1.0,
        "calibration": {"samples": 20, "hold_steps": 1}, "cloud_sampling": "farthest_point",
        "cloud_resamples": 1, "target_resamples": 1,
        "stage_switch": "perceived", "force_task_mismatch": False,
    }


def test_short_ppc_run_writes_logs_metrics_figures_and_resumes(tmp_path):
    cfg = experiment({"name": "ppc", "bounds": "task_a"})
    summary = run_experiment(cfg, tmp_path, progress=False)
    assert summary["crashed"] == 0 and len(summary["trials"]) == 2
    trial = tmp_path / "trial_000_seed0"
    log = np.load(trial / "log.npz")
    assert log["p"].shape[1] == 18 and log["q_dot"].shape[1] == 12
    assert np.abs(log["q_dot"]).max() <= 0.03 + 1e-9
    assert log["error_norm"][-1] < log["error_norm"][0], "PPC reduces the Task A error within 6 s"
    # the oracle's perceived features are the ground truth: the paper's protocol agrees with the env at every step
    assert log["success"].any()
    np.testing.assert_array_equal(log["perceived_success"], log["success"])
    for name in ("error_norm.png", "trajectories.png", "axis_errors.png"):
        assert (trial / name).stat().st_size > 1000
    assert "mean +- std" in (tmp_path / "summary.md").read_text()
    stamp = (trial / "metrics.json").stat().st_mtime_ns
    resumed = run_experiment(cfg, tmp_path, progress=False)  # finished trials are kept, not rerun
    assert (trial / "metrics.json").stat().st_mtime_ns == stamp
    assert resumed["trials"] == summary["trials"]
    rescored, table = rescore(tmp_path)  # the logs alone give the same metrics
    without_figures = [{k: v for k, v in trial.items() if k != "figures"} for trial in summary["trials"]]
    assert json.dumps(rescored["trials"]) == json.dumps(without_figures) and "mean +- std" in table
    with pytest.raises(ValueError, match="holds a different experiment"):
        run_experiment(experiment({"name": "hold"}), tmp_path, progress=False)


def test_a_learned_extractor_without_weights_is_refused_before_anything_runs(tmp_path):
    cfg = {**experiment({"name": "hold"}), "perception": {"name": "keygrid", "num_keypoints": 32, "weights": None}}
    with pytest.raises(ValueError, match="perception.weights="):
        run_experiment(cfg, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_a_crashing_trial_is_recorded_and_the_others_run(tmp_path, monkeypatch):
    def crash_on_seed_0(env, reader, controller, config, progress):
        if config.seed == 0:
            raise RuntimeError("a plugin's bug")
        return real_run_trial(env, reader, controller, config, progress)

    real_run_trial = runner.run_trial
    monkeypatch.setattr(runner, "run_trial", crash_on_seed_0)
    cfg = {**experiment({"name": "hold"}), "duration_s": 0.3}
    summary = run_experiment(cfg, tmp_path, progress=False)
    assert summary["crashed"] == 1 and summary["trials"][1]["outcome"] != "crashed"
    assert "a plugin's bug" in (tmp_path / "trial_000_seed0" / "error.txt").read_text()
    assert json.loads((tmp_path / "summary.json").read_text())["crashed"] == 1
    monkeypatch.setattr(runner, "run_trial", real_run_trial)  # a resume runs the crashed trial again, its record kept
    resumed = run_experiment(cfg, tmp_path, progress=False)
    assert resumed["crashed"] == 0 and not (tmp_path / "trial_000_seed0" / "error.txt").exists()
    aside, = (tmp_path / "trial_000_seed0").glob("set_aside_*")
    assert "a plugin's bug" in (aside / "error.txt").read_text()


def test_a_controller_option_it_does_not_take_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(TypeError, match="no_such_option"):
        run_experiment(experiment({"name": "hold", "no_such_option": 1}), tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


class OffsetReader(FeatureReader):
    """The oracle's features shifted by a constant ``offset`` m: a perception whose error differs from the truth."""

    def __init__(self, env, offset: float):
        super().__init__(perception.make({"name": "oracle", "num_keypoints": 32}), env)
        self.offset = offset

    def features(self, obs, info, **options):
        return super().features(obs, info, **options) + self.offset


@pytest.mark.parametrize("offset, switches", [(0.0, True), (0.05, False)])
def test_stages_end_on_the_perceived_error_not_on_the_ground_truth(offset, switches):
    """Task B with its targets at the start (target_scale 0): the ground-truth error is 0 from the first step,
    so only the perceived error decides; a 5 cm perception bias keeps the trial in stage 0."""
    env = gym.make("DOM-SquareGrab-v1", obs_mode="state", sim_backend="physx_cpu", render_backend="none",
                   target_scale=0.0, stage_switch="perceived")
    try:
        log = run_trial(env, OffsetReader(env, offset), control_plugins.make({"name": "hold"}),
                        TrialConfig(seed=0, duration_s=0.4, hold_s=10.0), progress=False)
        assert log["true_error_norm"].max() < 1e-6
        assert (log["stage"][-1] == 1) == switches
        if switches:  # the perceived error at step 0 ends stage 0; the env reports stage 1 from the next step
            np.testing.assert_array_equal(log["stage"], [0, 1, 1, 1])
        with pytest.raises(ValueError, match="stage_switch='ground_truth'"):
            run_trial(env, OffsetReader(env, offset), control_plugins.make({"name": "hold"}),
                      TrialConfig(seed=0, duration_s=0.1, hold_s=1.0, stage_switch="ground_truth"), progress=False)
    finally:
        env.close()


def test_the_env_switches_stages_itself_only_on_the_ground_truth_option():
    for switch, stage_after in (("ground_truth", 1), ("perceived", 0)):
        env = gym.make("DOM-SquareGrab-v1", obs_mode="state", sim_backend="physx_cpu", render_backend="none",
                       target_scale=0.0, stage_switch=switch)
        try:
            env.reset(seed=0)
            _, _, _, _, info = env.step(np.zeros(12))
            assert int(info["stage"][0]) == stage_after
            if switch == "perceived":
                env.unwrapped.advance_stage()
                _, _, _, _, info = env.step(np.zeros(12))
                assert int(info["stage"][0]) == 1 and bool(info["stage_success"][0])
            with pytest.raises(ValueError, match="last stage"):
                env.unwrapped.advance_stage()
        finally:
            env.close()
    with pytest.raises(ValueError, match="stage_switch must be one of"):  # the old word for "perceived"
        gym.make("DOM-SquareGrab-v1", obs_mode="state", sim_backend="physx_cpu", render_backend="none",
                 stage_switch="external")


class SampledKeypoints(KeypointExtractor):
    """32 keypoints = a farthest-point sample of the cloud: a learning-free extractor of the camera cloud."""

    num_keypoints = 32

    def extract_batch(self, cloud):
        index = farthest_point_sample(cloud, self.num_keypoints)
        return torch.stack([c[i] for c, i in zip(cloud, index, strict=True)])


def test_point_cloud_features_come_from_the_prepared_camera_cloud_near_the_roi():
    env = gym.make("DOM-SlitOpen-v1", obs_mode="pointcloud", sim_backend="physx_cpu", render_backend="sapien_cpu")
    try:
        obs, info = env.reset(seed=0)
        reader = FeatureReader(SampledKeypoints(), env, num_points=512)
        reader.select_roi(obs, info)
        p, p_star = reader.features(obs, info), reader.target_features(info, 0)
        assert p.shape == p_star.shape == (18,)
        roi_points = info["features"][0].numpy().reshape(-1, 3)
        # the camera sees the top surface; the chosen keypoints lie near the ROI's material points
        assert np.linalg.norm(p.reshape(-1, 3) - roi_points, axis=1).max() < 0.05
        assert np.abs(p_star - p).max() > 0.005, "the target cloud is the opened sponge, not the start"
    finally:
        env.close()


class CloudCentroid(KeypointExtractor):
    """Every keypoint at the cloud's centroid: what a network's subset sensitivity looks like, in closed form."""

    num_keypoints = 6

    def extract_batch(self, cloud):
        return cloud.mean(dim=1, keepdim=True).expand(-1, self.num_keypoints, -1)


def test_averaging_over_resampled_clouds_shrinks_the_sampling_noise_like_one_over_sqrt_count():
    rng = np.random.default_rng(3)
    cloud = rng.uniform([0, 0, 0], [0.1, 0.06, 0.01], (8000, 3)).astype(np.float32)
    env = SimpleNamespace(unwrapped=SimpleNamespace(sponge_cloud=lambda obs: cloud))
    readings = {}
    for count in (2, 32):
        reader = FeatureReader(CloudCentroid(), env, num_points=256, resamples=count, seed=count)
        readings[count] = np.array([reader.keypoints(None, {})[0] for _ in range(30)])
    spread = {count: np.linalg.norm(r - r.mean(axis=0), axis=1).mean() for count, r in readings.items()}
    assert spread[32] < 0.4 * spread[2]  # 1/sqrt(16) = 0.25 expected
    assert np.linalg.norm(readings[32].mean(axis=0) - readings[2].mean(axis=0)) < spread[2]  # no shift
    # the target cloud is read once per episode, with its own count; per-step readings keep theirs
    reader = FeatureReader(CloudCentroid(), env, num_points=256, resamples=1, target_resamples=32, seed=5)
    reader.roi = np.arange(6)
    targets = np.array([reader.target_features({"target_clouds": [cloud]}, 0)[:3] for _ in range(30)])
    assert np.linalg.norm(targets - targets.mean(axis=0), axis=1).mean() < 0.4 * spread[2]
    for bad in ({"resamples": 0}, {"target_resamples": 0}):
        with pytest.raises(ValueError, match="resamples"):
            FeatureReader(CloudCentroid(), env, **bad)


def test_sampling_spread_measures_the_subset_noise_and_its_reduction():
    cloud = np.random.default_rng(4).uniform([0, 0, 0], [0.1, 0.06, 0.01], (8000, 3)).astype(np.float32)
    env = SimpleNamespace(unwrapped=SimpleNamespace(sponge_cloud=lambda obs: cloud))
    single, _ = sampling_spread(FeatureReader(CloudCentroid(), env, num_points=256, seed=1), cloud, repeats=6)
    many, wall_ms = sampling_spread(FeatureReader(CloudCentroid(), env, num_points=256, resamples=32), cloud, 6)
    assert single > 0 and 0 < many < single and wall_ms > 0
    with pytest.raises(ValueError, match="repeats"):
        sampling_spread(FeatureReader(CloudCentroid(), env), cloud, repeats=1)


@pytest.mark.parametrize("field, value, message", [
    ("duration_s", 0, "duration_s must be > 0"), ("duration_s", -1.0, "duration_s must be > 0"),
    ("duration_s", float("nan"), "duration_s must be a finite number"), ("hold_s", -0.5, "hold_s must be >= 0"),
    ("seed", "abc", "seed must be an integer"), ("seed", -1, "seed must be >= 0"), ("seed", 1.5, "seed must be"),
    ("calibration_samples", 0, "calibration_samples must be >= 1"),
    ("calibration_hold_steps", True, "calibration_hold_steps must be an integer"),
    ("stage_switch", "sometimes", "stage_switch must be one of"),
])
def test_a_trial_config_refuses_bad_values_naming_them(field, value, message):
    good = dict(seed=0, duration_s=1.0, hold_s=2.0)
    TrialConfig(**good)
    with pytest.raises(ValueError, match=message):
        TrialConfig(**{**good, field: value})


@pytest.mark.parametrize("override, message", [("trials=0", "trials must be an integer from 1 to 100,000"),
                                               ("trials=-1", "trials must be an integer from 1 to 100,000"),
                                               ("duration_s=0", "duration_s must be > 0"),
                                               ("seed=-1", "seed must be >= 0")])
def test_a_bad_experiment_fails_before_anything_is_built_or_written(tmp_path, override, message):
    register_resolvers()
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(EXPERIMENT, overrides=[override])
    cfg = OmegaConf.to_container(cfg, resolve=True)
    with pytest.raises(ValueError, match=message):
        run_experiment(cfg, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_a_checkpoint_trained_on_another_task_is_refused_unless_forced(tmp_path):
    letter_model = group_config("perception", "keygrid", ["task=letter_shape", "perception_sizes@perception=fast",
                                                        "perception.model=keygrid_fast"])
    cfg = {**experiment({"name": "hold"}), "perception": letter_model}
    with pytest.raises(ValueError, match="letter_shape"):
        run_experiment(cfg, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()
    extractor = perception.make(cfg["perception"])
    assert "trained on letter_shape data, running slit_open" in extractor.check_trained_for("slit_open", force=True)
