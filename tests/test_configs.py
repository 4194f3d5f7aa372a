"""Every combination of config groups composes, builds its plugins, and bad overrides name the valid choices."""

import itertools
import subprocess
import sys

import gymnasium as gym
import mani_skill.envs  # noqa: F401  (registers the stock envs the smoke task uses)
import pytest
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

register_resolvers()
COMBINATIONS = list(itertools.product(*(group_options(g) for g in GROUPS)))


@pytest.fixture
def compose_experiment():
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        yield lambda overrides=(), **kw: compose(EXPERIMENT, overrides=list(overrides), **kw)


def test_every_group_has_options():
    for group in GROUPS:
        assert group_options(group), f"configs/{group}/ is empty"


@pytest.mark.parametrize(("task", "extractor", "controller"), COMBINATIONS)
def test_combination_composes_and_builds(compose_experiment, task, extractor, controller):
    cfg = compose_experiment([f"task={task}", f"perception={extractor}", f"controller={controller}"])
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
    compact = group_config("perception", "keygrid_compact")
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


def test_ppc_variants_change_only_what_they_name_and_keep_the_tasks_bounds():
    """ppc_composite, ppc_conditioned and ppc_composite_conditioned compose configs/controller/ppc.yaml: the task's
    bounds column, the paper's constants, and only their own keys changed."""
    for task, column in (("slit_open", "task_a"), ("square_grab", "task_b"), ("letter_shape", "task_c")):
        paper = group_config("controller", "ppc", [f"task={task}"])
        variants = {option: group_config("controller", option, [f"task={task}"])
                    for option in ("ppc_composite", "ppc_conditioned", "ppc_composite_conditioned")}
        changed = {option: {k for k in config if config[k] != paper[k]} for option, config in variants.items()}
        assert paper["bounds"] == column and all(config["bounds"] == column for config in variants.values())
        assert changed == {"ppc_composite": {"name", "prediction_step"}, "ppc_conditioned": {"damping", "kz"},
                           "ppc_composite_conditioned": {"name", "prediction_step", "damping", "kz"}}
    built = control_plugins.make(variants["ppc_composite_conditioned"])
    assert type(built).__name__ == "CompositePPCController"
    assert (built.damping, built.kz, built.prediction_step) == (0.05, 1e-4, 0.5)
