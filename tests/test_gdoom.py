"""G-DOOM on the analytic dual-UR3 plant: the graph model against a constant-velocity guess on held-out
episodes, the MPPI planner against the exact optimum of a linear model, and the closed loop; the task models
that ``controller=gdoom`` loads by default."""

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from mani_skill.utils.registration import REGISTERED_ENVS
from omegaconf import OmegaConf

import control_plugins
import dom_tasks.envs  # noqa: F401  (registers the sponge tasks)
from control_plugins.common.bounded_command import box_damped_least_squares
from control_plugins.gdoom import GDOOMController
from control_plugins.gdoom.dynamics import GraphDynamicsConfig, KeypointGraphDynamics
from control_plugins.gdoom.motion_data import MotionSequences, plant_motion_sequences
from control_plugins.gdoom.planner import MPPIPlanner
from control_plugins.gdoom.training import TrainingConfig, one_step_errors, train_graph_dynamics
from dom_experiments.analysis.analytic_plant import DualArmStripPlant, rollout
from dom_experiments.config import CONFIG_DIR, EXPERIMENT, group_options, register_resolvers
from dom_tasks.tasks.options import SpongeTaskOptions

DT = 0.1
LIMIT = 0.03


@pytest.fixture(scope="module")
def plant():
    return DualArmStripPlant()


def plant_episodes(plant, num_episodes, seed):
    return plant_motion_sequences(plant, DT, num_episodes=num_episodes, steps=60, seed=seed)


@pytest.fixture(scope="module")
def trained(plant, tmp_path_factory):
    """A small model (about 15 s on one CPU thread) trained on 40 random-motion episodes; its checkpoint."""
    torch.set_num_threads(1)
    model, history = train_graph_dynamics(plant_episodes(plant, 40, seed=0), hidden=32,
                                          training=TrainingConfig(iterations=600, batch=32))
    assert history[-1] < 0.2 * history[0]
    path = tmp_path_factory.mktemp("gdoom") / "model.pt"
    model.save(path)
    return model, path


def test_motion_data_round_trips_and_rejects_foreign_files(plant, tmp_path):
    data = plant_episodes(plant, 2, seed=3)
    assert data.q.shape == (2, 61, 12) and data.q_dot.shape == (2, 60, 12) and data.p.shape == (2, 61, 18)
    np.testing.assert_allclose(np.diff(data.q, axis=1), DT * data.q_dot, atol=1e-15)  # the plant integrates exactly
    assert np.abs(data.q_dot).max() <= LIMIT
    data.save(tmp_path / "motions.npz")
    loaded = MotionSequences.load(tmp_path / "motions.npz")
    np.testing.assert_array_equal(loaded.p, data.p)
    assert loaded.dt == DT
    np.savez(tmp_path / "other.npz", q=data.q)
    with pytest.raises(ValueError, match=r"other\.npz lacks q_dot, p, dt .*expected a motion-sequence file"):
        MotionSequences.load(tmp_path / "other.npz")


def test_graph_model_predicts_held_out_motion_better_than_constant_velocity(plant, trained):
    errors = one_step_errors(trained[0], plant_episodes(plant, 10, seed=1))
    print(f"one-step RMS error per keypoint, held-out plant episodes: {errors}")
    assert errors["model"] < 0.5 * errors["constant_velocity"]


def test_checkpoint_reloads_the_same_model_and_bad_paths_raise(trained, tmp_path):
    model, path = trained
    loaded = KeypointGraphDynamics.load(path)
    assert loaded.config == model.config
    p, dp, q, q_dot = torch.randn(4, 6, 3), 1e-3 * torch.randn(4, 6, 3), torch.randn(4, 12), 0.03 * torch.rand(4, 12)
    with torch.no_grad():
        torch.testing.assert_close(loaded(p, dp, q, q_dot), model(p, dp, q, q_dot), rtol=0, atol=0)
    with pytest.raises(FileNotFoundError, match="train_gdoom"):
        KeypointGraphDynamics.load(tmp_path / "absent.pt")
    torch.save({"weights": 1}, tmp_path / "foreign.pt")
    with pytest.raises(ValueError, match="not a"):
        KeypointGraphDynamics.load(tmp_path / "foreign.pt")


