"""Nothing of the user's destroyed, nothing half-written, nothing silent (docs/guarantees.md, Nothing lost or silent).

The output-directory guard (:mod:`dom_experiments.storage.run_directory`) claims a tool's directory before Hydra writes
into it: a folder of the user's is refused and left as it was, a directory in use is refused naming its holder,
and a refused launch leaves the file system as it found it. Files are written atomically under unique temporary
names; readers of run files name the file and what is wrong; a resume runs again a trial whose files do not load,
keeping them aside.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from dom_experiments.config import CONFIG_DIR, register_resolvers
from dom_experiments.loop.metrics import LOG_COLUMNS
from dom_experiments.loop.runner import MAX_TRIALS, finished_trial, open_run, rescore, run_experiment, trial_count
from dom_experiments.storage.files import read_json, write_json, write_npz
from dom_experiments.storage.run_directory import HOLDER, LOCK, LaunchRefused, OutputDirectoryGuard, launch
from dom_experiments.study import StudySpec, write_tables
from dom_experiments.study.grid import record_study
from dom_tasks.common.atomic_files import FILE_MODE

ROOT = Path(__file__).resolve().parents[1]
TOOLS = {  # each tool that writes a directory, with an override it refuses at the door
    "run.py": "seed=-1",
    "study.py": "study=tiny",
    "collect.py": "num_points=0",
    "train_perception.py": "dataset=/nonexistent.npz",
    "train_rl.py": "n_envs=0",
}


def tree_digest(directory: Path) -> dict[str, str]:
    """Every file and folder under ``directory`` (hidden ones included), files with the SHA-256 of their bytes."""
    return {str(p.relative_to(directory)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
            for p in sorted(directory.rglob("*"))}


def user_files(directory: Path) -> Path:
    """A folder of the user's: notes, a nested folder, a hidden file, and files with names dom writes."""
    (directory / "sub").mkdir(parents=True)
    (directory / "notes.txt").write_text("my notes\n")
    (directory / "sub" / "data.csv").write_text("1,2,3\n")
    (directory / ".hidden").write_text("x")
    (directory / "summary.md").write_text("my summary, not dom's\n")
    (directory / "log.csv").write_text("mine\n")
    return directory


