"""Studies: the grid, a tiny study end to end on a local Ray (2 workers) with a worker killed mid-study and a
resume, its table against the cells' own metrics, the same logs as the runner's, a changed grid refused."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import ray
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from dom_experiments import run_experiment
from dom_experiments.config import CONFIG_DIR, compose_experiment, register_resolvers
from dom_experiments.study import ExecutionOptions, StudySpec, check_same_study, run_study, table_rows, write_tables
from dom_experiments.study.aggregate import method_label
from dom_experiments.study.execution import THREAD_VARIABLES, open_study
from dom_experiments.study.grid import record_study
from dom_experiments.study.paper import METHOD_NAMES, TABLE3, paper_result

ROOT = Path(__file__).resolve().parents[1]
register_resolvers()


def study_spec(*overrides: str) -> StudySpec:
    """A study of configs/study/ as tools/study.py composes it."""
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("study", overrides=list(overrides))
    return StudySpec.from_mapping(OmegaConf.to_container(cfg.study, resolve=True))


def test_the_grid_is_the_product_of_the_axes_first_axis_slowest():
    spec = StudySpec(name="g", axes=(("task", ("slit_open", "square_grab")), ("controller", ("ppc", "gmlc")),
                                     ("perception.noise_mm", ("0", "2.8"))), seeds=3)
    cells = spec.cells()
    names = [c.name for c in cells[:3]]
    assert names == ["slit_open_ppc_perception.noise_mm-0", "slit_open_ppc_perception.noise_mm-2.8",
                     "slit_open_gmlc_perception.noise_mm-0"]
    assert len(cells) == 8 and cells[-1].overrides == ["task=square_grab", "controller=gmlc", "perception.noise_mm=2.8"]
    table3 = study_spec("study=table3_oracle")
    assert len(table3.cells()) == 9 and table3.seeds == 20
    cfg = table3.experiment(table3.cells()[-1])  # what tools/run.py composes for the same overrides
    expected = compose_experiment(["task=letter_shape", "controller=gdoom", "perception=oracle", "seed=0", "trials=20"])
    expected.pop("resume")
    assert cfg == expected
    assert cfg["task"]["name"] == "letter_shape" and cfg["controller"]["name"] == "gdoom" and cfg["trials"] == 20


@pytest.mark.parametrize(("change", "message"), [
    (dict(seeds=0), "study.seeds must be an integer >= 1"),
    (dict(overrides=("controller=ppc",)), "study.overrides sets \\['controller'\\]"),
    (dict(overrides=("trials=3",)), "what the study sets itself"),
    (dict(axes=(("controller", ("ppc", "ppc")),)), "repeats a value"),
    (dict(name="a b"), "study.name must be"),
])
def test_a_bad_study_is_refused_naming_the_key(change, message):
    good = dict(name="s", axes=(("controller", ("ppc",)),), seeds=2)
    with pytest.raises(ValueError, match=message):
        StudySpec(**{**good, **change})


def test_a_changed_grid_is_refused_naming_the_difference(tmp_path):
    spec = study_spec("study=tiny")
    record_study(spec, tmp_path)
    recorded = (tmp_path / "study.yaml").read_bytes()
    check_same_study(spec, tmp_path)
    with pytest.raises(ValueError, match=r"axes.controller: \['hold', 'pinv_p'\] -> \['hold'\]; seeds: 2 -> 3"):
        check_same_study(study_spec("study=tiny", "study.axes.controller=[hold]", "study.seeds=3"), tmp_path)
    with pytest.raises(FileNotFoundError, match="not a study directory"):
        check_same_study(spec, tmp_path / "nope")
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "study.py"), "study=tiny", "study.seeds=3",
                             f"resume={tmp_path}"], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode != 0 and "seeds: 2 -> 3" in result.stderr
    assert (tmp_path / "study.yaml").read_bytes() == recorded and sorted(p.name for p in tmp_path.iterdir()) == [
        "study.yaml"], "a refused resume writes nothing"


def test_a_cell_with_an_untrained_extractor_is_refused_before_the_study_writes_anything(tmp_path):
    spec = study_spec("study=tiny", "study.axes.perception=[keygrid]",
                      'study.overrides=["perception.weights=/nonexistent/extractor.pt"]')
    with pytest.raises(FileNotFoundError, match="no checkpoint at /nonexistent/extractor.pt"):
        open_study(spec, tmp_path / "study")
    assert not (tmp_path / "study").exists()


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_workers_that_cannot_start_stop_the_study_in_time_before_it_writes_anything(local_ray, tmp_path, caplog):
    """Workers asking for more CPUs than the cluster has never start (as on a cluster lacking this checkout):
    the study stops after study.worker_start_timeout_s with an error saying where, and leaves no directory."""
    options = ExecutionOptions(workers=1, threads_per_worker=3, worker_start_timeout_s=2)
    with pytest.raises(RuntimeError, match=r"1 study worker\(s\) did not start within "
                                           r"study.worker_start_timeout_s=2 s on this machine's Ray"):
        run_study(study_spec("study=tiny"), tmp_path / "study", options, progress=False)
    assert not (tmp_path / "study").exists()
    with pytest.raises(ValueError, match="worker_start_timeout_s must be a positive number"):
        ExecutionOptions(worker_start_timeout_s=0)


@pytest.fixture(scope="module")
def killed_and_resumed(local_ray, tmp_path_factory):
    """The tiny study (2 cells x 2 seeds) on 2 workers, the worker of its last trial killed as it starts; then
    resumed. Returns the spec, the study directory, both runs and the finished metrics' mtimes before the resume."""
    spec, study_dir = study_spec("study=tiny"), tmp_path_factory.mktemp("study")
    killed = []

    def kill_last(event):
        if event.kind == "started" and event.job.cell.name.endswith("pinv_p_oracle") and event.job.seed == 1:
            os.kill(event.worker_pid, signal.SIGKILL)
            killed.append(event.worker_pid)

    first = run_study(spec, study_dir, ExecutionOptions(workers=2), progress=False, on_event=kill_last)
    assert killed, "the last trial started"
    stamps = {p: p.stat().st_mtime_ns for p in study_dir.glob("*/trial_*/metrics.json")}
    second = run_study(spec, study_dir, ExecutionOptions(workers=2), progress=False)
    return spec, study_dir, first, second, stamps