def test_gdoom_builds_without_a_checkpoint_but_refuses_to_act(tmp_path):
    controller = control_plugins.make({"name": "gdoom", "checkpoint": None})
    with pytest.raises(ValueError, match="controller.checkpoint"):
        controller.reset({"stage": 0})
    controller = control_plugins.make({"name": "gdoom", "checkpoint": str(tmp_path / "absent.pt")})
    with pytest.raises(FileNotFoundError, match=r"absent\.pt.*tools/train_gdoom\.py .*--out .*absent\.pt"):
        controller.reset({"stage": 0})


def test_prepare_loads_the_model_at_the_door_and_names_a_bad_file(tmp_path):
    """``prepare()`` (called once before any trial) loads the model, so that a bad file stops the experiment
    there, named, instead of crashing each trial at its first reset."""
    good = tmp_path / "good.pt"
    KeypointGraphDynamics(GraphDynamicsConfig(num_keypoints=6, dt=DT, hidden=8, layers=1)).save(good)
    controller = control_plugins.make({"name": "gdoom", "checkpoint": str(good)})
    assert controller.model is None, "building reads nothing"
    controller.prepare()
    loaded = controller.model
    assert loaded is not None and loaded.config.num_keypoints == 6
    controller.prepare()
    controller.reset({"stage": 0})
    assert controller.model is loaded, "loaded once"

    (tmp_path / "garbage.pt").write_bytes(b"\x00not a torch file\xff" * 8)
    (tmp_path / "empty.pt").write_bytes(b"")
    torch.save({"format": "dom.learned_extractor.v1", "state_dict": {}}, tmp_path / "other_kind.pt")
    torch.save([torch.zeros(3)], tmp_path / "a_list.pt")
    data = good.read_bytes()
    (tmp_path / "truncated.pt").write_bytes(data[: len(data) // 2])
    for name, found in [("garbage.pt", "cannot read"), ("empty.pt", "empty file"), ("other_kind.pt", "format"),
                        ("a_list.pt", "a list"), ("truncated.pt", "cannot read")]:
        controller = control_plugins.make({"name": "gdoom", "checkpoint": str(tmp_path / name)})
        with pytest.raises(ValueError, match=rf"{name} is not a dom\.graph_dynamics\.v1 checkpoint: .*{found}"):
            controller.prepare()


@pytest.mark.parametrize("task", group_options("task"))
def test_each_task_defaults_to_its_own_trained_model(task):
    """``task=X controller=gdoom`` loads ``models/gdoom/X.pt`` (shipped with the repository), a model of the
    task's keypoints at its control period; ``controller.checkpoint`` still overrides it."""
    register_resolvers()
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(EXPERIMENT, overrides=[f"task={task}", "controller=gdoom"])
        other = compose(EXPERIMENT, overrides=[f"task={task}", "controller=gdoom", "controller.checkpoint=m.pt"])
    assert OmegaConf.to_container(cfg.controller, resolve=True)["checkpoint"] == f"models/gdoom/{task}.pt"
    assert other.controller.checkpoint == "m.pt"
    model = KeypointGraphDynamics.load(CONFIG_DIR.parent / cfg.controller.checkpoint)
    env_class = REGISTERED_ENVS[cfg.task.env_id].cls
    assert model.config.num_keypoints == env_class.task_spec.roi_size
    assert model.config.dt == pytest.approx(1 / SpongeTaskOptions().control_freq)


def test_mppi_nearly_reaches_the_exact_optimum_of_a_linear_one_step_model(plant):
    """Horizon 1, ``p_1 = p + dt J q_dot``: the cost is the box QP of ``gmlc``, solved exactly by BVLS. MPPI gets
    within 10 % of the achievable cost reduction, and inside the speed box."""
    jac = plant.jacobian(plant.start)
    p0 = plant.features(plant.start)
    for seed in range(3):
        p_star = plant.features(plant.start + np.random.default_rng(seed).uniform(-0.1, 0.1, 12))
        planner = MPPIPlanner(horizon=1, samples=256, iterations=30, control_cost=1e-4, seed=seed)
        jac_t, p0_t = torch.tensor(DT * jac, dtype=torch.float32), torch.tensor(p0, dtype=torch.float32)
        command = planner.plan(lambda u, j=jac_t, p=p0_t: p + torch.einsum("fj,shj->shf", j, u),
                               torch.tensor(p_star, dtype=torch.float32)).double().numpy()

        def cost(u, e=p0 - p_star):
            return np.sum((e + DT * jac @ u) ** 2) + 1e-4 * np.sum(u**2)

        optimum = box_damped_least_squares(DT * jac, p_star - p0, 1e-4, LIMIT)
        assert np.abs(command).max() <= LIMIT
        assert cost(command) - cost(optimum) < 0.1 * (cost(np.zeros(12)) - cost(optimum))


@pytest.mark.parametrize("seed", [0, 1])
def test_gdoom_drives_the_plant_toward_the_target_within_the_speed_limit(plant, trained, seed):
    controller = control_plugins.make({"name": "gdoom", "checkpoint": str(trained[1])})
    p_star = plant.features(plant.start + np.random.default_rng(seed).uniform(-0.1, 0.1, 12))
    run = rollout(controller, plant, plant.start, p_star, 120, DT)
    assert np.abs(run.q_dot).max() <= LIMIT
    start, end = np.linalg.norm(run.error[0]), np.linalg.norm(run.error[-1])
    print(f"seed {seed}: |e| {start:.4f} m -> {end:.4f} m after 12 s")
    assert end < 0.2 * start


def test_gdoom_starts_a_new_stage_from_an_empty_plan(plant, trained):
    """Multi-stage tasks reset the controller between stages, after it has planned (under inference mode)."""
    controller = GDOOMController(checkpoint=str(trained[1]))
    p_star = plant.features(plant.start + 0.05)
    for stage in (0, 1):
        controller.reset({"stage": stage})
        assert not controller.planner.mean.any()
        obs = control_plugins.ControlObservation(t=0.0, dt=DT, q=plant.start, p=plant.features(plant.start),
                                                 p_star=p_star, stage=stage)
        assert np.abs(controller.act(obs)).max() > 0


def test_gdoom_refuses_a_loop_that_does_not_match_its_model(plant, trained):
    controller = GDOOMController(checkpoint=str(trained[1]))
    controller.reset({"stage": 0})
    obs = control_plugins.ControlObservation(t=0.0, dt=0.05, q=plant.start, p=plant.features(plant.start),
                                             p_star=plant.features(plant.start))
    with pytest.raises(ValueError, match="dt"):
        controller.act(obs)


def test_gdooms_jacobian_estimate_is_its_model_differentiated_and_scores_against_the_plants(plant, trained):
    """The model's d p / d q: its next displacement's central differences in the command, over dt; trained on the
    analytic plant's random motions, it is near the plant's own Jacobian at the start."""
    from dom_experiments.loop.jacobian_score import score_jacobian

    controller = GDOOMController(checkpoint=str(trained[1]))
    controller.reset({"stage": 0})
    p = plant.features(plant.start)
    obs = control_plugins.ControlObservation(t=0.0, dt=DT, q=plant.start, p=p, p_star=p)
    estimate = controller.jacobian_estimate(obs)
    model, n, step = controller.model, len(p) // 3, 3e-3

    def displacement(q_dot):
        with torch.no_grad():
            return model(torch.as_tensor(p, dtype=torch.float32).view(1, n, 3), torch.zeros(1, n, 3),
                         torch.as_tensor(plant.start, dtype=torch.float32)[None],
                         torch.as_tensor(q_dot, dtype=torch.float32)[None]).numpy().reshape(-1)

    central = np.stack([(displacement(step * e) - displacement(-step * e)) / (2 * step * DT) for e in np.eye(12)], 1)
    assert np.linalg.norm(estimate - central) < 0.02 * np.linalg.norm(central)  # (a ReLU network: kinks)
    assert score_jacobian(estimate, plant.jacobian(plant.start)).relative_error < 0.5
