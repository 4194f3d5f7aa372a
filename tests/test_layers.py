"""The layer rule (docs/architecture.md): imports point down only, plugins meet only in their registries.

Layers, bottom first: ``dom_tasks`` (tasks, agents, scene, soft body; ``dom_tasks.common`` the leaf helpers),
the plugin families ``perception`` and ``control_plugins``, the experiment layer ``dom_experiments``, then
``tools/`` and dom's Hydra plugin ``hydra_plugins/dom_searchpath`` (above the experiment layer: nothing of dom
imports it). Inside the experiment layer, rooms (:data:`ROOMS`) point down too. Checked twice: statically
(every import statement of every module, function-level ones included)
and dynamically (what importing a package really loads, in a fresh interpreter).
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("dom_tasks", "perception", "control_plugins", "dom_experiments", "hydra_plugins")
ALLOWED = {
    "dom_tasks": {"dom_tasks"},
    "perception": {"perception", "dom_tasks.common"},
    "control_plugins": {"control_plugins", "dom_tasks.common"},
    "dom_experiments": {"dom_experiments", "dom_tasks", "perception", "control_plugins"},
    "hydra_plugins": {"hydra_plugins", "dom_experiments", "dom_tasks", "perception", "control_plugins"},
}
"""Which of dom's packages each package may import (a prefix allows its submodules)."""
PLUGIN_SHARED = {"perception": ("common", "registry"), "control_plugins": ("common", "registry")}
"""What a plugin subpackage may import from its own family besides itself."""
HEAVY = ("sapien", "mani_skill", "warp")
ROOMS = {
    "storage": set(),
    "config": set(),
    "loop": {"storage", "config"},
    "analysis": {"loop", "storage", "config"},
    "collection": {"loop", "storage", "config"},
    "rl_training": {"loop", "storage", "config"},
    "study": {"loop", "storage", "config"},
}
"""The experiment layer's rooms (its subpackages, docs/architecture.md) and the rooms each may import besides
itself: files on disk at the bottom, then Hydra plumbing, the loop, and the four rooms built on the loop, which
do not import each other."""


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` of every import in a file; relative imports resolved against its package."""
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    if path.name != "__init__.py":
        package = package.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            found += [(node.lineno, base)] + [(node.lineno, f"{base}.{alias.name}") for alias in node.names]
    return found


def _within(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def layer_violations(package: str) -> list[str]:
    """Imports in ``package`` that break the layer rule, as ``file:line: module`` strings."""
    problems = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        rel = path.relative_to(ROOT)
        family_plugin = rel.parts[1] if package in PLUGIN_SHARED and len(rel.parts) > 2 else None
        for line, module in imported_modules(path):
            top = module.split(".")[0]
            if top in PACKAGES and not any(_within(module, allowed) for allowed in ALLOWED[package]):
                problems.setdefault(f"{rel}:{line}", f"{rel}:{line}: {module} (a {package} module may import only "
                                                      f"{sorted(ALLOWED[package])})")
            if family_plugin and family_plugin not in PLUGIN_SHARED[package] and _within(module, package):
                own = (f"{package}.{family_plugin}", *(f"{package}.{s}" for s in PLUGIN_SHARED[package]))
                if module != package and not any(_within(module, o) for o in own):
                    problems.setdefault(f"{rel}:{line}", f"{rel}:{line}: {module} (plugin {family_plugin!r} imports "
                                                          "another plugin)")
    return list(problems.values())


def room_violations() -> list[str]:
    """Imports between the experiment layer's rooms that :data:`ROOMS` does not allow, and modules outside every
    room, as ``file:line: module`` strings."""
    problems: dict[str, str] = {}
    for path in sorted((ROOT / "dom_experiments").rglob("*.py")):
        rel = path.relative_to(ROOT)
        if len(rel.parts) == 2:
            if rel.name != "__init__.py":
                problems[str(rel)] = f"{rel}: a module outside the rooms {sorted(ROOMS)}"
            continue
        room = rel.parts[1]
        if room not in ROOMS:
            problems[str(rel)] = f"{rel}: {room!r} is not a room of dom_experiments ({sorted(ROOMS)})"
            continue
        for line, module in imported_modules(path):
            parts = module.split(".")
            if parts[0] == "dom_experiments" and len(parts) > 1 and parts[1] in ROOMS and parts[1] != room \
                    and parts[1] not in ROOMS[room]:
                problems.setdefault(f"{rel}:{line}", f"{rel}:{line}: {module} (the {room} room may import only "
                                                      f"{sorted(ROOMS[room])})")
    return list(problems.values())


def test_the_experiment_layer_is_rooms_that_point_down():
    assert room_violations() == []


def test_the_room_checker_catches_a_stray_module_and_a_sideways_import(tmp_path, monkeypatch):
    (tmp_path / "dom_experiments" / "loop").mkdir(parents=True)
    (tmp_path / "dom_experiments" / "stray.py").write_text("")
    (tmp_path / "dom_experiments" / "loop" / "bad.py").write_text("from dom_experiments.study import run_study\n"
                                                                   "from dom_experiments.storage import files\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    problems = room_violations()
    assert len(problems) == 2
    assert "dom_experiments.study" in problems[0] and "stray.py" in problems[1]


@pytest.mark.parametrize("package", PACKAGES)
def test_imports_point_down_and_plugins_do_not_import_each_other(package):
    assert layer_violations(package) == []


def test_the_checker_catches_an_upward_import_and_a_plugin_importing_another(tmp_path, monkeypatch):
    fake = tmp_path / "perception" / "keygrid"
    fake.mkdir(parents=True)
    (fake / "bad.py").write_text("import dom_experiments.loop.runner\nfrom perception.fpfh import FPFHExtractor\n"
                                 "from perception.common.ops import knn\nfrom . import keygrid\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    problems = layer_violations("perception")
    assert len(problems) == 2
    assert "dom_experiments.loop.runner" in problems[0] and "perception.fpfh" in problems[1]


DOM_SETTINGS = ("VK_ICD_FILENAMES", "MS_SKIP_ASSET_DOWNLOAD_PROMPT")
"""The process settings dom makes (:func:`dom_tasks.vulkan.configure_process`); third-party imports may set
others (OpenCV, which SB3 imports, sets ``LD_LIBRARY_PATH``)."""
PROBE = """
import json, os, sys
import {module}
print(json.dumps({{"modules": sorted(sys.modules), "settings": sorted(k for k in {settings} if k in os.environ)}}))
"""


def loaded_by(module: str) -> dict:
    """``modules``: everything importing ``module`` in a fresh interpreter loads; ``settings``: which of
    :data:`DOM_SETTINGS` it set (none is set before)."""
    env = {k: v for k, v in os.environ.items() if k not in DOM_SETTINGS}
    probe = PROBE.format(module=module, settings=DOM_SETTINGS)
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("module", ["dom_tasks", "dom_tasks.common.registry", "dom_tasks.common.point_ops",
                                    "dom_tasks.real", "perception", "control_plugins"])
def test_the_lower_packages_load_no_simulator_and_configure_nothing(module):
    loaded = loaded_by(module)
    heavy = [m for m in loaded["modules"] if m.split(".")[0] in HEAVY]
    assert heavy == [], f"import {module} loads {heavy[:5]}"
    assert loaded["settings"] == []
    upper = {"perception": {"control_plugins", "dom_experiments"},
             "control_plugins": {"perception", "dom_experiments"}}
    above = upper.get(module, {"perception", "control_plugins", "dom_experiments"})
    assert [m for m in loaded["modules"] if m.split(".")[0] in above] == []


def test_registering_the_tasks_loads_no_plugin_and_configures_the_renderer():
    loaded = loaded_by("dom_tasks.envs")
    plugins_or_above = ("perception", "control_plugins", "dom_experiments")
    assert [m for m in loaded["modules"] if m.split(".")[0] in plugins_or_above] == []
    assert "MS_SKIP_ASSET_DOWNLOAD_PROMPT" in loaded["settings"]
