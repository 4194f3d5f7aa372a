"""Typed configs of the experiment and of every tool: each YAML is based on its schema and holds only what differs
from it; a wrong type or an unknown key is refused at composition, naming it; the experiment's root is checked at
the door (Hydra types nested nodes only)."""

from __future__ import annotations

import re
from typing import Any

import pytest
import yaml
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from dom_experiments.collection.schema import CollectToolSchema
from dom_experiments.config import CONFIG_DIR, compose_experiment, register_resolvers
from dom_experiments.config.perception_training_schema import TrainPerceptionToolSchema
from dom_experiments.config.plugin_schema import refuse_unknown_keys
from dom_experiments.loop.runner import check_settings
from dom_experiments.loop.schema import FILTER_SCHEMAS, ExperimentSchema
from dom_experiments.rl_training.schema import TrainRLToolSchema
from dom_experiments.study.schema import StudyToolSchema

register_resolvers()
TOOLS = {  # config -> (its schema, its ConfigStore path, overrides it needs to compose)
    "experiment": (ExperimentSchema, "/schema/experiment@_here_", []),
    "study": (StudyToolSchema, "/schema/tool/study@_here_", ["study=tiny"]),
    "collect": (CollectToolSchema, "/schema/tool/collect@_here_", []),
    "train_perception": (TrainPerceptionToolSchema, "/schema/tool/train_perception@_here_", ["dataset=x.npz"]),
    "train_rl": (TrainRLToolSchema, "/schema/tool/train_rl@_here_", []),
}


def compose_tool(config: str, overrides: list[str]) -> dict[str, Any]:
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        return OmegaConf.to_container(compose(config, overrides=overrides), resolve=False)


def same_as_default(raw: Any, default: Any, key: str = "") -> list[str]:
    """Keys of a YAML's ``raw`` values equal to the schema's ``default`` (nested mappings compared key by key)."""
    if isinstance(raw, dict) and isinstance(default, dict):
        return [found for k, v in raw.items() if k in default for found in same_as_default(v, default[k], f"{key}{k}.")]
    return [key.rstrip(".")] if raw == default else []


@pytest.mark.parametrize("config", TOOLS)
def test_a_tool_config_is_its_schema_and_only_what_differs(config):
    schema, stored, overrides = TOOLS[config]
    raw = yaml.safe_load((CONFIG_DIR / f"{config}.yaml").read_text())
    assert raw["defaults"][0] == stored
    defaults = OmegaConf.to_container(OmegaConf.structured(schema), resolve=False)
    body = {k: v for k, v in raw.items() if k not in ("defaults", "hydra")}
    assert same_as_default(body, defaults) == []
    composed = compose_tool(config, overrides)
    assert set(composed) == set(defaults)  # every key of the schema, none beside it


@pytest.mark.parametrize("name", sorted(FILTER_SCHEMAS))
def test_a_filter_config_is_its_schema_and_only_what_differs(name):
    raw = yaml.safe_load((CONFIG_DIR / "filter" / f"{name}.yaml").read_text())
    assert raw["defaults"][0] == f"/schema/filter/{name}@_here_"
    defaults = OmegaConf.to_container(OmegaConf.structured(FILTER_SCHEMAS[name]))
    assert same_as_default({k: v for k, v in raw.items() if k not in ("defaults", "name")}, defaults) == []
    assert compose_experiment([f"filter={name}"])["filter"] == defaults


@pytest.mark.parametrize("config, override, message", [
    ("experiment", "trials=many", r"'many' of type 'str' could not be converted to Integer\n    full_key: trials"),
    ("experiment", "seed=abc", r"'abc' of type 'str' could not be converted to Integer\n    full_key: seed"),
    ("experiment", "calibration.samples=1.5", "full_key: calibration.samples"),
    ("experiment", "task.nope=1", "full_key: task.nope"),
    ("experiment", "filter.weight=0.5", "Key 'weight' not in 'NoneFilterSchema'"),
    ("study", "study.workers=two", r"could not be converted to Integer\n    full_key: study.workers"),
    ("study", "study.nope=1", "Key 'nope' not in 'StudyNodeSchema'"),
    ("collect", "num_points=many", r"could not be converted to Integer\n    full_key: num_points"),
    ("collect", "sets.train.nope=1", "Key 'nope' not in 'SetSchema'"),
    ("collect", "cloud.voxel=fine", r"could not be converted to Float\n    full_key: cloud.voxel"),
    ("train_perception", "train.steps=many", r"could not be converted to Integer\n    full_key: train.steps"),
    ("train_perception", "train.nope=1", "Key 'nope' not in 'TrainSchema'"),
    ("train_rl", "n_envs=many", r"could not be converted to Integer\n    full_key: n_envs"),
    ("train_rl", "eval.nope=1", "Key 'nope' not in 'EvalSchema'"),
])
def test_a_wrong_type_or_unknown_key_of_a_tool_is_refused_at_composition_naming_it(config, override, message):
    with pytest.raises(ConfigCompositionException) as refused:
        compose_tool(config, [*TOOLS[config][2], override])
    assert re.search(message, f"{refused.value}\n{refused.value.__cause__}")


@pytest.mark.parametrize("config, append, message", [
    ("experiment", "+nope=1", r"the experiment has no key nope \(it takes task, perception, controller, filter, "),
    ("experiment", "+task.nope=1", r"no key task.nope \(it takes name, env_id, env_kwargs, duration_s, ppc_bounds\)"),
    ("experiment", "+calibration.nope=1", r"no key calibration.nope \(it takes samples, hold_steps\)"),
    ("study", "+study.nope=1", r"no key study.nope \(it takes name, axes, seeds, seed, overrides, tune, tuned, "),
    ("collect", "+sets.train.nope=1", r"no key sets.train.nope \(it takes episodes, steps, motion, sequences\)"),
    ("train_perception", "+train.nope=1", r"no key train.nope \(it takes steps, batch_size, "),
    ("train_rl", "+eval.nope=1", r"no key eval.nope \(it takes every, episodes, deterministic\)"),
])
def test_an_appended_key_hydra_lets_through_is_refused_at_the_door_naming_what_is_allowed(config, append, message):
    """Hydra's ``+key=value`` goes into a typed node unchecked, and a config's root is never typed (its own
    ``hydra`` node lives there): the door (:func:`refuse_unknown_keys`, run by each tool before anything is
    written; for the experiment :func:`check_settings`) names the key and what its node takes."""
    schema, _, overrides = TOOLS[config]
    cfg = compose_tool(config, [*overrides, append])
    with pytest.raises(ValueError, match=message):
        refuse_unknown_keys(cfg, schema, "the experiment" if config == "experiment" else config)
    assert refuse_unknown_keys(compose_tool(config, overrides), schema, config) is None


def test_the_experiment_door_refuses_an_appended_key_before_anything_is_built():
    with pytest.raises(ValueError, match=r"the experiment has no key nope \(it takes task, "):
        check_settings(compose_experiment(["+nope=1"]))