def test_a_killed_worker_is_a_recorded_crash_the_others_go_on_and_a_resume_runs_the_rest(killed_and_resumed):
    spec, study_dir, first, second, stamps = killed_and_resumed
    assert (first.trials, first.ran, first.crashed, first.workers) == (4, 4, 1, 2)
    assert len(first.trial_wall_s) == 4 and all(t > 0 for t in first.trial_wall_s)
    assert len(stamps) == 3, "the other three trials finished"
    summary = first.summaries["slit_open_pinv_p_oracle"]
    assert summary["crashed"] == 1 and summary["trials"][1]["outcome"] == "crashed"
    assert (second.already_done, second.ran, second.crashed) == (3, 1, 0)
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps, "finished trials are kept, not rerun"
    trial = study_dir / "slit_open_pinv_p_oracle" / "trial_001_seed1"
    assert (trial / "metrics.json").exists() and not (trial / "error.txt").exists()
    for cell in spec.cells():  # each cell's directory is a run directory, as tools/run.py writes them
        run_dir = study_dir / cell.name
        assert {"experiment.yaml", "summary.json", "summary.md"} <= {p.name for p in run_dir.iterdir()}
        assert json.loads((run_dir / "summary.json").read_text())["crashed"] == 0
    (study_dir / spec.cells()[0].name / "summary.json").unlink()  # as if the driver had stopped before writing it
    third = run_study(spec, study_dir, ExecutionOptions(workers=2), progress=False)
    assert (third.ran, third.workers, list(third.summaries)) == (0, 0, [spec.cells()[0].name])
    assert (study_dir / spec.cells()[0].name / "summary.json").exists()


