"""tools/run.py as a user launches it: resumes that cannot be right are refused before anything is written,
and a launch that fails at the door leaves no run directory."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from dom_experiments.config import compose_experiment
from dom_experiments.loop.runner import check_resume
from dom_tasks.common.plain import plain

ROOT = Path(__file__).resolve().parents[1]


def run_tool(*overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "tools" / "run.py"), *overrides], capture_output=True,
                          text=True, cwd=ROOT, timeout=300)


def tree_digest(directory: Path) -> dict[str, str]:
    """Every file under ``directory`` (hidden ones included) with the SHA-256 of its bytes."""
    return {str(p.relative_to(directory)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(directory.rglob("*")) if p.is_file()}


def recorded_run(tmp_path: Path, *overrides: str) -> Path:
    """A run directory as tools/run.py leaves it after a first, interrupted launch with ``overrides``."""
    run_dir = tmp_path / "run"
    (run_dir / ".hydra").mkdir(parents=True)
    experiment = compose_experiment(list(overrides))
    experiment.pop("resume")
    (run_dir / "experiment.yaml").write_text(yaml.safe_dump(plain(experiment), sort_keys=True))
    (run_dir / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(list(overrides)))
    (run_dir / "trial_000_seed0").mkdir()
    (run_dir / "trial_000_seed0" / "metrics.json").write_text('{"seed": 0}')
    return run_dir


def test_a_resume_with_other_overrides_is_refused_naming_the_keys_and_changes_nothing(tmp_path):
    run_dir = recorded_run(tmp_path, "trials=2")
    before = tree_digest(run_dir)
    done = run_tool(f"resume={run_dir}", "trials=2", "controller=gmlc", "seed=3")
    assert done.returncode != 0
    assert "controller.name: 'ppc' -> 'gmlc'" in done.stderr and "seed: 0 -> 3" in done.stderr
    assert tree_digest(run_dir) == before


def test_a_resume_of_a_missing_or_foreign_directory_is_an_error_naming_it(tmp_path):
    missing = tmp_path / "no_such_run"
    done = run_tool(f"resume={missing}")
    assert done.returncode != 0 and f"resume={missing}: does not exist" in done.stderr
    assert not missing.exists()
    (tmp_path / "not_a_run").mkdir()
    done = run_tool(f"resume={tmp_path / 'not_a_run'}")
    assert done.returncode != 0 and "has no experiment.yaml" in done.stderr
    assert list((tmp_path / "not_a_run").iterdir()) == []


def test_a_launch_refused_at_the_door_leaves_no_run_directory(tmp_path):
    new = tmp_path / "new_run"
    done = run_tool("trials=0", f"hydra.run.dir={new}")
    assert done.returncode != 0 and "trials must be an integer from 1 to 100,000, got 0" in done.stderr
    assert not new.exists()


def test_the_thread_count_is_not_part_of_the_experiment(tmp_path):
    """``threads`` sets how wide the process runs: a run recorded before it existed, or with another count,
    resumes; any other difference is still refused."""
    cfg = {k: v for k, v in compose_experiment([]).items() if k != "resume"}
    assert cfg["threads"] == 1
    (tmp_path / "experiment.yaml").write_text(yaml.safe_dump({k: v for k, v in cfg.items() if k != "threads"}))
    check_resume(cfg, tmp_path)
    check_resume({**cfg, "threads": 2}, tmp_path)
    with pytest.raises(ValueError, match="seed"):
        check_resume({**cfg, "seed": 5}, tmp_path)
