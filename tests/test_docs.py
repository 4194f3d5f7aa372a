"""The README and the docs site cannot rot (issue 33): the README's snippets and commands run as written there
(read from the README itself, not copied), its links point at files that exist, it stays a landing page, and the
docs pages that map the code (Architecture, Tools) name what is in the repository. The site itself is built with
warnings as errors by ``make docs`` (``.ci/run`` runs it after ``make test``); ``test_docs_build`` here is the same
build, marked slow.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
PAGES = sorted(p for p in DOCS.rglob("*.md") if p.relative_to(DOCS).parts[0] not in {"_build", "rl"}
               and not p.relative_to(DOCS).parts[0].startswith(("study_", "perception_equal")))


def code_blocks(text: str, language: str) -> list[str]:
    """The fenced code blocks of ``language`` in a Markdown text, in order."""
    return re.findall(rf"^```{language}\n(.*?)^```", text, re.S | re.M)


def run_snippet(code: str, timeout: float = 300) -> None:
    """Run ``code`` in a fresh interpreter in the repository root (as a user pasting it would), or fail with its
    output."""
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"snippet failed:\n{code}\n--- stderr:\n{done.stderr[-4000:]}"


def test_readme_is_a_landing_page():
    lines = README.read_text().splitlines()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines; results and notes belong in docs/"
    headings = [line for line in lines if line.startswith("## ")]
    for wanted in ("## The two commands", "## A task env", "## The three tasks", "## Experiment presets"):
        assert wanted in headings


def test_readme_links_and_pictures_point_at_files():
    text = README.read_text()
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    local = [t for t in targets if not re.match(r"[a-z]+://", t)]
    assert len(local) >= 10
    missing = [t for t in local if not (ROOT / t).exists()]
    assert not missing, f"README.md links to files that do not exist: {missing}"


def test_readme_python_snippets_run():
    """Every ``python`` block of the README, each in a fresh interpreter: the gym.make env (rendered point clouds)
    and the batched env (2 envs), ~25 s together on the 2-core CPU."""
    blocks = code_blocks(README.read_text(), "python")
    assert len(blocks) == 2 and "gym.make(" in blocks[0] and "BatchedSpongeEnv(" in blocks[1]
    for block in blocks:
        run_snippet(block)


def test_readme_run_commands_compose():
    """Every ``python tools/run.py ...`` line of the README's bash blocks composes as the tool would run it (a
    wrong preset, option or key fails here, with Hydra's message)."""
    from dom_experiments.config import compose_experiment

    commands = [line.split("#")[0].strip() for block in code_blocks(README.read_text(), "bash")
                for line in block.splitlines() if line.startswith("python tools/run.py")]
    assert commands
    for command in commands:
        overrides = shlex.split(command)[2:]
        config = compose_experiment(overrides)
        for override in overrides:
            key, _, value = override.partition("=")
            if key == "task":
                assert config["task"]["name"] == value
            elif key == "experiment":
                assert config["preset"] == value


def test_readme_presets_are_the_configs_presets():
    text = README.read_text()
    section = text.split("## Experiment presets", 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"^\| `([^`]+)`(?:, `([^`]+)`)? \|", section, re.M))
    named = {name for pair in named for name in pair if name}
    on_disk = {p.stem for p in (ROOT / "configs" / "experiment").glob("*.yaml")}
    assert named == on_disk


def test_architecture_page_names_every_room_and_package():
    spec = importlib.util.spec_from_file_location("layer_rules", ROOT / "tests" / "test_layers.py")
    layers = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(layers)
    page = (DOCS / "architecture.md").read_text()
    for room in layers.ROOMS:
        assert f"{room}/" in page, f"docs/architecture.md does not name dom_experiments/{room}/"
    for package in layers.PACKAGES:
        assert package.split("_")[0] in page
    for family, root in (("perception", ROOT / "perception"), ("control_plugins", ROOT / "control_plugins")):
        for plugin in sorted(p.name for p in root.iterdir() if (p / "__init__.py").exists()):
            assert f"{plugin}/" in page, f"docs/architecture.md does not name {family}/{plugin}/"


def test_tools_page_names_every_tool():
    page = (DOCS / "tools.md").read_text()
    tools = sorted(p.name for p in (ROOT / "tools").glob("*.py"))
    unnamed = [tool for tool in tools if f"tools/{tool}" not in page]
    assert not unnamed, f"docs/tools.md does not name {unnamed}"


def test_every_page_is_in_a_toctree():
    """Sphinx warns of a page outside every toctree (an error in ``make docs``); this names it without a build."""
    listed = set()
    for page in PAGES:
        for block in re.findall(r"```\{toctree\}\n(.*?)```", page.read_text(), re.S):
            for entry in block.splitlines():
                if entry.strip() and not entry.startswith(":"):
                    listed.add((page.parent / entry.strip()).with_suffix(".md").resolve())
    orphans = [str(p.relative_to(DOCS)) for p in PAGES if p != DOCS / "index.md" and p.resolve() not in listed]
    assert not orphans, f"pages in no toctree: {orphans}"