def test_the_table_is_the_cells_own_metrics(killed_and_resumed):
    spec, study_dir, *_ = killed_and_resumed
    rows, paths = write_tables(study_dir)
    assert [r.method for r in rows] == ["hold", "pinv_p"] and all(r.task == "slit_open" for r in rows)
    for row in rows:
        metrics = [json.loads(p.read_text()) for p in sorted((study_dir / row.cell).glob("trial_*/metrics.json"))]
        assert (row.ran, row.crashed, row.pending) == (2, 0, 0)
        for stat, key in ((row.error_cm, "steady_state_error_cm"), (row.true_error_cm, "true_steady_state_error_cm")):
            values = [m[key] for m in metrics]
            assert (stat.mean, stat.std, stat.n) == pytest.approx((np.mean(values), np.std(values), 2))
        assert row.successes == sum(m["success"] for m in metrics)
        assert row.perceived_successes == sum(m["perceived_success"] for m in metrics)
        low, high = row.success_interval  # Wilson: inside [0, 1], about the rate, never empty
        assert 0 <= low < row.successes / row.ran + 1e-12 and row.successes / row.ran - 1e-12 < high <= 1 and low < high
        summary = json.loads((study_dir / row.cell / "summary.json").read_text())["summary"]
        assert row.error_cm.mean == summary["steady_state_error_cm"]["mean"]
    table = paths[0].read_text()
    assert "| A (slit_open) | pinv_p |" in table and "paper: error (cm)" in table
    assert paths[1].read_text().splitlines()[0].startswith("cell,task,method")
    assert json.loads(paths[2].read_text())["rows"][0]["cell"] == "slit_open_hold_oracle"
    assert paths[3].stat().st_size > 10_000
    again = table_rows(spec, study_dir)  # NaN (no convergence) != NaN: compare the rows' text
    assert repr(again) == repr(rows), "aggregating again gives the same"


def assert_same_logs(study_trials: Path, run_trials: Path, seeds: int, atol: float = 0.0) -> None:
    """Every column of every trial's log.npz alike: equal, or within ``atol`` for the float columns."""
    for seed in range(seeds):
        name = f"trial_{seed:03d}_seed{seed}"
        ours, theirs = np.load(study_trials / name / "log.npz"), np.load(run_trials / name / "log.npz")
        assert sorted(ours.files) == sorted(theirs.files)
        for key in ours.files:
            if atol and ours[key].dtype.kind == "f":
                np.testing.assert_allclose(ours[key], theirs[key], rtol=0, atol=atol, err_msg=f"{name}: {key}")
            else:
                np.testing.assert_array_equal(ours[key], theirs[key], err_msg=f"{name}: {key}")


def test_the_study_trial_gives_the_logs_of_the_runner_for_the_same_seed(killed_and_resumed, tmp_path):
    """The study's trials (on workers that ran other cells' trials before) against the runner's
    (``run_experiment``, what tools/run.py calls) for the same overrides, one trial after another in one env. This
    process runs BLAS on more threads than the study's workers (1), which changes the last bits of the controller's
    linear algebra (1e-14 rad/s): the slow test below runs tools/run.py with the workers' threads, bit for bit."""
    spec, study_dir, *_ = killed_and_resumed
    cell = spec.cells()[1]  # pinv_p: calibrates, so the env's random motions count too
    cfg = compose_experiment([*spec.overrides, *cell.overrides, "seed=0", f"trials={spec.seeds}"])
    cfg.pop("resume")
    run_experiment(cfg, tmp_path, progress=False)
    assert (tmp_path / "experiment.yaml").read_text() == (study_dir / cell.name / "experiment.yaml").read_text()
    assert_same_logs(study_dir / cell.name, tmp_path, spec.seeds, atol=1e-9)


@pytest.mark.slow
def test_tools_run_with_the_workers_threads_gives_the_study_logs_bit_for_bit(killed_and_resumed, tmp_path):
    spec, study_dir, *_ = killed_and_resumed
    cell = spec.cells()[1]
    threads = {name: "1" for name in THREAD_VARIABLES}
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "run.py"), *spec.overrides, *cell.overrides,
                             "seed=0", f"trials={spec.seeds}", f"hydra.run.dir={tmp_path}"],
                            capture_output=True, text=True, cwd=ROOT, env={**os.environ, **threads})
    assert result.returncode == 0, result.stderr[-2000:]
    assert_same_logs(study_dir / cell.name, tmp_path, spec.seeds)


def test_a_preset_row_is_named_by_the_preset_and_compared_with_its_controllers_paper_row(tmp_path):
    """A study over presets labels each row by the preset chosen, and matches the paper's row by the controller
    plugin the cell runs (the keygrid preset is PPC with other constants: the paper's PPC row); a controller the
    paper does not have gets none."""
    spec = StudySpec(name="p", axes=(("experiment", ("keygrid", "keygrid_gmlc")), ("task", ("square_grab",))), seeds=1)
    record_study(spec, tmp_path)
    keygrid, gmlc = table_rows(spec, tmp_path)
    assert (keygrid.method, keygrid.controller, keygrid.pending) == ("keygrid", "ppc", 1)
    assert keygrid.paper == TABLE3[("square_grab", "ppc")] and gmlc.paper == TABLE3[("square_grab", "gmlc")]
    assert method_label(keygrid) == "keygrid (PPC (ours))" and method_label(gmlc) == "keygrid_gmlc (GMLC)"
    assert paper_result("slit_open", "rl") is None and METHOD_NAMES["ppc"] == "PPC (ours)"




