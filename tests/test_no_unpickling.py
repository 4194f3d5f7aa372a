"""No dom loader unpickles (issue 31): a file planted with code that runs when unpickled, in every checkpoint and
data format dom reads, is refused with a clear error naming it, and the code never runs; and nothing in dom's
packages or tools reintroduces a loader that would run it (pickle.load, cloudpickle, weights_only=False,
allow_pickle=True, SB3's zip loaders)."""

from __future__ import annotations

import ast
import base64
import importlib.util
import io
import json
import pathlib
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from tiny_rl import tiny_checkpoint, tiny_model

import control_plugins
import dom_tasks.envs  # noqa: F401  (registers the tasks: rescore reads the task's success threshold)
from control_plugins.gdoom.dynamics import KeypointGraphDynamics
from control_plugins.gdoom.motion_data import MotionSequences
from control_plugins.rl.checkpoint import NORMALIZATION, REPLAY_BUFFER, WEIGHTS, load_checkpoint, restore_training
from dom_experiments.analysis.path_consistency import load_recording
from dom_experiments.collection.episodes import EpisodeRecord
from dom_experiments.loop.runner import rescore
from perception.common.dataset import CloudDataset
from perception.common.learned import LearnedExtractor
from perception.common.training import TrainConfig, train

ROOT = Path(__file__).resolve().parents[1]
SENTINEL_NAME = "code_ran"


class Planted:
    """Unpickling this creates ``path``: proof that a loader ran code from a file."""

    def __init__(self, path: Path):
        self.path = str(path)

    def __reduce__(self):
        return pathlib.Path.touch, (pathlib.Path(self.path),)


@pytest.fixture
def sentinel(tmp_path):
    """The file the planted code would create; checked absent after the test."""
    path = tmp_path / SENTINEL_NAME
    yield path
    assert not path.exists(), "a loader unpickled the planted file: its code ran"


def plant_torch(path: Path, sentinel: Path, around=lambda planted: {"format": "x", "state_dict": planted}) -> Path:
    torch.save(around(Planted(sentinel)), path)
    return path


def plant_pickle(path: Path, sentinel: Path) -> Path:
    path.write_bytes(pickle.dumps(Planted(sentinel)))
    return path


def plant_npz(path: Path, sentinel: Path, **plain: np.ndarray) -> Path:
    """An ``.npz`` whose arrays are ``plain`` plus one of objects holding the planted code (``np.savez`` pickles
    object arrays)."""
    np.savez(path, **plain, planted=np.array([Planted(sentinel)], dtype=object))
    return path


def test_the_planted_code_runs_when_unpickled(tmp_path, sentinel):
    """The test's own check: the planted files do run code under an unsafe loader."""
    with open(plant_pickle(tmp_path / "x.pkl", sentinel), "rb") as f:
        pickle.load(f)  # noqa: S301  (on purpose: the planted file works)
    assert sentinel.exists()
    sentinel.unlink()
    torch.load(plant_torch(tmp_path / "x.pt", sentinel), weights_only=False)  # noqa: S614
    assert sentinel.exists()
    sentinel.unlink()


def test_a_perception_extractor_checkpoint(tmp_path, sentinel):
    path = plant_torch(tmp_path / "extractor.pt", sentinel)
    with pytest.raises(ValueError, match=rf"not a dom checkpoint: {path}: .*objects"):
        LearnedExtractor.load(path)


def test_a_perception_training_checkpoint(tmp_path, sentinel):
    extractor = LearnedExtractor.load(ROOT / "models" / "perception" / "keygrid_fast_slit_open.pt")
    plant_torch(tmp_path / "checkpoint.pt", sentinel, around=lambda planted: {"identity": planted})
    clouds = np.random.default_rng(0).normal(scale=0.03, size=(4, 64, 3)).astype(np.float32)
    with pytest.raises(ValueError, match=rf"{tmp_path / 'checkpoint.pt'} is not a training checkpoint: .*objects"):
        train(extractor, clouds, TrainConfig(steps=1, batch_size=2, progress=False), tmp_path)


