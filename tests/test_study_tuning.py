"""The tuning protocol (issue 37): every method's configurations as cells of one study, the declared rule's choice
per task and method (tuning.json, tuning.md), and an evaluation study running that choice. Fast: fake cells'
metrics, no Ray, no trials."""

import json
import math
from pathlib import Path

import pytest
import yaml

from dom_experiments.config import compose_experiment
from dom_experiments.study import StudySpec, check_same_study, read_study, write_tables
from dom_experiments.study.grid import record_study
from dom_experiments.study.tuned import TUNING_FILE, TunedChoices
from dom_experiments.study.tuning import Candidate, Evaluated, TuneSpec, choose
from tests.test_study import study_spec

GAINS = (("controller=pinv_p",), ("controller=pinv_p", "controller.gain=1.0"), ("controller=pinv_p",
                                                                                  "controller.gain=4.0"))
GMLC = (("controller=gmlc",), ("controller=gmlc", "controller.gain=0.5"), ("controller=gmlc", "controller.gain=2.0"))
TUNE = TuneSpec(configurations=3, methods=(("pinv_p", GAINS), ("gmlc", GMLC)))
OUTCOMES = {  # cell -> successes and true errors (cm) of seeds 0-2; None: the trial crashed
    "slit_open_pinv_p-c0": ([True, True, False], [0.5, 0.6, 2.0]),
    "slit_open_pinv_p-c1": ([True, True, True], [0.9, 0.9, 0.9]),  # the most successes: chosen
    "slit_open_pinv_p-c2": ([True, True, False], [0.1, 0.1, 0.1]),  # the lowest error, one success fewer
    "slit_open_gmlc-c0": ([True, False, False], [1.0, 1.0, 1.0]),
    "slit_open_gmlc-c1": ([True, True, False], [0.8, 0.8, 0.8]),  # as many successes as c2, less error: chosen
    "slit_open_gmlc-c2": ([True, True, False], [1.2, 1.2, 1.2]),
    "square_grab_pinv_p-c0": ([True] * 3, [0.5] * 3),  # all three alike: the first listed
    "square_grab_pinv_p-c1": ([True] * 3, [0.5] * 3),
    "square_grab_pinv_p-c2": ([True] * 3, [0.5] * 3),
    "square_grab_gmlc-c0": None,  # every trial crashed: no error, ranks last
    "square_grab_gmlc-c1": ([False] * 3, [3.0] * 3),
    "square_grab_gmlc-c2": ([False] * 3, [2.0] * 3),  # chosen
}


def tuning_spec(**change) -> StudySpec:
    return StudySpec(**{**dict(name="tune", axes=(("task", ("slit_open", "square_grab")),), seeds=3, seed=0,
                               tune=TUNE), **change})


def write_fake_cells(spec: StudySpec, study_dir: Path, outcomes: dict) -> None:
    """The study's grid and, per cell, an experiment record and each trial's metrics.json (or error.txt)."""
    from dom_experiments.loop.runner import trial_dir

    record_study(spec, study_dir)
    for cell in spec.cells():
        (study_dir / cell.name).mkdir()
        controller = cell.method_overrides[0].partition("=")[2]
        (study_dir / cell.name / "experiment.yaml").write_text(yaml.safe_dump({"controller": {"name": controller}}))
        for index in range(spec.seeds):
            trial = trial_dir(study_dir / cell.name, index, spec.seed + index)
            trial.mkdir()
            if outcomes[cell.name] is None:
                (trial / "error.txt").write_text("boom\n")
                continue
            success, error = (values[index] for values in outcomes[cell.name])
            (trial / "metrics.json").write_text(json.dumps({
                "seed": index, "outcome": "success" if success else "no_success", "fem_failures": 0,
                "success": success, "perceived_success": success, "steps": 10, "steady_state_error_cm": error,
                "true_steady_state_error_cm": error, "convergence_time_s": 1.0, "bound_violations": 0}))


