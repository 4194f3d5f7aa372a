"""The plugin Registry: registration, building from names and configs, errors, entry-point discovery."""

import subprocess
import sys
import textwrap

import pytest

from dom_tasks.common.registry import Registry, RegistryError


class Widget:
    def __init__(self, size: int = 1, colour: str = "red"):
        self.size, self.colour = size, colour


def make_registry() -> Registry:
    registry = Registry("widget", entry_point_group="dom.test_widgets_none")
    registry.register("plain")(Widget)
    return registry


def test_make_from_name_and_from_config():
    registry = make_registry()
    assert isinstance(registry.make("plain"), Widget)
    built = registry.make({"name": "plain", "size": 3}, colour="blue")
    assert (built.size, built.colour) == (3, "blue")
    assert registry.make({"name": "plain", "size": 3}, size=5).size == 5  # kwargs override the config


def test_register_returns_the_factory_unchanged():
    registry = make_registry()
    factory = registry.register("other")(Widget)
    assert factory is Widget
    assert registry.available() == ["other", "plain"]


def test_duplicate_name_raises_and_lists_taken_names():
    registry = make_registry()
    with pytest.raises(RegistryError, match=r"'plain' is registered twice.*taken names: plain"):
        registry.register("plain")(Widget)


def test_unknown_name_lists_available():
    registry = make_registry()
    registry.register("fancy")(Widget)
    with pytest.raises(RegistryError, match=r"unknown widget 'nope'; available: fancy, plain"):
        registry.make("nope")


def test_config_without_name_and_bad_spec_type():
    registry = make_registry()
    with pytest.raises(RegistryError, match="no 'name' key"):
        registry.make({"size": 2})
    with pytest.raises(TypeError, match="name or a mapping"):
        registry.make(42)


def test_unexpected_keyword_names_the_accepted_options():
    with pytest.raises(TypeError, match=r"widget 'plain': .*'weight'.*; it accepts: size, colour; given: weight"):
        make_registry().make({"name": "plain", "weight": 2})


@pytest.fixture
def third_party_controller(tmp_path):
    """A tiny installed distribution that declares a controller under the ``dom.controllers`` group."""
    (tmp_path / "my_ctrl.py").write_text(
        textwrap.dedent(
            """
            import numpy as np
            from control_plugins import Controller

            class Wiggle(Controller):
                def __init__(self, amplitude=0.01):
                    self.amplitude = amplitude

                def compute(self, obs):
                    return np.full(12, self.amplitude)
            """
        )
    )
    info = tmp_path / "my_ctrl-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my-ctrl\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[dom.controllers]\nwiggle = my_ctrl:Wiggle\n")
    return tmp_path


def test_entry_point_plugin_is_discovered_by_the_real_registry(third_party_controller):
    """A fresh interpreter with the distribution on its path finds and runs the third-party controller."""
    code = textwrap.dedent(
        """
        import numpy as np
        import control_plugins
        from control_plugins import ControlObservation
        print(",".join(control_plugins.available()))
        ctrl = control_plugins.make({"name": "wiggle", "amplitude": 0.02})
        obs = ControlObservation(t=0.0, dt=0.1, q=np.zeros(12), p=np.zeros(3), p_star=np.ones(3))
        print(ctrl.act(obs)[0])
        """
    )
    env = {"PYTHONPATH": str(third_party_controller)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    names, first = out.stdout.split()
    assert "wiggle" in names.split(",") and "hold" in names.split(",")
    assert float(first) == pytest.approx(0.02)


def test_entry_point_name_clashing_with_builtin_is_rejected(third_party_controller):
    (third_party_controller / "my_ctrl-0.1.dist-info" / "entry_points.txt").write_text(
        "[dom.controllers]\nhold = my_ctrl:Wiggle\n"
    )
    code = "import control_plugins; control_plugins.available()"
    env = {"PYTHONPATH": str(third_party_controller)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode != 0
    assert "'hold' is registered twice (again by entry point 'my_ctrl:Wiggle')" in out.stderr
