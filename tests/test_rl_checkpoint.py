"""The RL checkpoint format without a simulator: SAC's round trip, a bad file in a checkpoint directory named at the
``rl`` controller's ``prepare()``, old pickled checkpoints refused, and their one-time converter."""

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from tiny_rl import OBSERVATIONS, SPEED, tiny_checkpoint, tiny_model

import control_plugins
from control_plugins.rl.checkpoint import (
    NORMALIZATION,
    REPLAY_BUFFER,
    WEIGHTS,
    PolicyMetadata,
    load_checkpoint,
    restore_training,
    save_checkpoint,
)

ROOT = Path(__file__).resolve().parents[1]
TOOL = importlib.util.spec_from_file_location("convert_rl_checkpoint", ROOT / "tools" / "convert_rl_checkpoint.py")
convert_rl_checkpoint = sys.modules.setdefault(TOOL.name, importlib.util.module_from_spec(TOOL))
TOOL.loader.exec_module(convert_rl_checkpoint)  # registered first: its dataclass looks its module up

OBS = np.random.default_rng(5).normal(scale=2.0, size=(10, OBSERVATIONS)).astype(np.float32)


@pytest.fixture(scope="module")
def ppo_dir(tmp_path_factory):
    return tiny_checkpoint(tmp_path_factory.mktemp("ppo") / "ckpt")


@pytest.fixture(scope="module")
def old_sac(tmp_path_factory):
    """A SAC checkpoint in the old format (model.zip, vecnormalize.pkl, replay_buffer.pkl, policy.json), the model
    and its VecNormalize."""
    directory = tmp_path_factory.mktemp("old") / "step_000000008"
    directory.mkdir()
    model, venv = tiny_model("sac")
    model.learn(8)
    model.save(directory / "model.zip")
    venv.save(str(directory / "vecnormalize.pkl"))
    model.save_replay_buffer(directory / "replay_buffer.pkl")
    (directory / "policy.json").write_text(json.dumps(dict(algo="sac", num_timesteps=8, speed_limit=SPEED,
                                                           observation_size=OBSERVATIONS, env_id="Tiny-v0",
                                                           perception="oracle")))
    return directory, model, venv


def test_sac_round_trip_acts_the_same_and_restores_its_training_state(tmp_path):
    model, venv = tiny_model("sac")
    model.learn(8)
    metadata = PolicyMetadata("sac", 8, SPEED, OBSERVATIONS, "Tiny-v0", "oracle")
    directory = save_checkpoint(tmp_path / "ckpt", model, venv, metadata, replay_buffer=True)
    loaded = load_checkpoint(directory)
    expected, _ = model.predict(venv.normalize_obs(OBS), deterministic=True)
    np.testing.assert_allclose(np.stack([loaded.action(o) for o in OBS]), expected, atol=1e-6)

    resumed, resumed_venv = tiny_model("sac")
    resumed.learning_rate = 1e-3  # differs from the checkpoint's optimizer state only until restored
    restore_training(directory, resumed, resumed_venv)
    assert resumed.num_timesteps == 8 and resumed.replay_buffer.pos == model.replay_buffer.pos
    np.testing.assert_array_equal(resumed.replay_buffer.observations, model.replay_buffer.observations)
    torch.testing.assert_close(resumed.log_ent_coef, model.log_ent_coef)
    for name, state in model.get_parameters().items():
        if name == "policy":
            for key, value in state.items():
                torch.testing.assert_close(resumed.get_parameters()[name][key], value)
        else:
            assert resumed.get_parameters()[name]["state"].keys() == state["state"].keys(), name