@pytest.fixture(scope="module")
def tuned_dir(tmp_path_factory):
    """A finished fake tuning study (2 tasks x 2 methods x 3 configurations x 3 seeds), its tables written."""
    study_dir = tmp_path_factory.mktemp("tuning")
    write_fake_cells(tuning_spec(), study_dir, OUTCOMES)
    write_tables(study_dir)
    return study_dir


def test_a_tuning_study_runs_each_configuration_of_each_method_as_a_cell_per_task():
    spec = tuning_spec()
    cells = spec.cells()
    assert [c.name for c in cells[:4]] == ["slit_open_pinv_p-c0", "slit_open_pinv_p-c1", "slit_open_pinv_p-c2",
                                           "slit_open_gmlc-c0"]
    assert len(cells) == 2 * 2 * 3 and cells[-1].name == "square_grab_gmlc-c2"
    assert cells[1].overrides == ["task=slit_open", "controller=pinv_p", "controller.gain=1.0"]
    assert spec.experiment(cells[-1])["controller"]["gain"] == 2.0
    assert TUNE.candidates()[4] == Candidate(method="gmlc", index=1, overrides=GMLC[1])
    assert StudySpec.from_mapping(spec.record()) == spec, "study.yaml holds the search space"


def test_the_keygrid_tuning_config_composes_every_cell_with_the_defaults_first_and_the_preset_among_ppcs():
    spec = study_spec("study=tune_keygrid")
    assert (spec.tune.configurations, spec.tune.rule, spec.seeds, spec.seed) == (6, "success_then_error", 5, 0)
    assert [name for name, _ in spec.tune.methods] == ["ppc", "gmlc", "gdoom"]
    cells = spec.cells()
    assert len(cells) == 3 * 3 * 6 and "slit_open_ppc-c3" in [c.name for c in cells]
    experiments = {cell.name: spec.experiment(cell) for cell in cells}  # every cell composes
    assert all(cfg["preset"] == "keygrid_paper_ppc" and cfg["trials"] == 5 for cfg in experiments.values())
    for method, preset in (("ppc", "keygrid_paper_ppc"), ("gmlc", "keygrid_gmlc"), ("gdoom", "keygrid_gdoom")):
        defaults = compose_experiment([f"experiment={preset}", "task=letter_shape"])["controller"]
        assert experiments[f"letter_shape_{method}-c0"]["controller"] == defaults, f"{method}: c0 is the defaults"
        assert len({json.dumps(experiments[f"letter_shape_{method}-c{i}"]["controller"], sort_keys=True)
                    for i in range(6)}) == 6, f"{method}: six different controllers"
    keygrid = compose_experiment(["experiment=keygrid", "task=slit_open"])["controller"]
    assert any(experiments[f"slit_open_ppc-c{i}"]["controller"] == keygrid for i in range(6))


@pytest.mark.parametrize(("change", "message"), [
    (dict(configurations=4), r"study.tune.methods.pinv_p declares 3 configurations, not "
                             r"study.tune.configurations=4: every method gets the same budget"),
    (dict(methods=(("pinv_p", GAINS), ("gmlc", GMLC[:2]))), r"study.tune.methods.gmlc declares 2 configurations"),
    (dict(methods=(("pinv_p", (GAINS[0], GAINS[1], GAINS[0])),)), r"pinv_p\[2\] repeats configuration 0"),
    (dict(methods=(("pinv_p", (GAINS[0], (), GAINS[2])),)), r"pinv_p\[1\] must be a non-empty list of key=value"),
    (dict(rule="fastest"), r"study.tune.rule must be one of \['success_then_error'\]"),
    (dict(methods=()), "study.tune.methods is empty"),
])
def test_a_bad_search_space_is_refused_naming_the_method(change, message):
    with pytest.raises(ValueError, match=message):
        TuneSpec(**{**dict(configurations=3, methods=(("pinv_p", GAINS), ("gmlc", GMLC))), **change})


def test_unequal_budgets_are_refused_from_the_config_too():
    with pytest.raises(ValueError, match="study.tune.methods.gdoom declares 5 configurations"):
        five = [["controller=gdoom", f"controller.noise={noise}"] for noise in (0.01, 0.02, 0.03, 0.04, 0.05)]
        study_spec("study=tune_keygrid", f"study.tune.methods.gdoom={json.dumps(five)}")


