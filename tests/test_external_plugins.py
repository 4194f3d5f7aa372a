"""A plugin from another installed package is selectable by config (docs/plugins.md; issue 21).

The packages are built under a temporary folder with a ``*.dist-info/entry_points.txt`` (so importlib.metadata finds
their entry points) and put on the path of fresh interpreters through ``PYTHONPATH``, as an install would: dom's
tools find their YAML options (entry point ``dom.configs``) and compose the configs of YAML-less plugins from
their signatures; clashes with dom's own names are refused naming both sources.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from hydra._internal.config_search_path_impl import ConfigSearchPathImpl
from omegaconf import OmegaConf

from dom_experiments.config import CONFIG_DIR, refuse_missing_values, signature_config
from hydra_plugins.dom_searchpath import DomSearchPathPlugin

ROOT = Path(__file__).resolve().parents[1]
CHEAP = ("task.env_kwargs.obs_mode=state", "task.env_kwargs.render_backend=none", "trials=1", "duration_s=0.5",
         "calibration.samples=5")
"""A short trial without rendering (the oracle-like extractors read the env's material points)."""

CONTROLLERS = '''
import numpy as np
from control_plugins import Controller

class MyP(Controller):
    """Zero joint velocity; ``gain`` only shows that the config reaches the constructor."""

    def __init__(self, gain: float = 1.0, limits: tuple = (0.03, 0.03), rng=np.random.default_rng(0)):
        self.gain, self.limits = gain, limits

    def compute(self, obs):
        return np.zeros(12)

class Needy(Controller):
    def __init__(self, gain, offset=0.0):
        self.gain, self.offset = gain, offset

    def compute(self, obs):
        return np.zeros(12)
'''
EXTRACTOR = '''
from perception import KeypointExtractor

class MyKp(KeypointExtractor):
    """The env's material points, scaled about the origin (1: the oracle)."""

    input_key = "material_points"

    def __init__(self, num_keypoints: int = 32, scale: float = 2.0):
        self.num_keypoints, self.scale = num_keypoints, scale

    def extract_batch(self, cloud):
        return cloud * self.scale
'''
EXTRACTOR_YAML = "# the YAML shipped with the extractor: its values win over the signature's\nname: my_kp\n" \
                 "num_keypoints: 32\nscale: 1.0\n"


def make_package(root: Path, module: str, files: dict[str, str], entry_points: dict[str, dict[str, str]]) -> Path:
    """Package ``module`` (its ``files``, relative to the package) under ``root``, with a dist-info named
    ``<module with - for _>`` declaring ``entry_points`` ({group: {name: value}}); returns ``root``."""
    package = root / module
    package.mkdir(parents=True)
    (package / "__init__.py").write_text(f'"""{module}: a dom plugin package built by a test."""\n')
    for name, text in files.items():
        (package / name).parent.mkdir(parents=True, exist_ok=True)
        (package / name).write_text(textwrap.dedent(text))
    dist = module.replace("_", "-")
    info = root / f"{module}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("".join(
        f"[{group}]\n" + "".join(f"{name} = {value}\n" for name, value in eps.items()) + "\n"
        for group, eps in entry_points.items()))
    return root


@pytest.fixture(scope="module")
def my_dom_plugin(tmp_path_factory) -> Path:
    """``my-dom-plugin``: controllers ``my_p`` (no YAML) and ``needy`` (an argument without a default), the
    extractor ``my_kp`` with its YAML in ``my_dom_plugin/configs/perception/``."""
    return make_package(
        tmp_path_factory.mktemp("site"), "my_dom_plugin",
        {"ctrl.py": CONTROLLERS, "kp.py": EXTRACTOR, "configs/__init__.py": "",
         "configs/perception/my_kp.yaml": EXTRACTOR_YAML},
        {"dom.controllers": {"my_p": "my_dom_plugin.ctrl:MyP", "needy": "my_dom_plugin.ctrl:Needy"},
         "dom.perception": {"my_kp": "my_dom_plugin.kp:MyKp"},
         "dom.configs": {"my_dom_plugin": "my_dom_plugin.configs"}})