def bad_files(directory):
    """``(name, bytes)`` that are no checkpoint file: garbage, empty, the first half of the real one."""
    data = (directory / WEIGHTS).read_bytes()
    return {"garbage": b"\x00\x01 not a checkpoint \xfe\xff" * 10, "empty": b"", "truncated": data[: len(data) // 2]}


@pytest.mark.parametrize("name", [WEIGHTS, NORMALIZATION, "policy.json"])
@pytest.mark.parametrize("kind", ["garbage", "empty", "truncated", "other_kind"])
def test_a_bad_file_in_a_checkpoint_is_named_at_prepare(ppo_dir, tmp_path, name, kind):
    directory = tmp_path / "ckpt"
    shutil.copytree(ppo_dir, directory)
    if kind == "other_kind":  # a file of the right type holding something else
        if name == WEIGHTS:
            torch.save({"format": "dom.graph_dynamics.v1", "state_dict": {}}, directory / name)
        elif name == NORMALIZATION:
            np.savez(directory / name, weights=np.zeros(3))
        else:
            (directory / name).write_text(json.dumps({"format": "dom-perception", "algo": "ppo"}))
    else:
        source = (directory / name).read_bytes()
        data = bad_files(directory)[kind] if kind != "truncated" else source[: len(source) // 2]
        (directory / name).write_bytes(data)
    controller = control_plugins.make({"name": "rl", "checkpoint": str(directory)})
    with pytest.raises(ValueError, match=rf"{directory / name}\b.*expected"):
        controller.prepare()


def test_a_checkpoint_missing_a_file_is_named(ppo_dir, tmp_path):
    directory = tmp_path / "ckpt"
    shutil.copytree(ppo_dir, directory)
    (directory / NORMALIZATION).unlink()
    with pytest.raises(FileNotFoundError, match=rf"{directory} is not an RL checkpoint directory \(missing "
                                                rf"normalization\.npz\)"):
        control_plugins.make({"name": "rl", "checkpoint": str(directory)}).prepare()


def test_weights_of_another_policy_size_are_named(ppo_dir, tmp_path):
    directory = tmp_path / "ckpt"
    shutil.copytree(ppo_dir, directory)
    meta = json.loads((directory / "policy.json").read_text())
    meta["policy_kwargs"]["net_arch"] = [32]
    (directory / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=rf"{directory / WEIGHTS}: the weights do not fit"):
        load_checkpoint(directory)


def test_a_bad_replay_buffer_is_named_when_resuming(tmp_path):
    directory = tiny_checkpoint(tmp_path / "ckpt", "sac", replay_buffer=True)
    (directory / REPLAY_BUFFER).write_bytes(b"PK\x03\x04 truncated")
    model, venv = tiny_model("sac")
    with pytest.raises(ValueError, match=rf"{directory / REPLAY_BUFFER} does not load"):
        restore_training(directory, model, venv)
    np.savez(directory / REPLAY_BUFFER, observations=np.zeros((3, 1, OBSERVATIONS), np.float32))
    with pytest.raises(ValueError, match=rf"{directory / REPLAY_BUFFER} lacks actions"):
        restore_training(directory, model, venv)


def test_an_old_pickled_checkpoint_is_refused_with_the_command_that_converts_it(old_sac):
    directory = old_sac[0]
    for load in (load_checkpoint, lambda d: control_plugins.make({"name": "rl", "checkpoint": str(d)}).prepare()):
        with pytest.raises(ValueError, match=rf"{directory} is an RL checkpoint in the old format .* "
                                             rf"tools/convert_rl_checkpoint\.py {directory} --trust-pickle"):
            load(directory)


def test_the_converter_needs_trust_then_converts_once_and_never_overwrites(old_sac, tmp_path, capsys):
    source, model, venv = old_sac
    directory = tmp_path / "step_000000008"
    shutil.copytree(source, directory)
    assert convert_rl_checkpoint.main([str(directory)]) == 2
    assert "--trust-pickle" in capsys.readouterr().err and not (directory / WEIGHTS).exists()

    before = {p.name: p.read_bytes() for p in directory.iterdir()}
    assert convert_rl_checkpoint.main([str(directory), "--trust-pickle"]) == 0
    assert {p.name for p in directory.iterdir()} == {*before, WEIGHTS, NORMALIZATION, REPLAY_BUFFER, "policy.v0.json"}
    assert (directory / "policy.v0.json").read_bytes() == before["policy.json"]
    assert all((directory / name).read_bytes() == data for name, data in before.items() if name != "policy.json")
    loaded = load_checkpoint(directory)
    assert loaded.metadata == PolicyMetadata("sac", 8, SPEED, OBSERVATIONS, "Tiny-v0", "oracle")
    expected, _ = model.predict(venv.normalize_obs(OBS), deterministic=True)
    np.testing.assert_allclose(np.stack([loaded.action(o) for o in OBS]), expected, atol=1e-6)
    resumed, resumed_venv = tiny_model("sac")
    restore_training(directory, resumed, resumed_venv)
    np.testing.assert_array_equal(resumed.replay_buffer.actions, model.replay_buffer.actions)

    after = {p.name: p.read_bytes() for p in directory.iterdir()}
    assert convert_rl_checkpoint.main([str(directory), "--trust-pickle"]) == 2
    assert "never overwrites" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in directory.iterdir()} == after
