"""The soft-body benchmark measures the solver of the tree it is pointed at, in its own process."""

import numpy as np
import pytest

from dom_tasks.softbody.benchmark import grasp_targets, run_in_tree


def test_a_run_in_this_tree_measures_this_solver_on_the_bench_motion(tmp_path):
    result = run_in_tree(".", str(tmp_path / "slit.npz"), "slit", pitch=0.02, steps=3)
    assert result.source.endswith("dom_tasks") and result.converged.all()
    assert result.wall_s.shape == (3,) and np.all(result.wall_s > 0) and np.all(result.thread_s > 0)
    assert result.positions.shape == (3, 1, result.num_nodes, 3)
    moved = result.positions[-1, 0] - result.positions[0, 0]
    assert 0.002 < np.abs(moved).max() < 0.004  # m: the free grasp moved 2 x 1.5 mm between the first and last


def test_a_tree_without_dom_is_refused_not_measured_with_the_installed_dom(tmp_path):
    with pytest.raises(RuntimeError, match="imported dom_tasks from"):
        run_in_tree(str(tmp_path), str(tmp_path / "x.npz"), "slit", pitch=0.02, steps=1)


def test_the_bench_motion_moves_one_grasp_one_step_at_a_time():
    targets = grasp_targets(2, 4)
    assert targets.shape == (4, 2, 2, 7)
    np.testing.assert_allclose(np.linalg.norm(np.diff(targets[:, :, 1, :3], axis=0), axis=-1), 0.0015)
    np.testing.assert_array_equal(targets[:, :, 0], np.broadcast_to(targets[0, 0, 0], (4, 2, 7)))


def test_the_solver_table_measures_each_linear_solver_against_a_tight_equilibrium():
    from dom_tasks.softbody.benchmark_solvers import bench_preset

    rows, tight_states, targets = bench_preset("L", "cpu", 1, 2, ["scipy_reused_lu", "scipy_cg"])
    assert [r["linear_solver"] for r in rows] == ["scipy_reused_lu", "scipy_cg"] and len(tight_states) == 2
    for r in rows:
        assert r["all_converged"] and r["max_error_mm"] < 0.01 and r["median_ms"] > 0
    assert rows[1]["cg_iterations"] > 0 == rows[0]["cg_iterations"]


def test_the_solver_before_issue_34_is_measured_from_its_own_revision(tmp_path):
    from dom_tasks.softbody.benchmark import extract_revision

    tree = extract_revision("931a410", str(tmp_path / "baseline"))
    result = run_in_tree(tree, str(tmp_path / "old.npz"), "L", pitch=0.02, steps=2)
    assert result.source == str(tmp_path / "baseline" / "dom_tasks") and result.converged.all()
    with pytest.raises(RuntimeError, match="git archive nope failed"):
        extract_revision("nope", str(tmp_path / "none"))


def test_the_parts_of_a_solve_are_timed_and_the_warm_start_starts_nearer_than_the_last_response_alone():
    from dom_tasks.softbody.benchmark_parts import measure_parts

    parts = measure_parts("L", steps=8, repeats=2)
    assert {"energy", "gradient", "Hessian assembly", "scipy_reused_lu solve"} <= set(parts.times)
    assert all(ms > 0 for ms in parts.times.values())
    for motion in ("steady line", "turning"):  # second order on the line, the window's fit on the turn
        whole, last = (parts.first_residuals[f"{motion}, {label}"] for label in ("warm start", "last solve only"))
        assert whole.shape == last.shape == (8,)
        assert np.median(whole[4:]) < 0.5 * np.median(last[4:]), motion


def test_a_comparison_alternates_the_revisions_and_pools_their_repeats(tmp_path):
    from dom_tasks.softbody.benchmark import compare

    (comparison,) = compare(".", str(tmp_path), [("L", 0.02)], steps=2, repeats=2, progress=lambda _: None)
    assert comparison.baseline.wall_s.shape == comparison.current.wall_s.shape == (4,)
    assert comparison.current.positions.shape == (2, 1, comparison.num_nodes, 3)
    assert comparison.max_difference_mm == 0.0 and comparison.speedup > 0  # one tree against itself: the same solves
    assert sorted(path.name for path in tmp_path.iterdir()) == [
        f"{label}-L-0.02-{repeat}.npz" for label in ("baseline", "current") for repeat in (0, 1)]