def run(args: list[str], *site: Path, cwd: Path = ROOT, timeout: int = 300) -> subprocess.CompletedProcess:
    """``python <args>`` in a fresh interpreter with the packages under ``site`` installed (on its path)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(str(s) for s in site)}
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=timeout)


def run_tool(tool: str, *overrides: str, site: tuple[Path, ...], cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return run([str(ROOT / "tools" / tool), *overrides], *site, cwd=cwd)


def test_installed_options_compose_and_build(my_dom_plugin):
    code = textwrap.dedent("""
        import json
        import control_plugins, perception
        from dom_experiments.config import available_options, compose_experiment, group_config, group_options
        cfg = compose_experiment(["controller=my_p", "controller.gain=2", "perception=my_kp", "perception.scale=0.5"])
        needy = compose_experiment(["controller=needy", "controller.gain=3"])["controller"]
        print(json.dumps({
            "controller": cfg["controller"], "perception": cfg["perception"], "needy": needy,
            "built": [control_plugins.make(cfg["controller"]).gain, perception.make(cfg["perception"]).scale,
                      control_plugins.make(needy).gain],
            "options": available_options("controller"), "perception_options": available_options("perception"),
            "dom_options": group_options("controller"), "my_p": group_config("controller", "my_p"),
        }))
    """)
    done = run(["-c", code], my_dom_plugin)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    # from the signature: name + the defaults a config can hold (the tuple as a list; the generator left out)
    assert out["controller"] == {"name": "my_p", "gain": 2, "limits": [0.03, 0.03]}
    assert out["my_p"] == {"name": "my_p", "gain": 1.0, "limits": [0.03, 0.03]}
    assert out["perception"] == {"name": "my_kp", "num_keypoints": 32, "scale": 0.5}  # the YAML's, overridden
    assert out["needy"] == {"name": "needy", "gain": 3, "offset": 0.0}
    assert out["built"] == [2, 0.5, 3]
    assert {"my_p", "needy", "ppc", "hold"} <= set(out["options"])
    assert {"my_kp", "oracle"} <= set(out["perception_options"])
    assert "my_p" not in out["dom_options"]  # group_options: dom's own configs/, as before


def test_the_other_tools_find_the_installed_configs(my_dom_plugin):
    for tool in ("train_rl.py", "collect.py"):
        done = run_tool(tool, "--info", "searchpath", site=(my_dom_plugin,))
        assert done.returncode == 0, f"{tool}: {done.stderr}"
        assert "pkg://my_dom_plugin.configs" in done.stdout, tool
    done = run_tool("train_perception.py", "perception=my_kp", "perception.scale=3", "dataset=x.npz", "--cfg", "job",
                    site=(my_dom_plugin,))
    assert done.returncode == 0, done.stderr
    assert yaml.safe_load(done.stdout)["perception"] == {"name": "my_kp", "num_keypoints": 32, "scale": 3,
                                                         "weights": None}


def finished_run(done: subprocess.CompletedProcess, cwd: Path) -> Path:
    assert done.returncode == 0, done.stderr[-3000:]
    line = next(x for x in done.stdout.splitlines() if x.startswith("run directory: "))
    run_dir = cwd / line.removeprefix("run directory: ")
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["crashed"] == 0 and len(summary["trials"]) == 1
    assert (run_dir / "trial_000_seed0" / "log.npz").exists()
    return run_dir


def test_run_tool_runs_an_installed_controller_without_yaml(my_dom_plugin, tmp_path):
    done = run_tool("run.py", "controller=my_p", "controller.gain=2", *CHEAP, site=(my_dom_plugin,), cwd=tmp_path)
    run_dir = finished_run(done, tmp_path)
    assert "_oracle_my_p_" in run_dir.name
    recorded = yaml.safe_load((run_dir / "experiment.yaml").read_text())
    assert recorded["controller"] == {"name": "my_p", "gain": 2, "limits": [0.03, 0.03]}


def test_run_tool_runs_an_installed_extractor_with_its_yaml(my_dom_plugin, tmp_path):
    done = run_tool("run.py", "perception=my_kp", "controller=hold", *CHEAP, site=(my_dom_plugin,), cwd=tmp_path)
    run_dir = finished_run(done, tmp_path)
    recorded = yaml.safe_load((run_dir / "experiment.yaml").read_text())
    assert recorded["perception"] == {"name": "my_kp", "num_keypoints": 32, "scale": 1.0}
    metrics = json.loads((run_dir / "trial_000_seed0" / "metrics.json").read_text())
    assert metrics["outcome"] in ("success", "no_success")


def test_an_argument_without_default_is_refused_naming_it_and_writes_nothing(my_dom_plugin, tmp_path):
    done = run_tool("run.py", "controller=needy", *CHEAP, site=(my_dom_plugin,), cwd=tmp_path)
    assert done.returncode != 0
    assert ("Missing mandatory value: controller.gain (an argument without a default of controller 'needy', "
            "entry point dom.controllers needy = 'my_dom_plugin.ctrl:Needy' of my-dom-plugin); "
            "pass controller.gain=<value>") in done.stderr
    assert list(tmp_path.iterdir()) == []  # refused before Hydra made the run directory


CLASHES = {
    "a YAML with the path of one of dom's": (
        {"clash_a": ({"configs/__init__.py": "", "configs/controller/ppc.yaml": "name: hold\n"},
                     {"dom.configs": {"clash_a": "clash_a.configs"}})},
        f"config controller/ppc is shipped twice: by {CONFIG_DIR}/controller/ppc.yaml (dom's own) and by "
        "pkg://clash_a.configs/controller/ppc.yaml (entry point dom.configs clash_a = 'clash_a.configs' of clash-a)"),
    "the same YAML from two packages": (
        {name: ({"configs/__init__.py": "", "configs/perception/twin.yaml": "name: oracle\n"},
                {"dom.configs": {name: f"{name}.configs"}}) for name in ("clash_a", "clash_b")},
        "config perception/twin is shipped twice: by pkg://clash_a.configs/perception/twin.yaml (entry point "
        "dom.configs clash_a = 'clash_a.configs' of clash-a) and by pkg://clash_b.configs/perception/twin.yaml "
        "(entry point dom.configs clash_b = 'clash_b.configs' of clash-b)"),
    "a plugin named like one of dom's options": (
        {"clash_a": ({"kp.py": EXTRACTOR}, {"dom.perception": {"keygrid": "clash_a.kp:MyKp"}})},
        "perception plugin 'keygrid' (entry point dom.perception keygrid = 'clash_a.kp:MyKp' of clash-a) "
        f"has the name of dom's own option {CONFIG_DIR}/perception/keygrid.yaml (dom's own)"),
}


@pytest.mark.parametrize("case", list(CLASHES))
def test_a_clash_with_dom_or_another_package_is_refused_naming_both(case, tmp_path):
    packages, message = CLASHES[case]
    for module, (files, eps) in packages.items():
        make_package(tmp_path / module, module, files, eps)
    done = run_tool("run.py", "--cfg", "job", site=tuple(tmp_path / module for module in packages))
    assert done.returncode != 0
    assert message in done.stderr, done.stderr[-2000:]


def test_a_plugin_with_a_builtin_name_is_refused_by_the_config_and_the_registry(tmp_path):
    site = make_package(tmp_path, "clash_a", {"ctrl.py": CONTROLLERS},
                        {"dom.controllers": {"hold": "clash_a.ctrl:MyP"}})
    done = run_tool("run.py", "controller=hold", "--cfg", "job", site=(site,))
    assert done.returncode != 0
    assert ("controller plugin 'hold' (entry point dom.controllers hold = 'clash_a.ctrl:MyP' of clash-a) has the name "
            f"of dom's own option {CONFIG_DIR}/controller/hold.yaml (dom's own)") in done.stderr
    done = run(["-c", "import control_plugins; control_plugins.make('hold')"], site)
    assert done.returncode != 0
    assert ("controller 'hold' is registered twice (again by entry point 'clash_a.ctrl:MyP'), first by "
            "control_plugins.hold.hold.HoldController") in done.stderr


OBJECT = object()


def test_signature_config_keeps_what_a_config_can_hold():
    class Plugin:
        def __init__(self, needed, *args, size: int = 2, shape=(1, 2), table=None, opts=None, obj=OBJECT,
                     nested=({"a": [1, 2]},), **kwargs):
            pass

    node, required = signature_config("plug", Plugin)
    assert node == {"name": "plug", "needed": "???", "size": 2, "shape": [1, 2], "table": None, "opts": None,
                    "nested": [{"a": [1, 2]}]}
    assert required == ("needed",)


def test_missing_values_are_named_and_hydras_own_node_is_left_alone():
    cfg = OmegaConf.create({"controller": {"name": "x", "gain": "???"}, "seed": "???", "task": {"ok": 1},
                            "hydra": {"runtime": {"output_dir": "???"}, "sweeper": {"params": None}}})
    with pytest.raises(ValueError, match=r"Missing mandatory value: controller.gain; seed; "
                                         r"pass controller.gain=<value> seed=<value>"):
        refuse_missing_values(cfg)
    cfg.controller.gain, cfg.seed = 1.0, 0
    refuse_missing_values(cfg)


def test_the_search_path_plugin_leaves_other_hydra_apps_alone(tmp_path):
    """Hydra calls every SearchPathPlugin for every app: dom's adds nothing where dom's configs/ are not searched."""
    search_path = ConfigSearchPathImpl()
    search_path.append("hydra", "pkg://hydra.conf")
    search_path.append("main", f"file://{tmp_path}")
    DomSearchPathPlugin().manipulate_search_path(search_path)
    assert [e.path for e in search_path.get_path()] == ["pkg://hydra.conf", f"file://{tmp_path}"]
    probe = "import sys, hydra_plugins.dom_searchpath; print(sorted({m.split('.')[0] for m in sys.modules}))"
    done = run(["-c", probe])
    assert done.returncode == 0, done.stderr
    loaded = set(json.loads(done.stdout.replace("'", '"')))
    assert not loaded & {"dom_experiments", "dom_tasks", "perception", "control_plugins", "torch"}