@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_a_tool_pointed_at_a_folder_of_user_files_refuses_and_leaves_it_intact(tool, tmp_path):
    folder = user_files(tmp_path / "mine")
    before = tree_digest(folder)
    done = subprocess.run([sys.executable, str(ROOT / "tools" / tool), f"hydra.run.dir={folder}", TOOLS[tool]],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode != 0
    assert f"tools/{tool}: {folder} is not empty" in done.stderr and "notes.txt" in done.stderr
    assert tree_digest(folder) == before


# --- the guard in this process: the same callback Hydra calls, on the same composed config ----------------------


def hydra_config(config_name: str, *overrides: str):
    """The config Hydra hands its callbacks for ``config_name`` (``experiment`` is tools/run.py's) and overrides."""
    register_resolvers()
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3", job_name="run"):
        return compose(config_name, overrides=list(overrides), return_hydra_config=True)


def run_guard() -> OutputDirectoryGuard:
    return OutputDirectoryGuard("tools/run.py", ["experiment.yaml"])


def hydra_writes(run_dir: Path) -> None:
    """What Hydra writes between the guard and the task function: its launch record and the job's log."""
    (run_dir / ".hydra").mkdir(exist_ok=True)
    for name in ("config.yaml", "hydra.yaml", "overrides.yaml"):
        (run_dir / ".hydra" / name).write_text("{}\n")
    (run_dir / "run.log").write_text("[INFO] started\n")


def refused_launch(run_dir: Path, *overrides: str) -> None:
    """A launch on ``run_dir`` that its task function refuses, as tools/run.py goes through it."""
    run_guard().on_run_start(hydra_config("experiment", f"hydra.run.dir={run_dir}", *overrides))
    hydra_writes(run_dir)
    with pytest.raises(ValueError, match="seed must be >= 0"), launch(run_dir):
        raise ValueError("seed must be >= 0, got -1")


def test_a_refused_launch_into_a_new_directory_leaves_no_directory_not_even_its_parents(tmp_path):
    refused_launch(tmp_path / "a" / "b" / "run")
    assert list(tmp_path.iterdir()) == []


def test_a_refused_launch_into_an_empty_directory_leaves_it_there_and_empty(tmp_path):
    (tmp_path / "empty").mkdir()
    refused_launch(tmp_path / "empty")
    assert (tmp_path / "empty").is_dir() and list((tmp_path / "empty").iterdir()) == []


def test_the_checkout_itself_or_a_file_is_refused_before_anything_is_written(tmp_path, monkeypatch):
    user_files(tmp_path / "checkout")
    monkeypatch.chdir(tmp_path / "checkout")
    before = tree_digest(tmp_path)
    with pytest.raises(LaunchRefused, match=r"tools/run.py: .*checkout is not empty \(\.hidden, log.csv, notes"):
        run_guard().on_run_start(hydra_config("experiment", "hydra.run.dir=."))
    (tmp_path / "file").write_text("x")
    with pytest.raises(LaunchRefused, match="exists and is not a directory"):
        run_guard().on_run_start(hydra_config("experiment", f"hydra.run.dir={tmp_path / 'file'}"))
    assert tree_digest(tmp_path) == {**before, "file": hashlib.sha256(b"x").hexdigest()}


def test_a_run_directory_is_continued_only_through_resume_and_only_a_run_is_resumed(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "experiment.yaml").write_text("{}\n")
    with pytest.raises(LaunchRefused, match=f"holds a run already; resume={tmp_path / 'run'} continues it"):
        run_guard().on_run_start(hydra_config("experiment", f"hydra.run.dir={tmp_path / 'run'}"))
    (tmp_path / "other").mkdir()
    with pytest.raises(LaunchRefused, match="holds nothing of a run"):
        run_guard().on_run_start(hydra_config("experiment", f"resume={tmp_path / 'other'}"))
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["experiment.yaml", "other", "run"]


def test_a_directory_in_use_is_refused_naming_its_holder_and_free_again_when_it_ends(tmp_path):
    run_dir = tmp_path / "run"
    run_guard().on_run_start(hydra_config("experiment", f"hydra.run.dir={run_dir}"))
    with launch(run_dir):
        (run_dir / "experiment.yaml").write_text("{}\n")  # the run is recorded: it is kept
        holder = json.loads((run_dir / HOLDER).read_text())
        assert holder["pid"] == os.getpid() and holder["command"][0] == sys.executable
        before = tree_digest(run_dir)
        with pytest.raises(LaunchRefused, match=f"is in use by pid {os.getpid()} on "):
            run_guard().on_run_start(hydra_config("experiment", f"resume={run_dir}"))
        assert tree_digest(run_dir) == before
    assert (run_dir / "experiment.yaml").exists() and not (run_dir / HOLDER).exists()
    run_guard().on_run_start(hydra_config("experiment", f"resume={run_dir}"))  # free again
    with launch(run_dir):
        pass


def test_two_resumes_at_once_the_second_refused_in_its_own_process(tmp_path):
    """The lock is the OS's (filelock): another process holding it refuses tools/run.py's resume at the door."""
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "experiment.yaml").write_text("{}\n")
    record = {"pid": 7, "host": "h", "user": "u", "started": "now", "command": ["tools/run.py", "resume=..."]}
    holder = subprocess.Popen([sys.executable, "-c", (
        "import json, pathlib, time; from filelock import FileLock\n"
        f"lock = FileLock({str(run_dir / LOCK)!r}); lock.acquire()\n"
        f"pathlib.Path({str(run_dir / HOLDER)!r}).write_text(json.dumps({record!r}))\n"
        "print('held', flush=True); time.sleep(60)")], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(LaunchRefused, match=r"in use by pid 7 on h \(user u, since now\): tools/run.py resume"):
            run_guard().on_run_start(hydra_config("experiment", f"resume={run_dir}"))
    finally:
        holder.kill()
        holder.wait()


def test_names_that_become_paths_must_be_plain(tmp_path):
    with pytest.raises(LaunchRefused, match="task.name='../../x' is not a plain name"):
        run_guard().on_run_start(hydra_config("experiment", "task.name=../../x", f"hydra.run.dir={tmp_path / 'run'}"))
    (tmp_path / "outside.yaml").write_text("name: hold\n")  # a config file outside configs/: Hydra reads it,
    outside = os.path.relpath(tmp_path / "outside", CONFIG_DIR / "controller")  # the guard refuses the launch
    with pytest.raises(LaunchRefused, match=f"controller='{outside}' is not a plain name"):
        run_guard().on_run_start(hydra_config("experiment", f"controller={outside}", f"hydra.run.dir={tmp_path}/run"))
    assert not (tmp_path / "run").exists()


# --- files: atomic under concurrent writers; readers name the file ---------------------------------------------


def test_concurrent_writers_never_collide_and_a_reader_never_sees_half_a_file(tmp_path):
    path, stop, seen, errors = tmp_path / "result.json", threading.Event(), [], []
    write_json(path, {"writer": -1, "payload": []})

    def writer(k: int) -> None:
        try:
            for i in range(40):
                write_json(path, {"writer": k, "payload": list(range(2000 + i))})
        except Exception as err:  # a shared temporary name made one writer's rename fail
            errors.append(err)

    def reader() -> None:
        while not stop.is_set():
            seen.append(read_json(path)["writer"])

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(4)]
    watcher = threading.Thread(target=reader)
    watcher.start()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    stop.set()
    watcher.join()
    assert not errors and len(seen) > 0
    assert read_json(path)["writer"] in range(4) and [p.name for p in tmp_path.iterdir()] == ["result.json"]
    assert path.stat().st_mode & 0o777 == FILE_MODE, "the mode open() would give, not the temporary file's 0600"


