"""The ROI error split at the target surface: exact closest points against brute force and analytic planes,
the env's split against the info it scores with, and a trial's replay against its log."""

import gymnasium as gym
import numpy as np
import pytest
import torch
import trimesh
import yaml
from trimesh.triangles import closest_point

import dom_tasks.envs  # noqa: F401
from dom_experiments.analysis.surface_replay import replay_run, replay_surface_split
from dom_experiments.config import compose_experiment
from dom_experiments.storage.files import write_json
from dom_tasks.tasks.scripted import joint_line_action
from dom_tasks.tasks.surface_error import TriangleSurface, surface_split

RNG = np.random.default_rng(0)


def brute_force_distance(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Each point's distance to the nearest of all triangles."""
    triangles = vertices[faces]
    on = np.stack([closest_point(triangles, np.repeat(p[None], len(faces), axis=0)) for p in points])
    return np.linalg.norm(on - points[:, None], axis=2).min(axis=1)


def plane_grid(size: float = 0.2, cells: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """The square ``[0, size]^2`` of the plane z = 0, triangulated on a ``cells x cells`` grid."""
    ticks = np.linspace(0.0, size, cells + 1)
    x, y = np.meshgrid(ticks, ticks, indexing="ij")
    vertices = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    index = np.arange(x.size).reshape(cells + 1, cells + 1)
    a, b, c, d = index[:-1, :-1].ravel(), index[1:, :-1].ravel(), index[:-1, 1:].ravel(), index[1:, 1:].ravel()
    return vertices, np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])


def test_closest_points_are_exact_against_every_triangle():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    points = RNG.normal(0.0, 0.04, (200, 3))
    surface = TriangleSurface(sphere.vertices, sphere.faces)
    found = np.linalg.norm(surface.closest(points) - points, axis=1)
    np.testing.assert_allclose(found, brute_force_distance(sphere.vertices, sphere.faces, points), atol=1e-12)


def test_a_slide_along_a_plane_is_along_and_a_lift_off_it_is_normal():
    surface = TriangleSurface(*plane_grid())
    targets = RNG.uniform(0.03, 0.17, (6, 3)) * [1, 1, 0]
    slide = RNG.uniform(-0.02, 0.02, (6, 3)) * [1, 1, 0]
    lift = RNG.uniform(-0.02, 0.02, 6)
    slid = surface_split(targets + slide, targets, surface)
    np.testing.assert_allclose(slid.normal, 0.0, atol=1e-12)
    np.testing.assert_allclose(slid.along, np.linalg.norm(slide, axis=1), atol=1e-12)
    lifted = surface_split(targets + lift[:, None] * [0, 0, 1], targets, surface)
    np.testing.assert_allclose(lifted.normal, np.abs(lift), atol=1e-12)
    np.testing.assert_allclose(lifted.along, 0.0, atol=1e-12)
    normal, along, total = slid.norms()
    assert total == pytest.approx(np.linalg.norm(slide)) and along == pytest.approx(total) and normal < 1e-12
    # beyond the square's edge the nearest surface point is on the edge
    beyond = surface_split(np.array([[0.25, 0.1, 0.01]]), np.array([[0.2, 0.1, 0.0]]), surface)
    assert beyond.normal[0] == pytest.approx(np.hypot(0.05, 0.01)) and beyond.along[0] == pytest.approx(0.0)


def test_bad_meshes_and_mismatched_points_are_refused():
    vertices, faces = plane_grid()
    with pytest.raises(ValueError, match="faces index"):
        TriangleSurface(vertices, faces + len(vertices))
    with pytest.raises(ValueError, match="need vertices"):
        TriangleSurface(vertices[:, :2], faces)
    with pytest.raises(ValueError, match="differ"):
        surface_split(np.zeros((3, 3)), np.zeros((2, 3)), TriangleSurface(vertices, faces))


@pytest.fixture(scope="module")
def env():
    env = gym.make("DOM-SlitOpen-v1", obs_mode="state", stage_switch="perceived", sim_backend="physx_cpu")
    yield env
    env.close()


def test_the_env_splits_the_error_it_scores_at_its_target_surface(env):
    """The split's total is the env's ROI error norm, and its normal part is the brute-force distance of the ROI
    material points to the target's surface mesh."""
    task = env.unwrapped
    _, info = env.reset(seed=3)
    split = task.surface_split()
    assert split.norms()[2] == pytest.approx(float(info["error_norm"][0]), rel=1e-5)
    target = task.targets[task.stage]
    surface = target["positions"][task.mesh.surface_node_ids].astype(np.float64)
    roi_points = task.material_points()[task.roi].astype(np.float64)
    reference = brute_force_distance(surface, task.mesh.surface_faces_local(), roi_points)
    np.testing.assert_allclose(split.normal, reference, atol=1e-9)
    assert (split.along <= split.normal + split.total + 1e-9).all()


def test_a_replayed_log_reproduces_its_error_and_a_foreign_one_is_refused(env):
    task = env.unwrapped
    _, info = env.reset(seed=3)
    log = {key: [] for key in ("t", "q", "q_dot", "stage", "true_error_norm")}
    for step in range(5):
        command = joint_line_action(task)
        row = {"t": step * task.control_timestep, "q": info["q"][0].numpy().astype(np.float64), "q_dot": command,
               "stage": task.stage, "true_error_norm": float(info["error_norm"][0])}
        for key, value in row.items():
            log[key].append(value)
        _, _, _, _, info = env.step(torch.as_tensor(command[None], dtype=torch.float32))
    log = {key: np.array(value) for key, value in log.items()}
    series = replay_surface_split(env, log, seed=3)
    np.testing.assert_allclose(series.total, log["true_error_norm"], atol=1e-6)
    assert (series.normal <= series.total + series.along + 1e-9).all() and series.t.shape == (5,)
    assert series.total[-1] < series.total[0]  # the joint line toward the target lowers the error
    with pytest.raises(ValueError, match="differs from the logged"):
        replay_surface_split(env, {**log, "true_error_norm": log["true_error_norm"] + 0.01}, seed=3)


def test_a_run_lists_its_failed_and_crashed_trials_instead_of_replaying_them(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "experiment.yaml").write_text(yaml.safe_dump({"task": compose_experiment(["task=slit_open"])["task"]}))
    for seed, metrics in ((1, {"outcome": "failed", "failure": "FEM failure at t = 3.0 s: not converged"}),
                          (2, {"outcome": "crashed", "crashed": True})):
        (run / f"trial_00{seed}_seed{seed}").mkdir()
        write_json(run / f"trial_00{seed}_seed{seed}" / "metrics.json", {"seed": seed, "success": False, **metrics})
    failed, crashed = replay_run(run, progress=False)
    assert failed.series is None and failed.not_replayed == "failed: FEM failure at t = 3.0 s: not converged"
    assert crashed.series is None and crashed.not_replayed == "crashed: no log"
    assert failed.summary() == {"seed": 1, "success": False, "not_replayed": failed.not_replayed}
    with pytest.raises(FileNotFoundError, match="not a run directory"):
        replay_run(tmp_path, progress=False)
