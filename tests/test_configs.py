"""Every combination of config groups composes, builds its plugins, and bad overrides name the valid choices."""

import itertools
import re
import subprocess
import sys

import gymnasium as gym
import mani_skill.envs  # noqa: F401  (registers the stock envs the smoke task uses)
import pytest
import yaml
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException, MissingConfigException
from omegaconf import OmegaConf

import control_plugins
import dom_tasks.envs  # noqa: F401  (registers the sponge tasks)
import perception
from dom_experiments.config import (
    CONFIG_DIR,
    EXPERIMENT,
    GROUPS,
    group_config,
    group_options,
    register_resolvers,
    task_name,
)
from dom_experiments.config import compose_experiment as resolved_experiment
from dom_experiments.loop.runner import check_resume, config_differences

register_resolvers()
SIZES = group_options("perception_sizes")


def sized(option: str) -> bool:
    """Whether perception ``option`` takes a size (``perception_sizes@perception=<size>``): its defaults list
    selects one."""
    defaults = yaml.safe_load((CONFIG_DIR / "perception" / f"{option}.yaml").read_text())["defaults"]
    return any(isinstance(entry, dict) and "/perception_sizes@_here_" in entry for entry in defaults)


PERCEPTIONS = [f"{option}@{size}" if sized(option) else option for option in group_options("perception")
               for size in (SIZES if sized(option) else [None])]
"""Every perception option, a sized one at each size of configs/perception_sizes/ (``keygrid@fast``)."""
COMBINATIONS = list(itertools.product(group_options("task"), PERCEPTIONS, group_options("controller")))


def perception_overrides(choice: str) -> list[str]:
    """The overrides of a :data:`PERCEPTIONS` entry."""
    option, _, size = choice.partition("@")
    return [f"perception={option}", *([f"perception_sizes@perception={size}"] if size else [])]


@pytest.fixture
def compose_experiment():
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        yield lambda overrides=(), **kw: compose(EXPERIMENT, overrides=list(overrides), **kw)


def test_every_group_has_options():
    for group in GROUPS:
        assert group_options(group), f"configs/{group}/ is empty"
    assert SIZES == ["compact", "fast", "paper"] and sum(map(sized, group_options("perception"))) == 3


@pytest.mark.parametrize(("task", "extractor", "controller"), COMBINATIONS)
def test_combination_composes_and_builds(compose_experiment, task, extractor, controller):
    cfg = compose_experiment([f"task={task}", *perception_overrides(extractor), f"controller={controller}"])
    assert gym.spec(cfg.task.env_id) is not None
    built = perception.make(OmegaConf.to_container(cfg.perception, resolve=True))
    assert isinstance(built, perception.KeypointExtractor)
    built = control_plugins.make(OmegaConf.to_container(cfg.controller, resolve=True))
    assert isinstance(built, control_plugins.Controller)


def test_option_names_match_plugin_names(compose_experiment):
    for group, registry in (("perception", perception), ("controller", control_plugins)):
        for option in group_options(group):
            name = compose_experiment([f"{group}={option}"])[group].name
            assert name in registry.available(), f"configs/{group}/{option}.yaml names unknown plugin {name!r}"


def test_unknown_option_lists_the_valid_ones(compose_experiment):
    with pytest.raises(MissingConfigException) as err:
        compose_experiment(["controller=nope"])
    assert "Available options in 'controller'" in str(err.value)
    for option in group_options("controller"):
        assert option in str(err.value)


def test_group_config_composes_one_option_with_its_defaults_list():
    compact = group_config("perception", "keygrid", ["perception_sizes@perception=compact"])
    assert compact["name"] == "keygrid" and [level["centroids"] for level in compact["levels"]] == [512, 128, 32, 8]
    assert isinstance(compact["levels"], list)  # plain containers, not OmegaConf nodes
    with pytest.raises(ValueError, match="no perception config 'nope'; choose from"):
        group_config("perception", "nope")


def test_unknown_key_is_rejected(compose_experiment):
    with pytest.raises(ConfigCompositionException, match="Could not override 'task.nope'"):
        compose_experiment(["task.nope=1"])