@pytest.mark.parametrize(("change", "message"), [
    (dict(axes=(("task", ("slit_open",)), ("filter", ("none", "kalman")))), "task alone"),
    (dict(overrides=("controller.gain=3.0",)), r"study.tune.methods must be overrides of keys .*\['controller.gain'\]"),
    (dict(axes=(("task", ("slit_open",)), ("method", ("pinv_p",)))), "study.axes.method must be given with "
                                                                       "study.tuned"),
])
def test_a_tuning_study_is_refused_where_its_cells_would_not_compare_configurations(change, message):
    with pytest.raises(ValueError, match=message):
        tuning_spec(**change)


def evaluated(successes: int, error: float, index: int = 0) -> Evaluated:
    return Evaluated(candidate=Candidate("m", index, (f"x={index}",)), cell=f"c{index}", trials=5, ran=5,
                     pending=0, crashed=0, successes=successes, true_error_cm=error)


@pytest.mark.parametrize(("results", "chosen"), [
    ([(3, 0.1), (4, 0.9), (4, 0.5)], 2),  # the most successes, then the lower error
    ([(4, 0.1), (3, 0.01)], 0),  # success first: a lower error does not make up for a failure
    ([(2, 0.5), (2, 0.5), (2, 0.5)], 0),  # ties: the first listed
    ([(0, math.nan), (0, 3.0)], 1),  # nothing finished: last
])
def test_the_rule_ranks_success_then_true_error_ties_to_the_first(results, chosen):
    assert choose([evaluated(k, e, i) for i, (k, e) in enumerate(results)], "success_then_error") == chosen


def test_the_choice_per_task_and_method_is_written_beside_the_table(tuned_dir):
    record = json.loads((tuned_dir / TUNING_FILE).read_text())
    assert record["rule"] == "success_then_error" and record["configurations"] == 3
    assert record["study"] == tuning_spec().record()
    chosen = {(r["task"], r["method"]): (r["chosen"], r["overrides"]) for r in record["records"]}
    assert chosen == {("slit_open", "pinv_p"): (1, list(GAINS[1])), ("slit_open", "gmlc"): (1, list(GMLC[1])),
                      ("square_grab", "pinv_p"): (0, list(GAINS[0])), ("square_grab", "gmlc"): (2, list(GMLC[2]))}
    slit_pinv = record["records"][0]
    assert (slit_pinv["task"], slit_pinv["method"], slit_pinv["pending"]) == ("slit_open", "pinv_p", 0)
    assert [(c["index"], c["cell"], c["successes"], c["trials"]) for c in slit_pinv["configurations"]] == [
        (0, "slit_open_pinv_p-c0", 2, 3), (1, "slit_open_pinv_p-c1", 3, 3), (2, "slit_open_pinv_p-c2", 2, 3)]
    assert slit_pinv["configurations"][0]["true_error_cm"] == pytest.approx(3.1 / 3)
    crashed = record["records"][3]["configurations"][0]
    assert (crashed["crashed"], crashed["ran"], crashed["successes"], crashed["true_error_cm"]) == (3, 0, 0, None)
    table = (tuned_dir / "tuning.md").read_text()
    assert "## A (slit_open)" in table and "## B (square_grab)" in table
    assert "| pinv_p | pinv_p-c1 | `controller=pinv_p controller.gain=1.0` | 3/3 | 0.90 | 0 | 0 | **chosen** |" in table
    assert "| gmlc | gmlc-c0 | `controller=gmlc` | 0/3 | - | 3 | 0 |  |" in table
    assert table.count("**chosen**") == 4
    assert "Paired by seed" not in (tuned_dir / "table.md").read_text(), "configurations are not paired"
    assert "| A (slit_open) | pinv_p-c1 (pinv_p) |" in (tuned_dir / "table.md").read_text()