def test_a_gdoom_model(tmp_path, sentinel):
    path = plant_torch(tmp_path / "gdoom.pt", sentinel)
    with pytest.raises(ValueError, match=rf"{path} is not a dom.graph_dynamics.v1 checkpoint: .*objects"):
        KeypointGraphDynamics.load(path)
    with pytest.raises(ValueError, match=rf"{path} is not a dom.graph_dynamics.v1 checkpoint"):
        control_plugins.make({"name": "gdoom", "checkpoint": str(path)}).prepare()


@pytest.fixture(scope="module")
def rl_dir(tmp_path_factory):
    return tiny_checkpoint(tmp_path_factory.mktemp("rl") / "ckpt", "sac", replay_buffer=True)


def copy_of(directory: Path, tmp_path: Path) -> Path:
    shutil.copytree(directory, tmp_path / directory.name)
    return tmp_path / directory.name


def test_rl_weights(rl_dir, tmp_path, sentinel):
    directory = copy_of(rl_dir, tmp_path)
    plant_torch(directory / WEIGHTS, sentinel)
    with pytest.raises(ValueError, match=rf"{directory / WEIGHTS}: .*objects"):
        load_checkpoint(directory)
    with pytest.raises(ValueError, match=rf"{directory / WEIGHTS}: .*objects"):
        control_plugins.make({"name": "rl", "checkpoint": str(directory)}).prepare()


@pytest.mark.parametrize("planting", ["object_array", "pickle_file"])
def test_rl_normalization(rl_dir, tmp_path, sentinel, planting):
    directory = copy_of(rl_dir, tmp_path)
    if planting == "object_array":
        plant_npz(directory / NORMALIZATION, sentinel, obs_mean=np.zeros(50))
    else:
        plant_pickle(directory / NORMALIZATION, sentinel)
    with pytest.raises(ValueError, match=rf"{directory / NORMALIZATION} does not load .*pickled"):
        load_checkpoint(directory)


def test_rl_replay_buffer(rl_dir, tmp_path, sentinel):
    directory = copy_of(rl_dir, tmp_path)
    plant_npz(directory / REPLAY_BUFFER, sentinel, pos=np.array(3))
    model, venv = tiny_model("sac")
    with pytest.raises(ValueError, match=rf"{directory / REPLAY_BUFFER} does not load .*pickled"):
        restore_training(directory, model, venv)


def test_an_old_format_rl_checkpoint(tmp_path, sentinel):
    """SB3's model.zip keeps objects as cloudpickle in its ``data`` JSON; vecnormalize.pkl is a pickle."""
    directory = tmp_path / "best"
    directory.mkdir()
    serialized = base64.b64encode(pickle.dumps(Planted(sentinel))).decode()
    payload = {"policy_class": {":type:": "<class 'type'>", ":serialized:": serialized}}
    with zipfile.ZipFile(directory / "model.zip", "w") as archive:
        archive.writestr("data", json.dumps(payload))
    plant_pickle(directory / "vecnormalize.pkl", sentinel)
    (directory / "policy.json").write_text(json.dumps({"algo": "ppo", "num_timesteps": 1, "speed_limit": 0.03,
                                                       "observation_size": 50, "env_id": "x", "perception": "oracle"}))
    with pytest.raises(ValueError, match=rf"{directory} is an RL checkpoint in the old format .*--trust-pickle"):
        load_checkpoint(directory)
    with pytest.raises(ValueError, match="old format"):
        control_plugins.make({"name": "rl", "checkpoint": str(directory)}).prepare()
    from dom_experiments.rl_training.training import latest_checkpoint

    (tmp_path / "run" / "checkpoints").mkdir(parents=True)
    directory.rename(tmp_path / "run" / "checkpoints" / "step_000000001")
    with pytest.raises(ValueError, match="old format"):
        latest_checkpoint(tmp_path / "run")