def test_joining_a_cluster_is_said_before_it_happens_and_its_nodes_right_after(monkeypatch, caplog):
    """study.ray_address=host:port logs the address before ray.init joins it, then the nodes it found (before any
    worker starts); the local default says nothing of a cluster."""
    from dom_experiments.study import execution

    calls = []
    monkeypatch.setattr(ray, "init", lambda **kwargs: calls.append(("init", kwargs, caplog.text)))
    monkeypatch.setattr(ray, "nodes", lambda: [{"Alive": True, "NodeManagerAddress": "10.0.0.7",
                                                 "Resources": {"CPU": 16.0}}, {"Alive": False}])
    with caplog.at_level("WARNING", logger="dom_experiments.study.execution"):
        execution._init_ray(ExecutionOptions(ray_address="10.0.0.7:6379"))
    (_, kwargs, said_before), = calls
    assert kwargs["address"] == "10.0.0.7:6379"
    assert "joining the Ray cluster at 10.0.0.7:6379" in said_before and "joined" not in said_before
    assert "joined: 1 node(s): 10.0.0.7 (16 CPU)" in caplog.text
    caplog.clear()
    execution._init_ray(ExecutionOptions(workers=2))
    assert calls[-1][1]["num_cpus"] == 2 and "cluster" not in caplog.text


def test_the_success_interval_is_wilsons():
    from dom_experiments.study.aggregate import success_interval

    assert success_interval(4, 5) == pytest.approx((0.3755, 0.9638), abs=1e-4)  # the textbook values
    low, high = success_interval(20, 20)
    assert high == 1.0 and low == pytest.approx(0.8389, abs=1e-4)  # 20/20 is not certainty
    assert all(np.isnan(success_interval(0, 0)))


def test_rows_of_a_task_are_paired_by_seed_with_mcnemar_and_wilcoxon(tmp_path):
    """Two methods on the same five seeds: the discordant successes and the error differences decide."""
    from dom_experiments.loop.runner import trial_dir
    from dom_experiments.study.aggregate import TableRow
    from dom_experiments.study.paired import paired_comparisons

    spec = StudySpec(name="pairs", axes=(("controller", ("ppc", "gmlc")),), seeds=5, seed=0,
                     overrides=("task=slit_open",))
    outcomes = {"ppc": ([True] * 5, [0.1, 0.2, 0.1, 0.3, 0.2]), "gmlc": ([True, False, False, False, True],
                                                                      [0.5, 1.2, 1.1, 1.5, 0.6])}
    rows = []
    for cell in spec.cells():
        successes, errors = outcomes[cell.label("controller")]
        for index in range(spec.seeds):
            trial = trial_dir(tmp_path / cell.name, index, spec.seed + index)
            trial.mkdir(parents=True)
            (trial / "metrics.json").write_text(json.dumps({
                "seed": index, "outcome": "success" if successes[index] else "no_success", "fem_failures": 0,
                "success": successes[index], "perceived_success": successes[index], "steps": 10,
                "steady_state_error_cm": errors[index], "true_steady_state_error_cm": errors[index],
                "convergence_time_s": 1.0, "bound_violations": 0}))
        rows.append(TableRow(cell=cell.name, task="slit_open", method=cell.label("controller"),
                             controller=cell.label("controller"), trials=5, ran=5, pending=0, crashed=0, fem_failed=0,
                             error_cm=None, true_error_cm=None, convergence_s=None, successes=sum(successes),
                             perceived_successes=sum(successes), success_interval=(0.0, 1.0), violations=None,
                             calibration_jacobian_error=None, jacobian_error=None, paper=None))
    (pair,) = paired_comparisons(spec, tmp_path, rows)
    assert (pair.seeds, pair.only_first, pair.only_second) == (5, 3, 0)
    assert pair.success_p == pytest.approx(0.25)  # 3 discordant seeds all one way: 2 / 2**3
    assert pair.error_difference_cm == pytest.approx(-1.0) and pair.error_p == pytest.approx(0.0625)  # 5 of one sign