def test_a_trial_count_far_beyond_reason_is_refused_at_once_and_nothing_is_built_per_trial():
    start = time.perf_counter()
    with pytest.raises(ValueError, match=f"trials must be an integer from 1 to {MAX_TRIALS:,}, got 10{'0' * 19}"):
        trial_count({"trials": 10 ** 20})
    assert trial_count({"trials": MAX_TRIALS}) == MAX_TRIALS
    assert time.perf_counter() - start < 0.1


def experiment_config(tmp_path: Path, **change) -> dict:
    from dom_experiments.config import compose_experiment

    cfg = compose_experiment([f"hydra.run.dir={tmp_path}"])
    cfg.pop("resume")
    return {**cfg, **change}


def test_a_bad_task_option_or_controller_option_is_refused_before_the_run_directory_is_written(tmp_path):
    cfg = experiment_config(tmp_path)
    bad_task = {**cfg, "task": {**cfg["task"], "env_kwargs": {**cfg["task"]["env_kwargs"], "nonsense": 1}}}
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['nonsense'\]"):
        open_run(bad_task, tmp_path / "run")
    bad_value = {**cfg, "task": {**cfg["task"], "env_kwargs": {**cfg["task"]["env_kwargs"], "youngs_modulus": "x"}}}
    with pytest.raises(ValueError, match="youngs_modulus"):
        open_run(bad_value, tmp_path / "run")
    with pytest.raises(TypeError, match="no_such_option"):
        open_run({**cfg, "controller": {**cfg["controller"], "no_such_option": 1}}, tmp_path / "run")
    assert not (tmp_path / "run").exists()


def finished_files(trial: Path) -> None:
    """A trial's files as the runner writes them after its closed loop (synthetic numbers)."""
    trial.mkdir(parents=True)
    steps = 5
    write_npz(trial / "log.npz", {name: np.zeros(steps) for name in LOG_COLUMNS})
    write_json(trial / "metrics.json", {"seed": 0, "outcome": "no_success", "fem_failures": 0, "success": False,
                                        "perceived_success": False, "steps": steps, "steady_state_error_cm": 1.0,
                                        "true_steady_state_error_cm": 1.0, "convergence_time_s": float("nan"),
                                        "bound_violations": 0})