def test_run_directories_differ_between_runs_started_together():
    """Two processes composing at the same moment get different run directories (nothing is overwritten)."""
    code = (
        "from hydra import compose, initialize_config_dir\n"
        "from dom_experiments.config import CONFIG_DIR, EXPERIMENT, register_resolvers\n"
        "register_resolvers()\n"
        "with initialize_config_dir(str(CONFIG_DIR), version_base='1.3'):\n"
        "    print(compose(EXPERIMENT, return_hydra_config=True).hydra.run.dir)\n"
    )
    runs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True) for _ in range(2)]
    dirs = [run.communicate()[0].strip() for run in runs]
    assert all(d.startswith("runs/") for d in dirs)
    assert dirs[0] != dirs[1]


def test_a_task_name_is_found_from_its_env_id():
    assert task_name("DOM-SquareGrab-v1") == "square_grab"
    with pytest.raises(ValueError, match="no configs/task option has env_id 'DOM-Nope-v1'"):
        task_name("DOM-Nope-v1")


PIPELINE = ["perception=keygrid", "perception_sizes@perception=fast",
            "perception.weights=models/perception/keygrid_fast_fixed_pixels_${task.name}.pt", "filter=kalman",
            "calibration.hold_steps=5", "cloud_sampling=fixed_pixels", "cloud_resamples=1"]
"""The overrides of the Key-Grid pipeline the keygrid presets name (the studies copied them before)."""
PRESETS = {
    "keygrid": PIPELINE + ["controller.damping=0.05", "controller.kz=1e-4", "controller.prediction_step=0.5"],
    "keygrid_paper_ppc": PIPELINE,
    "keygrid_gmlc": PIPELINE + ["controller=gmlc"],
    "keygrid_gdoom": PIPELINE + ["controller=gdoom"],
    "oracle": [],
    "oracle_exact": ["controller.jacobian=exact"],
    "oracle_gmlc": ["controller=gmlc"],
    "oracle_rl": ["controller=rl", "controller.checkpoint=models/rl/${task.name}/policy"],
    "keygrid_rl": PIPELINE + ["controller=rl", "controller.checkpoint=models/rl/${task.name}/policy"],
    "keygrid_exact": PIPELINE + ["controller.damping=0.05", "controller.kz=1e-4", "controller.prediction_step=0.5",
                                 "controller.jacobian=exact"],
}


@pytest.mark.parametrize("task", ["slit_open", "square_grab", "letter_shape"])
@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_a_preset_is_the_experiment_of_its_overrides_and_names_itself(preset, task):
    """Each preset of configs/experiment/ composes exactly as its override list on the default experiment (the
    controller keeps the task's bounds column), and records its name (its label)."""
    named = resolved_experiment([f"experiment={preset}", f"task={task}"])
    spelled = resolved_experiment([*PRESETS[preset], f"task={task}"])
    assert config_differences(named, spelled) == ["preset"] and named["preset"] == preset
    assert sorted(p.stem for p in (CONFIG_DIR / "experiment").glob("*.yaml")) == sorted(PRESETS)


def test_perception_is_one_config_per_family_whose_size_and_model_are_options():
    """No perception config exists only to change a size or the weights: each option is its plugin
    (``perception=<family>``), the size ``perception_sizes@perception=<size>``, the model
    ``perception.model=<name>``."""
    for option in group_options("perception"):
        assert group_config("perception", option)["name"] == option
    assert len(group_options("perception")) <= 8


def test_ppc_is_one_config_whose_variants_are_options():
    """No controller config or plugin exists only to change a default: the composite step and the conditioning are
    options of ``controller=ppc`` (built with them by the keygrid preset)."""
    assert not list((CONFIG_DIR / "controller").glob("ppc_*.yaml"))
    assert not [name for name in control_plugins.available() if name.startswith("ppc_")]
    built = control_plugins.make(resolved_experiment(["experiment=keygrid"])["controller"])
    assert type(built).__name__ == "PPCController"
    assert (built.damping, built.kz, built.prediction_step) == (0.05, 1e-4, 0.5)


@pytest.mark.parametrize("group, registry", [("controller", control_plugins.CONTROLLERS),
                                             ("perception", perception.EXTRACTORS)])