def evaluation(tuned, **change) -> StudySpec:
    return StudySpec(**{**dict(name="eval", axes=(("task", ("slit_open", "square_grab")),
                                                  ("method", ("pinv_p", "gmlc"))), seeds=2, seed=10, tuned=tuned),
                        **change})


def test_an_evaluation_study_runs_each_methods_choice_for_each_task(tuned_dir, tmp_path):
    spec = evaluation(TunedChoices.read(tuned_dir))
    assert {c.name: c.overrides for c in spec.cells()} == {
        "slit_open_pinv_p": ["task=slit_open", "controller=pinv_p", "controller.gain=1.0"],
        "slit_open_gmlc": ["task=slit_open", "controller=gmlc", "controller.gain=0.5"],
        "square_grab_pinv_p": ["task=square_grab", "controller=pinv_p"],
        "square_grab_gmlc": ["task=square_grab", "controller=gmlc", "controller.gain=2.0"]}
    assert spec.experiment(spec.cells()[0])["controller"]["gain"] == 1.0
    configured = study_spec("study=table3_keygrid_tuned", f"study.tuned={tuned_dir}",
                            "study.axes.method=[pinv_p,gmlc]", "study.axes.task=[slit_open,square_grab]")
    assert [c.overrides[1:] for c in configured.cells()] == [c.overrides[1:] for c in spec.cells()]
    record_study(spec, tmp_path)  # the choices are the evaluation's own record: its resume runs the same
    assert read_study(tmp_path) == spec and yaml.safe_load((tmp_path / "study.yaml").read_text())["tuned"][
        "source"] == str(tuned_dir)
    changed = json.loads((tuned_dir / TUNING_FILE).read_text())
    changed["records"][0]["overrides"] = ["controller=pinv_p", "controller.gain=9.0"]
    moved = tmp_path / "changed"
    moved.mkdir()
    (moved / TUNING_FILE).write_text(json.dumps(changed))
    with pytest.raises(ValueError, match="differing keys: tuned.choices"):
        check_same_study(evaluation(TunedChoices.read(moved)), tmp_path)


def test_a_record_lacking_a_task_or_method_or_unfinished_is_refused_by_name(tuned_dir, tmp_path):
    choices = TunedChoices.read(tuned_dir)
    with pytest.raises(ValueError, match=r"has no choice for task 'slit_open' and method 'ppc'; it holds "
                                         r"\(task, method\): \[\('slit_open', 'gmlc'\)"):
        study_spec("study=table3_keygrid_tuned", f"study.tuned={tuned_dir}")
    with pytest.raises(ValueError, match="study.axes.method must be given with study.tuned=<tuning study dir>"):
        study_spec("study=table3_keygrid_tuned")
    with pytest.raises(ValueError, match="has no choice for task 'letter_shape' and method 'gmlc'"):
        evaluation(choices, axes=(("task", ("letter_shape",)), ("method", ("gmlc",))))
    with pytest.raises(ValueError, match=r"seeds the tuning did not use \(it ran 0-2"):
        evaluation(choices, seed=2)
    with pytest.raises(ValueError, match="study.axes.method must be given with study.tuned"):
        evaluation(None)
    with pytest.raises(FileNotFoundError, match=f"study.tuned={tmp_path}: no tuning.json there"):
        TunedChoices.read(tmp_path)
    (tmp_path / TUNING_FILE).write_text(json.dumps({"records": []}))
    with pytest.raises(ValueError, match="is not a tuning record"):
        TunedChoices.read(tmp_path)
    unfinished = tmp_path / "unfinished"
    spec = tuning_spec()
    write_fake_cells(spec, unfinished, OUTCOMES)
    for trial in (unfinished / "square_grab_gmlc-c2").glob("trial_*"):
        (trial / "metrics.json").unlink()
    write_tables(unfinished)
    assert "Trials are pending" in (unfinished / "tuning.md").read_text()
    with pytest.raises(ValueError, match="the choice for task 'square_grab' and method 'gmlc' was made with 3 "
                                         "trials pending"):
        evaluation(TunedChoices.read(unfinished))