@pytest.mark.slow
def test_docs_python_snippets_run():
    """The docs pages' own ``python`` blocks (the Tasks page's 16 batched envs: a minute or more on a CPU); the
    README's, run by the default suite, share their path."""
    blocks = [block for page in PAGES for block in code_blocks(page.read_text(), "python")]
    assert blocks
    for block in blocks:
        run_snippet(block, timeout=900)


@pytest.mark.slow
def test_docs_build():
    """``make docs``'s build, warnings as errors, into a temporary directory."""
    out = ROOT / "docs" / "_build" / "test_html"
    done = subprocess.run([sys.executable, "-m", "sphinx", "-E", "-W", "--keep-going", "-q", "-b", "html",
                           str(DOCS), str(out)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-4000:]


def tutorial_files(page: Path) -> dict[str, str]:
    """The files of a tutorial page: each fenced block whose first line is a comment naming a path
    (``# my_dom_plugin/ctrl.py``), by that path."""
    files = {}
    for block in re.findall(r"^```(?:python|yaml|toml)\n(.*?)^```", page.read_text(), re.S | re.M):
        first, _, rest = block.partition("\n")
        name = first.removeprefix("# ").strip()
        if first.startswith("# ") and re.fullmatch(r"[\w/.-]+\.(py|yaml|toml)", name):
            files[name] = rest
    return files


def test_plugins_tutorial_package_runs(tmp_path):
    """docs/plugins.md's package, from the page's own blocks: installed as a wheel would be (its modules and a
    dist-info with the pyproject's entry points, on the path of a fresh interpreter), then one short trial of
    ``tools/run.py perception=my_kp controller=my_p``: its extractor reads the camera cloud, its controller is
    calibrated and drives the arms."""
    tomllib = pytest.importorskip("tomllib")
    files = tutorial_files(DOCS / "plugins.md")
    assert {"my_dom_plugin/ctrl.py", "my_dom_plugin/kp.py", "my_dom_plugin/configs/perception/my_kp.yaml",
            "pyproject.toml"} <= set(files)
    site = tmp_path / "site"
    for name, text in files.items():
        if name != "pyproject.toml":
            (site / name).parent.mkdir(parents=True, exist_ok=True)
            (site / name).write_text(text)
    for package in ("my_dom_plugin", "my_dom_plugin/configs"):
        (site / package / "__init__.py").touch()
    project = tomllib.loads(files["pyproject.toml"])["project"]
    info = site / "my_dom_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n")
    (info / "entry_points.txt").write_text("".join(
        f"[{group}]\n" + "".join(f"{name} = {value}\n" for name, value in points.items()) + "\n"
        for group, points in project["entry-points"].items()))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    env.pop("HYDRA_FULL_ERROR", None)
    cwd = tmp_path / "work"
    cwd.mkdir()
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "run.py"), "perception=my_kp", "controller=my_p",
                           "controller.gain=2", "trials=1", "duration_s=1", "calibration.samples=10"],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-4000:]
    line = next(x for x in done.stdout.splitlines() if x.startswith("run directory: "))
    run_dir = cwd / line.removeprefix("run directory: ")
    trial = run_dir / "trial_000_seed0"
    assert not (trial / "error.txt").exists(), (trial / "error.txt").read_text()
    metrics = json.loads((trial / "metrics.json").read_text())
    assert metrics["outcome"] in ("success", "no_success"), metrics
    log = np.load(trial / "log.npz")
    assert np.abs(log["q_dot"]).max() > 0  # the controller moved the arms


def table_rows(text: str) -> list[list[str]]:
    """The cells of a Markdown text's table rows (header and rule rows included)."""
    return [[cell.strip() for cell in line.strip().strip("|").split("|")] for line in text.splitlines()
            if line.startswith("|")]


def task_rows(text: str) -> list[list[str]]:
    """A results table's rows of tasks (``A (slit_open)``, ...): no header, no rule."""
    return [row for row in table_rows(text) if re.match(r"[ABC] \(", row[0])]


def test_readme_headline_table_is_the_studys_own():
    """The README's Table III rows are those of the table the study wrote (docs/study_table3_keygrid_fixed_pixels/
    table.md), cell for cell in the columns the README keeps."""
    section = README.read_text().split("## Headline results", 1)[1].split("\n## ", 1)[0]
    assert "python tools/study.py study=table3_keygrid_fixed_pixels" in section.replace("\n", " ")
    study = {(row[0], row[1]): row for row in task_rows(
        (DOCS / "study_table3_keygrid_fixed_pixels" / "table.md").read_text()) if len(row) == 14}
    shown = [row for row in task_rows(section) if (row[0], row[1]) in study]
    assert len(shown) == 9
    for row in shown:
        full = study[(row[0], row[1])]
        kept = [full[2], full[3], full[5].split(" ")[0], full[6].split(" ")[0], full[11], full[13]]
        assert row[2:] == kept, f"README row {row[:2]} differs from the study's table: {row[2:]} != {kept}"