def test_a_plugin_yaml_holds_only_what_differs_from_its_plugins_signature(group, registry):
    """A default lives once, in the plugin's signature: no value in configs/controller/ or configs/perception/
    equals it (the typed schema of the signature, schema/<group>/<name>, gives the rest), and the composed config
    has every argument."""
    from dom_experiments.config.plugin_schema import schema_defaults

    for path in sorted((CONFIG_DIR / group).glob("*.yaml")):
        raw = yaml.safe_load(path.read_text())
        assert raw["defaults"][0] == f"/schema/{group}/{path.stem}@_here_", path.name
        defaults = schema_defaults(path.stem, registry.get(path.stem))
        retyped = {k: v for k, v in raw.items() if k != "defaults" and defaults.get(k, object()) == v}
        assert not retyped, f"{path.name} retypes its signature's defaults: {retyped}"
        composed = resolved_experiment([f"{group}={path.stem}"])[group]
        assert set(composed) == set(defaults), path.name


@pytest.mark.parametrize("choice", [choice for choice in PERCEPTIONS if "@" in choice])
def test_a_size_holds_only_what_differs_from_the_network_s_signature(choice):
    """``perception_sizes@perception=<size>`` sets network arguments of the family (its encoder, shared, and the
    family's decoder), each unlike the signature's default: ``paper`` sets none."""
    from dom_experiments.config.plugin_schema import schema_defaults

    family, _, size = choice.partition("@")
    defaults = schema_defaults(family, perception.EXTRACTORS.get(family))
    composed = resolved_experiment(perception_overrides(choice))["perception"]
    changed = {key for key, value in composed.items() if value != defaults[key]}
    decoder = {"edge_mlp", "decoder", "reconstruction_mlp"} & set(defaults)
    network = set() if size == "paper" else {"levels", "propagation", "head", *decoder}
    assert changed == network, choice  # weights: null, the default, without a model


@pytest.mark.parametrize("override, message", [
    ("controller.k1=fast", r"Value 'fast' of type 'str' could not be converted to Float\n    full_key: controller.k1"),
    ("controller.num_centres=2.5", r"could not be converted to Integer\n    full_key: controller.num_centres"),
    ("controller.start_outside=[1]", "full_key: controller.start_outside"),
    ("controller.nope=1", "Could not override 'controller.nope'"),
])
def test_a_wrong_type_or_unknown_controller_key_is_refused_at_composition_naming_it(override, message):
    with pytest.raises(ConfigCompositionException) as refused:
        resolved_experiment([override])
    assert re.search(message, f"{refused.value}\n{refused.value.__cause__}")


@pytest.mark.parametrize("overrides, message", [
    (["perception=keygrid", "perception.nu=wide"], r"could not be converted to Float\n    full_key: perception.nu"),
    (["perception=keygrid", "perception.nope=1"], "Key 'nope' not in 'KeyGridExtractorSchema'"),
    (["perception=keygrid", "perception_sizes@perception=huge"],
     "Could not find 'perception_sizes/huge'\n\nAvailable options in 'perception_sizes':\n\tcompact\n\tfast\n\tpaper"),
    (["perception=oracle", "perception_sizes@perception=fast"],
     "Could not override 'perception_sizes@perception'. No match in the defaults list"),
])
def test_a_wrong_perception_key_type_or_size_is_refused_at_composition_naming_it(overrides, message):
    with pytest.raises((ConfigCompositionException, MissingConfigException)) as refused:
        resolved_experiment(overrides)
    assert re.search(message, f"{refused.value}\n{refused.value.__cause__}")


def test_a_run_recorded_before_a_key_existed_still_resumes(tmp_path):
    """Keys added since (preset, force_contract, controller arguments the YAML did not list) at the value the old
    run ran at are no difference; another value is."""
    cfg = {k: v for k, v in resolved_experiment(["controller=gmlc"]).items() if k != "resume"}
    old = {k: v for k, v in cfg.items() if k not in ("preset", "force_contract")}
    old["controller"] = {k: v for k, v in cfg["controller"].items() if k != "damping"}  # gmlc.yaml lacked it
    (tmp_path / "experiment.yaml").write_text(yaml.safe_dump(old))
    check_resume(cfg, tmp_path)
    with pytest.raises(ValueError, match=r"controller.damping: '\(absent\)' -> 0.05"):
        check_resume({**cfg, "controller": {**cfg["controller"], "damping": 0.05}}, tmp_path)
    keygrid = {k: v for k, v in resolved_experiment(["experiment=keygrid"]).items() if k != "resume"}
    old = {**keygrid, "perception": {k: v for k, v in keygrid["perception"].items() if k not in ("nu", "grid_shape")}}
    (tmp_path / "experiment.yaml").write_text(yaml.safe_dump(old))  # keygrid_fast_fixed_pixels.yaml lacked them
    check_resume(keygrid, tmp_path)