def test_a_perception_dataset(tmp_path, sentinel):
    path = plant_npz(tmp_path / "train.npz", sentinel, clouds=np.zeros((2, 4, 3)), material_points=np.zeros((2, 4, 3)))
    with pytest.raises(ValueError, match=rf"{path} does not load .*pickled"):
        CloudDataset.load(path)


def test_motion_data(tmp_path, sentinel):
    path = plant_npz(tmp_path / "motions.npz", sentinel, q=np.zeros((1, 2, 12)))
    with pytest.raises(ValueError, match=rf"{path} does not load .*pickled"):
        MotionSequences.load(path)


def test_a_collection_episode(tmp_path, sentinel):
    path = plant_npz(tmp_path / "episode_000.npz", sentinel, q=np.zeros((3, 12)))
    with pytest.raises(ValueError, match=rf"{path} does not load .*pickled"):
        EpisodeRecord.load(path)


def test_a_trial_log_read_by_rescore(tmp_path, sentinel):
    run_dir = tmp_path / "run"
    trial = run_dir / "trial_000_seed7"
    trial.mkdir(parents=True)
    (run_dir / "experiment.yaml").write_text(yaml.safe_dump({"task": {"env_id": "DOM-SlitOpen-v1"}}))
    plant_npz(trial / "log.npz", sentinel, t=np.zeros(3))
    with pytest.raises(ValueError, match=rf"{trial / 'log.npz'} does not load .*"):
        rescore(run_dir)


@pytest.mark.parametrize("planting", ["object_array", "pickle_file"])
def test_a_path_consistency_recording(tmp_path, sentinel, planting):
    path = tmp_path / "recording.npz"
    if planting == "object_array":
        plant_npz(path, sentinel, a0=np.zeros(3))
    else:
        plant_pickle(path, sentinel)  # the old --recording format
    with pytest.raises(ValueError, match=rf"{path} does not load .*pickled"):
        load_recording(path)


def test_device_results_received_from_the_cuda_machine(tmp_path, sentinel, monkeypatch):
    spec = importlib.util.spec_from_file_location("device_jobs", ROOT / "tools" / "device" / "jobs.py")
    jobs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(jobs)
    monkeypatch.setattr(jobs, "OUT", tmp_path / "device")
    buffer = io.BytesIO()
    torch.save({"job": {"state_dict": Planted(sentinel)}}, buffer)
    (tmp_path / "keygrid.pt.0").write_bytes(buffer.getvalue())
    with pytest.raises(SystemExit, match=r"keygrid: parts .*keygrid\.pt\.0: not a checkpoint of tensors"):
        jobs.receive([tmp_path])


# --- the static check ---------------------------------------------------------------------------------------------

SOURCES = ("dom_tasks", "perception", "control_plugins", "dom_experiments", "hydra_plugins", "tools")
TRUSTED = {"tools/convert_rl_checkpoint.py": "the one-time converter of old RL checkpoints, behind --trust-pickle"}
"""Files allowed to unpickle, and why."""
UNSAFE_MODULES = {"cloudpickle", "dill", "joblib", "shelve", "marshal", "_pickle"}
"""Modules one imports to unpickle (``pickle`` itself is allowed for ``pickle.UnpicklingError``; its loaders are
not)."""
PICKLE_LOADERS = {"load", "loads", "Unpickler"}
UNSAFE_LOADS = {"load_from_zip_file", "load_replay_buffer"}
"""SB3's zip and replay-buffer loaders: they unpickle."""


def python_files() -> list[Path]:
    return sorted(p for package in SOURCES for p in (ROOT / package).rglob("*.py") if "__pycache__" not in p.parts)