def test_a_resume_runs_again_a_trial_whose_files_do_not_load_and_keeps_them_aside(tmp_path, caplog):
    good, truncated, empty = tmp_path / "trial_000_seed0", tmp_path / "trial_001_seed1", tmp_path / "trial_002_seed2"
    for trial in (good, truncated, empty):
        finished_files(trial)
    data = (truncated / "log.npz").read_bytes()
    (truncated / "log.npz").write_bytes(data[:len(data) // 2])
    (empty / "metrics.json").write_text("{}")
    assert finished_trial(good)["outcome"] == "no_success"
    for trial, reason in ((truncated, "log.npz does not load"), (empty, "metrics.json lacks outcome")):
        with caplog.at_level("WARNING"):
            assert finished_trial(trial) is None
        assert reason in caplog.text and f"{trial.name} runs again" in caplog.text
        aside, = trial.glob("set_aside_*")
        assert sorted(p.name for p in trial.iterdir()) == [aside.name], "moved, not deleted"
        assert {p.name for p in aside.iterdir()} == {"log.npz", "metrics.json"}


def test_readers_name_the_file_that_does_not_load(tmp_path):
    finished_files(tmp_path / "run" / "trial_000_seed0")
    (tmp_path / "run" / "experiment.yaml").write_text(
        json.dumps({"task": {"env_id": "DOM-SlitOpen-v1", "name": "slit_open"}}))
    log = tmp_path / "run" / "trial_000_seed0" / "log.npz"
    log.write_bytes(log.read_bytes()[:100])
    with pytest.raises(ValueError, match=f"{log} does not load"):
        rescore(tmp_path / "run")
    spec = StudySpec(name="s", axes=(("controller", ("hold",)),), seeds=1)
    study_dir = tmp_path / "study"
    record_study(spec, study_dir)
    metrics = study_dir / spec.cells()[0].name / "trial_000_seed0" / "metrics.json"
    metrics.parent.mkdir(parents=True)
    metrics.write_text("{}")
    with pytest.raises(ValueError, match=f"{metrics} lacks outcome"):
        write_tables(study_dir)


def test_a_run_logs_each_trial_and_every_tool_writes_a_log_file(tmp_path, caplog):
    cfg = experiment_config(tmp_path, trials=2, duration_s=0.3, controller={"name": "hold"})
    cfg["task"]["env_kwargs"].update(obs_mode="state", render_backend="none")
    with caplog.at_level("INFO", logger="dom_experiments.loop.runner"):
        run_experiment(cfg, tmp_path / "run", progress=False)
    for seed in (0, 1):
        assert f"trial {seed} (seed {seed}): started" in caplog.text
        assert re.search(rf"trial {seed} \(seed {seed}\): no_success in [0-9.]+ s, true error [0-9.]+ cm",
                         caplog.text)
    for tool, overrides in (("experiment", ()), ("study", ("study=tiny",)), ("train_rl", ()),
                            ("train_perception", ())):  # Hydra's file handler: <run dir>/<tool>.log
        logging = OmegaConf.to_container(hydra_config(tool, *overrides).hydra.job_logging)
        assert logging["handlers"]["file"]["filename"] == "${hydra.runtime.output_dir}/${hydra.job.name}.log"
        assert logging["root"]["handlers"] == ["console", "file"] and logging["root"]["level"] == "INFO"


REMOVERS = {  # the only places of dom that delete or move anything, and what each touches
    "dom_experiments/storage/run_directory.py": "what the launch wrote (Hydra's record and log, the lock), its dirs",
    "dom_tasks/common/atomic_files.py": "its own temporary file: renamed over the target, or removed if a write fails",
    "dom_experiments/collection/datasets.py": "a set's .partial config and episodes, after merging them",
    "dom_experiments/loop/runner.py": "moves a broken or crashed trial's files into set_aside_<time>/",
    "tools/convert_rl_checkpoint.py": "keeps the old policy.json as policy.v0.json; moves its new files in",
    "dom_experiments/rl_training/export.py": "renames its own finished <destination>.partial to the destination",
}


def test_only_the_listed_places_delete_or_move_files_and_nothing_removes_a_tree():
    """Removal is an executable rule: a new call that deletes or moves files must be added here, with what it
    touches; ``shutil.rmtree`` (which deleted a whole checkout) appears nowhere."""
    calls = re.compile(r"rmtree|\.unlink\(|\.rmdir\(|os\.remove|os\.unlink|os\.replace|\.rename\(|shutil\.move|"
                       r"removedirs")
    found = {}
    for package in ("dom_tasks", "perception", "control_plugins", "dom_experiments", "hydra_plugins", "tools"):
        for path in sorted((ROOT / package).rglob("*.py")):
            hits = [n for n, line in enumerate(path.read_text().splitlines(), 1)
                    if calls.search(line.split("#")[0]) and not line.lstrip().startswith(('"', "'"))]
            if hits:
                found[str(path.relative_to(ROOT))] = hits
    assert sorted(found) == sorted(REMOVERS), f"files that delete or move: {found}"
    assert not any("rmtree" in (ROOT / name).read_text() for name in found)


def test_a_garbage_controller_checkpoint_is_refused_before_the_run_directory_is_written(tmp_path):
    (tmp_path / "model.pt").write_bytes(b"not a model")
    cfg = experiment_config(tmp_path, controller={"name": "gdoom", "checkpoint": str(tmp_path / "model.pt")})
    with pytest.raises(ValueError, match=f"{tmp_path / 'model.pt'}"):
        open_run(cfg, tmp_path / "run")
    assert not (tmp_path / "run").exists()