def unsafe_calls(path: Path) -> list[str]:
    """``line: what`` for each way ``path`` could unpickle: importing pickle-like modules or pickle's loaders,
    ``pickle.load``/``loads``/``Unpickler``, ``torch.load`` without ``weights_only=True``, ``np.load`` with
    ``allow_pickle`` not False, SB3's ``<Algo>.load`` / ``VecNormalize.load`` / zip and replay-buffer loaders,
    ``yaml.load`` / ``unsafe_load`` / ``full_load``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [f"{node.lineno}: import {a.name}" for a in node.names if a.name.split(".")[0] in UNSAFE_MODULES]
        if isinstance(node, ast.ImportFrom):
            module = (node.module or "").split(".")[0]
            if module in UNSAFE_MODULES or (module == "pickle" and {a.name for a in node.names} & PICKLE_LOADERS):
                found.append(f"{node.lineno}: from {node.module} import ...")
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
        owner = ast.unparse(func.value) if isinstance(func, ast.Attribute) else ""
        keywords = {k.arg: k.value for k in node.keywords}
        if name in PICKLE_LOADERS and owner in ("pickle", "_pickle"):
            found.append(f"{node.lineno}: {owner}.{name}")
        elif name == "load" and owner in ("torch", "th"):
            value = keywords.get("weights_only")
            if not (isinstance(value, ast.Constant) and value.value is True):
                found.append(f"{node.lineno}: torch.load without weights_only=True")
        elif name == "load" and owner in ("np", "numpy"):
            value = keywords.get("allow_pickle")
            if value is not None and not (isinstance(value, ast.Constant) and value.value is False):
                found.append(f"{node.lineno}: np.load with allow_pickle={ast.unparse(value)}")
        elif name in UNSAFE_LOADS and isinstance(func, ast.Attribute) or name == "load_from_zip_file":
            found.append(f"{node.lineno}: {ast.unparse(func)}")
        elif name == "load" and (owner in ("PPO", "SAC", "A2C", "TD3", "DDPG", "DQN", "VecNormalize")
                                 or owner.startswith("ALGORITHMS")):
            found.append(f"{node.lineno}: {owner}.load (SB3 unpickles)")
        elif name in ("load", "unsafe_load", "full_load") and owner == "yaml":
            found.append(f"{node.lineno}: yaml.{name}")
    return sorted(found, key=lambda line: int(line.split(":")[0]))


def test_no_module_of_dom_can_unpickle():
    problems = {str(path.relative_to(ROOT)): calls for path in python_files()
                if (calls := unsafe_calls(path)) and str(path.relative_to(ROOT)) not in TRUSTED}
    assert not problems, f"ways to unpickle (a file can then run code): {problems}"
    text = "\n".join(p.read_text() for p in python_files() if str(p.relative_to(ROOT)) not in TRUSTED)
    for needle in ("weights_only=False", "allow_pickle=True", "cloudpickle", "pickle.load"):
        assert needle not in text, f"{needle!r} appears in dom's sources"


def test_the_static_check_sees_each_way_to_unpickle(tmp_path):
    path = tmp_path / "bad.py"
    path.write_text("import cloudpickle\nimport torch, numpy as np, yaml, pickle\nfrom stable_baselines3 import PPO\n"
                    "torch.load('a')\ntorch.load('a', weights_only=False)\nnp.load('a', allow_pickle=True)\n"
                    "PPO.load('m.zip')\nALGORITHMS[algo].load('m.zip')\nmodel.load_replay_buffer('r.pkl')\n"
                    "yaml.load(text)\npickle.loads(b'')\nfrom pickle import Unpickler\n"
                    "torch.load('a', weights_only=True)\nnp.load('a')\nnp.load('a', allow_pickle=False)\n"
                    "error = pickle.UnpicklingError\nyaml.safe_load(text)\n")
    assert [int(line.split(":")[0]) for line in unsafe_calls(path)] == [1, 4, 5, 6, 7, 8, 9, 10, 11, 12]
    assert all((ROOT / name).is_file() for name in TRUSTED)
