"""A trained RL policy on disk: one directory of tensors, arrays and JSON that loads without unpickling anything.

Layout of a checkpoint directory (written by :func:`save_checkpoint`; read by :func:`load_checkpoint` for acting and
:func:`restore_training` for resuming)::

    policy.json          format tag and version, algo, num_timesteps, speed_limit (rad/s), observation_size,
                         action_size, env_id, perception, observation (the layout; absent: ``"features"``), the
                         policy's keyword arguments (plain JSON: the policy class is the algo's ``MlpPolicy``), the
                         normalisation settings (norm_obs, norm_reward, clip_obs, clip_reward, gamma, epsilon),
                         n_updates, whether a replay buffer is saved
    policy.pt            ``torch.save`` of plain containers of tensors: the model's state dicts
                         (``model.get_parameters()``: the policy and its optimizer(s)) and the torch variables SB3
                         keeps beside them (SAC's ``log_ent_coef``); read with ``weights_only=True``
    normalization.npz    VecNormalize's statistics: obs_mean, obs_var (observation_size,), obs_count, ret_mean,
                         ret_var, ret_count (); read with ``allow_pickle=False``
    replay_buffer.npz    SAC only, when saved for resuming: observations, next_observations, actions, rewards,
                         dones, timeouts, pos, full (``allow_pickle=False``)

The policy is rebuilt from ``policy.json`` (the algo's ``MlpPolicy`` on ``Box`` spaces of the recorded sizes) and
its weights loaded into it; nothing in a checkpoint names a class or runs code. A directory in the old format
(SB3's ``model.zip`` and a pickled ``vecnormalize.pkl``, both of which run code when loaded) is refused with the
command that converts it once: ``tools/convert_rl_checkpoint.py <dir> --trust-pickle``. A file that is missing,
empty, truncated or of another kind raises ``FileNotFoundError`` / ``ValueError`` naming it and what was expected.
"""

from __future__ import annotations

import json
from dataclasses import MISSING, asdict, dataclass, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import get_device
from stable_baselines3.common.vec_env import VecNormalize

from control_plugins.rl.features import OBSERVATION_LAYOUTS
from dom_tasks.common.atomic_files import write_atomically
from dom_tasks.common.checks import is_integer, is_positive
from dom_tasks.common.joints import NUM_JOINTS
from dom_tasks.common.npz import read_arrays
from dom_tasks.common.torch_files import load_tensors

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}
FORMAT, VERSION = "dom-rl-checkpoint", 1
METADATA, WEIGHTS, NORMALIZATION, REPLAY_BUFFER = "policy.json", "policy.pt", "normalization.npz", "replay_buffer.npz"
FILES = (METADATA, WEIGHTS, NORMALIZATION)
"""The files every checkpoint directory holds (``replay_buffer.npz`` only when saved for resuming)."""
OLD_FILES = ("model.zip", "vecnormalize.pkl", "replay_buffer.pkl")
"""The old, pickled format's files: refused (see :func:`old_format_error`)."""
CONVERT_COMMAND = ".venv/bin/python tools/convert_rl_checkpoint.py {directory} --trust-pickle"
POLICY_ALIAS = "MlpPolicy"
NORMALIZATION_KEYS = ("obs_mean", "obs_var", "obs_count", "ret_mean", "ret_var", "ret_count")
REPLAY_KEYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts", "pos", "full")


@dataclass(frozen=True)
class PolicyMetadata:
    """What a checkpoint was trained on: ``speed_limit`` rad/s scales its unit actions ``(action_size,)``."""

    algo: str
    num_timesteps: int
    speed_limit: float
    observation_size: int
    env_id: str
    perception: str
    action_size: int = NUM_JOINTS
    observation: str = "features"
    """The observation layout (:data:`control_plugins.rl.features.OBSERVATION_LAYOUTS`); checkpoints written
    before it was recorded were all trained on ``"features"``."""


@dataclass(frozen=True)
class NormalizationSettings:
    """VecNormalize's settings (its constructor's keyword arguments)."""

    norm_obs: bool
    norm_reward: bool
    clip_obs: float
    clip_reward: float
    gamma: float
    epsilon: float

    @classmethod
    def of(cls, venv: VecNormalize) -> NormalizationSettings:
        """The settings of ``venv``."""
        return cls(bool(venv.norm_obs), bool(venv.norm_reward), float(venv.clip_obs), float(venv.clip_reward),
                   float(venv.gamma), float(venv.epsilon))


@dataclass(frozen=True)
class CheckpointRecord:
    """The contents of ``policy.json``: the metadata, the policy's keyword arguments (plain JSON), the normalisation
    settings, the model's gradient update count and whether ``replay_buffer.npz`` belongs to the checkpoint."""

    metadata: PolicyMetadata
    policy_kwargs: dict[str, Any]
    normalization: NormalizationSettings
    n_updates: int = 0
    replay_buffer: bool = False

    def to_json(self) -> dict[str, Any]:
        """The JSON object of ``policy.json`` (the metadata's fields at the top level)."""
        return {"format": FORMAT, "version": VERSION, **asdict(self.metadata), "policy_kwargs": self.policy_kwargs,
                "normalization": asdict(self.normalization), "n_updates": self.n_updates,
                "replay_buffer": self.replay_buffer}


@dataclass(frozen=True)
class ModelState:
    """The contents of ``policy.pt``: ``state_dicts`` maps SB3's names (``policy``, ``actor.optimizer``, ...) to
    state dicts, ``variables`` SB3's other torch variables (``log_ent_coef``) to tensors."""

    state_dicts: dict[str, dict]
    variables: dict[str, torch.Tensor]


@dataclass(frozen=True)
class Normalization:
    """VecNormalize's statistics and settings, enough to normalise observations (acting) or to put them back into a
    VecNormalize (resuming). ``obs_mean``, ``obs_var`` ``(observation_size,)``; the rest scalars."""

    settings: NormalizationSettings
    obs_mean: np.ndarray
    obs_var: np.ndarray
    obs_count: float
    ret_mean: float
    ret_var: float
    ret_count: float

    @classmethod
    def of(cls, venv: VecNormalize) -> Normalization:
        """The statistics of ``venv`` (a copy)."""
        obs, ret = venv.obs_rms, venv.ret_rms
        return cls(NormalizationSettings.of(venv), np.array(obs.mean, dtype=np.float64),
                   np.array(obs.var, dtype=np.float64), float(obs.count), float(ret.mean), float(ret.var),
                   float(ret.count))

    def normalize_obs(self, observations: np.ndarray) -> np.ndarray:
        """``VecNormalize.normalize_obs`` of observations ``(..., observation_size)``: float32."""
        if not self.settings.norm_obs:
            return np.asarray(observations, dtype=np.float32)
        scaled = (observations - self.obs_mean) / np.sqrt(self.obs_var + self.settings.epsilon)
        return np.clip(scaled, -self.settings.clip_obs, self.settings.clip_obs).astype(np.float32)

    def apply_to(self, venv: VecNormalize, source: Path) -> None:
        """Put the statistics into ``venv``; ``ValueError`` naming ``source`` if its settings or size differ."""
        if NormalizationSettings.of(venv) != self.settings:
            raise ValueError(f"{source}: the checkpoint's normalisation settings {asdict(self.settings)} differ from "
                             f"the run's {asdict(NormalizationSettings.of(venv))}")
        if venv.obs_rms.mean.shape != self.obs_mean.shape:
            raise ValueError(f"{source}: statistics of {self.obs_mean.shape[0]} observations, the env gives "
                             f"{venv.obs_rms.mean.shape}")
        venv.obs_rms.mean, venv.obs_rms.var, venv.obs_rms.count = self.obs_mean.copy(), self.obs_var.copy(), \
            self.obs_count
        venv.ret_rms.mean, venv.ret_rms.var, venv.ret_rms.count = np.float64(self.ret_mean), \
            np.float64(self.ret_var), self.ret_count


@dataclass(frozen=True)
class ReplayArrays:
    """An SB3 ``ReplayBuffer``'s contents: ``observations``, ``next_observations`` ``(buffer_size, n_envs, obs)``
    (``next_observations`` ``None`` with ``optimize_memory_usage``), ``actions`` ``(buffer_size, n_envs, act)``,
    ``rewards``, ``dones``, ``timeouts`` ``(buffer_size, n_envs)``, the write position ``pos`` and ``full``."""

    observations: np.ndarray
    next_observations: np.ndarray | None
    actions: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    timeouts: np.ndarray
    pos: int
    full: bool

    @classmethod
    def of(cls, buffer: ReplayBuffer) -> ReplayArrays:
        """The arrays of ``buffer`` (not copied)."""
        return cls(buffer.observations, buffer.next_observations, buffer.actions, buffer.rewards, buffer.dones,
                   buffer.timeouts, int(buffer.pos), bool(buffer.full))

    def apply_to(self, buffer: ReplayBuffer, source: Path) -> None:
        """Fill ``buffer`` (the resumed model's, same size and spaces); ``ValueError`` naming ``source`` otherwise."""
        for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
            saved, current = getattr(self, name), getattr(buffer, name)
            if (saved is None) != (current is None) or (saved is not None and (
                    saved.shape != current.shape or saved.dtype != current.dtype)):
                describe = lambda a: None if a is None else f"{a.dtype}{a.shape}"  # noqa: E731
                raise ValueError(f"{source}: {name} is {describe(saved)}, the model's replay buffer holds "
                                 f"{describe(current)} (another buffer_size, n_envs or optimize_memory_usage)")
        if not 0 <= self.pos < buffer.buffer_size:
            raise ValueError(f"{source}: pos {self.pos} is outside the buffer of {buffer.buffer_size}")
        for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
            if getattr(self, name) is not None:
                setattr(buffer, name, getattr(self, name))
        buffer.pos, buffer.full = self.pos, self.full


@dataclass
class PolicyCheckpoint:
    """A loaded policy: ``action(observation)`` maps a raw policy observation to a unit action ``(action_size,)``."""

    policy: BasePolicy
    normalization: Normalization
    metadata: PolicyMetadata

    def action(self, observation: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Unit action ``(action_size,)`` in ``[-1, 1]`` for one raw observation ``(observation_size,)``."""
        observation = np.asarray(observation, dtype=np.float32)
        if observation.shape != (self.metadata.observation_size,):
            raise ValueError(f"the policy takes observations of shape ({self.metadata.observation_size},), "
                             f"got {observation.shape}")
        action, _ = self.policy.predict(self.normalization.normalize_obs(observation[None]),
                                        deterministic=deterministic)
        return np.asarray(action, dtype=np.float64).reshape(-1)


# --- writing ------------------------------------------------------------------------------------------------------

def save_checkpoint(directory: str | Path, model: BaseAlgorithm, normalization: VecNormalize,
                    metadata: PolicyMetadata, replay_buffer: bool = False) -> Path:
    """Write ``model``, ``normalization`` and ``metadata`` into ``directory`` (created; its files replaced, each
    atomically, ``policy.json`` last); returns it. ``ValueError`` if the model is not one this format records: an
    algo of :data:`ALGORITHMS` with ``MlpPolicy``, ``Box`` spaces of the metadata's sizes (actions in ``[-1, 1]``),
    policy keyword arguments that are plain JSON."""
    directory = Path(directory)
    record = CheckpointRecord(metadata, _policy_kwargs(model, metadata), NormalizationSettings.of(normalization),
                              int(model._n_updates), replay_buffer)
    directory.mkdir(parents=True, exist_ok=True)
    write_atomically(directory / WEIGHTS, lambda file: torch.save(_model_state(model), file))
    stats = Normalization.of(normalization)
    normalization_arrays = {k: getattr(stats, k) for k in NORMALIZATION_KEYS}
    write_atomically(directory / NORMALIZATION, lambda file: np.savez(file, **normalization_arrays))
    if replay_buffer:
        arrays = ReplayArrays.of(model.replay_buffer)
        saved = {k: v for k, v in _fields(arrays).items() if v is not None}
        write_atomically(directory / REPLAY_BUFFER, lambda file: np.savez(file, **saved))
    write_atomically(directory / METADATA, lambda file: file.write(json.dumps(record.to_json(), indent=2).encode()))
    return directory


def _fields(value: Any) -> dict[str, Any]:
    """A dataclass's fields by name, not copied (``dataclasses.asdict`` deep-copies arrays)."""
    return {f.name: getattr(value, f.name) for f in fields(value)}


def _policy_kwargs(model: BaseAlgorithm, metadata: PolicyMetadata) -> dict[str, Any]:
    """The keyword arguments that rebuild ``model.policy`` (checked to be plain JSON and to fit the metadata)."""
    algo = next((name for name, cls in ALGORITHMS.items() if type(model) is cls), None)
    if algo is None or algo != metadata.algo:
        raise ValueError(f"a {type(model).__name__} model with metadata algo {metadata.algo!r}: this format holds "
                         f"{sorted(ALGORITHMS)} models whose metadata names their algo")
    if type(model.policy) is not ALGORITHMS[algo].policy_aliases[POLICY_ALIAS]:
        raise ValueError(f"the model's policy is a {type(model.policy).__name__}; this format rebuilds {POLICY_ALIAS}")
    obs, act = model.observation_space, model.action_space
    if not (isinstance(obs, gym.spaces.Box) and obs.shape == (metadata.observation_size,)
            and isinstance(act, gym.spaces.Box) and act.shape == (metadata.action_size,)
            and np.all(act.low == -1) and np.all(act.high == 1)):
        raise ValueError(f"the model's spaces {obs}, {act} are not Box(({metadata.observation_size},)) observations "
                         f"and Box(-1, 1, ({metadata.action_size},)) actions, which this format records")
    kwargs = {**model.policy_kwargs}
    kwargs.setdefault("use_sde", bool(model.use_sde))  # on-policy algorithms pass it beside policy_kwargs
    try:
        plain = json.loads(json.dumps(kwargs))
    except (TypeError, ValueError) as err:
        raise ValueError(f"policy_kwargs {kwargs} are not plain JSON ({err}); this format rebuilds the policy from "
                         "JSON only") from None
    return plain


def _model_state(model: BaseAlgorithm) -> dict[str, Any]:
    """What ``policy.pt`` holds: state dicts and torch variables, on the CPU."""
    _, variable_names = model._get_torch_save_params()
    variables = {}
    for name in variable_names:
        value = _getattr_path(model, name)
        if value is not None:
            variables[name] = value.detach().cpu().clone()
    return {"format": FORMAT, "version": VERSION, "state_dicts": _to_cpu(model.get_parameters()),
            "variables": variables}


def _to_cpu(value: Any) -> Any:
    if isinstance(value, torch.Tensor):
        return value.detach().cpu()
    if isinstance(value, dict):
        return {k: _to_cpu(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(_to_cpu(v) for v in value)
    return value


# --- reading ------------------------------------------------------------------------------------------------------

def old_format_error(directory: Path) -> ValueError:
    """The error for a directory in the old, pickled format: what it is and the command that converts it."""
    return ValueError(f"{directory} is an RL checkpoint in the old format (SB3's model.zip and a pickled "
                      "vecnormalize.pkl), which dom no longer reads: loading them unpickles, which can run any code. "
                      "If you trust these files, convert them once with: "
                      f"{CONVERT_COMMAND.format(directory=directory)}")


def check_directory(directory: str | Path) -> Path:
    """``directory`` as a ``Path`` if it holds a checkpoint's files; ``FileNotFoundError`` if not, ``ValueError``
    (with the conversion command) if it is in the old format."""
    directory = Path(directory)
    missing = [name for name in FILES if not (directory / name).is_file()]
    if missing and any((directory / name).exists() for name in OLD_FILES) and \
            not any((directory / name).exists() for name in (WEIGHTS, NORMALIZATION)):
        raise old_format_error(directory)
    if missing:
        raise FileNotFoundError(f"{directory} is not an RL checkpoint directory (missing {', '.join(missing)}); "
                                "tools/train_rl.py writes them under <run dir>/checkpoints/, best/ and final/")
    return directory


def read_record(directory: str | Path) -> CheckpointRecord:
    """The :class:`CheckpointRecord` of ``policy.json`` in ``directory``; errors as :func:`check_directory`, and
    ``ValueError`` naming the file if it is not this format's JSON."""
    directory = check_directory(directory)
    path = directory / METADATA

    def refuse(found: str) -> ValueError:
        return ValueError(f"{path}: {found}; expected the {FORMAT} version {VERSION} metadata that "
                          "control_plugins.rl.checkpoint.save_checkpoint writes")

    try:
        value = json.loads(path.read_bytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise refuse(f"not JSON ({err})") from None
    if not isinstance(value, dict):
        raise refuse(f"a JSON {type(value).__name__}")
    if value.get("format") != FORMAT:
        if "format" not in value and any((directory / name).exists() for name in OLD_FILES):
            raise old_format_error(directory)
        raise refuse(f"format {value.get('format')!r}")
    if value.get("version") != VERSION:
        raise refuse(f"version {value.get('version')!r}")
    try:
        metadata = PolicyMetadata(**{f.name: value[f.name] if f.default is MISSING else value.get(f.name, f.default)
                                     for f in fields(PolicyMetadata)})
        settings = NormalizationSettings(**value["normalization"])
        record = CheckpointRecord(metadata, dict(value["policy_kwargs"]), settings, int(value["n_updates"]),
                                  bool(value["replay_buffer"]))
    except (KeyError, TypeError, ValueError) as err:
        raise refuse(f"a {FORMAT} file with a missing or malformed entry ({type(err).__name__}: {err})") from None
    if metadata.algo not in ALGORITHMS:
        raise refuse(f"unknown algo {metadata.algo!r} (known: {sorted(ALGORITHMS)})")
    sizes = (metadata.observation_size, metadata.action_size)
    if not all(is_integer(size) and size > 0 for size in sizes):
        raise refuse(f"observation_size {sizes[0]!r}, action_size {sizes[1]!r} (expected positive integers)")
    if metadata.observation not in OBSERVATION_LAYOUTS:
        raise refuse(f"observation layout {metadata.observation!r} (known: {list(OBSERVATION_LAYOUTS)})")
    speed = metadata.speed_limit
    if not is_positive(speed):
        raise refuse(f"speed_limit {speed!r} (expected a positive number of rad/s)")
    return record


def load_metadata(directory: str | Path) -> PolicyMetadata:
    """The :class:`PolicyMetadata` of a checkpoint directory; errors as :func:`read_record`."""
    return read_record(directory).metadata


def load_model_state(directory: str | Path) -> ModelState:
    """``policy.pt`` of ``directory`` (``weights_only=True``: tensors and plain containers only); ``ValueError``
    naming the file if it is empty, truncated, holds objects or is another kind of file."""
    path = Path(directory) / WEIGHTS

    def refuse(found: str) -> ValueError:
        return ValueError(f"{path}: {found}; expected the {FORMAT} weights (state dicts and tensors) that "
                          "control_plugins.rl.checkpoint.save_checkpoint writes")

    if not path.is_file():
        raise FileNotFoundError(f"no RL weights at {path}")
    state = load_tensors(path, refuse)
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        found = f"a dict with format {state.get('format')!r}" if isinstance(state, dict) else \
            f"a {type(state).__name__}"
        raise refuse(found)
    if state.get("version") != VERSION:
        raise refuse(f"version {state.get('version')!r}")
    state_dicts, variables = state.get("state_dicts"), state.get("variables")
    if not (isinstance(state_dicts, dict) and all(isinstance(v, dict) for v in state_dicts.values())
            and isinstance(state_dicts.get("policy"), dict)):
        raise refuse("no state dicts (a 'state_dicts' dict holding at least 'policy')")
    if not (isinstance(variables, dict) and all(isinstance(v, torch.Tensor) for v in variables.values())):
        raise refuse("no 'variables' dict of tensors")
    return ModelState(state_dicts, variables)


def load_normalization(directory: str | Path, settings: NormalizationSettings,
                       observation_size: int) -> Normalization:
    """``normalization.npz`` of ``directory`` with ``settings`` (from ``policy.json``); ``ValueError`` naming the file
    if it does not load without pickles or lacks or misshapes an array."""
    path = Path(directory) / NORMALIZATION
    arrays = _read_npz(path, NORMALIZATION_KEYS, "the VecNormalize statistics")
    shapes = {k: (observation_size,) if k in ("obs_mean", "obs_var") else () for k in NORMALIZATION_KEYS}
    wrong = [f"{k} {arrays[k].dtype}{arrays[k].shape}" for k in NORMALIZATION_KEYS
             if arrays[k].shape != shapes[k] or arrays[k].dtype.kind != "f"]
    if wrong:
        raise ValueError(f"{path} holds {', '.join(wrong)}; expected float arrays obs_mean, obs_var "
                         f"({observation_size},) and scalars obs_count, ret_mean, ret_var, ret_count")
    return Normalization(settings, arrays["obs_mean"].astype(np.float64), arrays["obs_var"].astype(np.float64),
                         float(arrays["obs_count"]), float(arrays["ret_mean"]), float(arrays["ret_var"]),
                         float(arrays["ret_count"]))


def read_replay_buffer(directory: str | Path) -> ReplayArrays:
    """``replay_buffer.npz`` of ``directory``; ``ValueError`` naming the file as :func:`load_normalization`."""
    path = Path(directory) / REPLAY_BUFFER
    required = tuple(k for k in REPLAY_KEYS if k != "next_observations")
    arrays = _read_npz(path, required, "a replay buffer")
    if arrays["pos"].shape != () or arrays["full"].shape != () or arrays["pos"].dtype.kind not in "iu":
        raise ValueError(f"{path} holds pos {arrays['pos'].dtype}{arrays['pos'].shape} and full "
                         f"{arrays['full'].shape}; expected an integer and a bool scalar")
    return ReplayArrays(arrays["observations"], arrays.get("next_observations"), arrays["actions"], arrays["rewards"],
                        arrays["dones"], arrays["timeouts"], int(arrays["pos"]), bool(arrays["full"]))


def _read_npz(path: Path, required: tuple[str, ...], what: str) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` at ``path`` (``allow_pickle=False``); errors name the file and ``what``."""
    return read_arrays(path, required, f"{what} written by control_plugins.rl.checkpoint.save_checkpoint")


# --- rebuilding ---------------------------------------------------------------------------------------------------

def build_policy(record: CheckpointRecord, device: str = "cpu") -> BasePolicy:
    """A fresh policy of the record's algo (its ``MlpPolicy``) on ``Box`` spaces of the recorded sizes, from the
    recorded keyword arguments; ``ValueError`` if they do not build one."""
    meta = record.metadata
    observations = gym.spaces.Box(-np.inf, np.inf, (meta.observation_size,), np.float32)
    actions = gym.spaces.Box(-1.0, 1.0, (meta.action_size,), np.float32)
    policy_class = ALGORITHMS[meta.algo].policy_aliases[POLICY_ALIAS]
    try:
        policy = policy_class(observations, actions, lambda _: 0.0, **record.policy_kwargs)
    except (TypeError, ValueError, KeyError) as err:
        raise ValueError(f"policy_kwargs {record.policy_kwargs} do not build a {meta.algo} {POLICY_ALIAS} "
                         f"({type(err).__name__}: {err})") from None
    return policy.to(get_device(device))


def load_checkpoint(directory: str | Path, device: str = "cpu") -> PolicyCheckpoint:
    """Load a checkpoint directory for acting (the normalisation frozen: no statistics updates); errors name the
    file (see the module)."""
    record = read_record(directory)
    state = load_model_state(directory)
    policy = build_policy(record, device)
    try:
        policy.load_state_dict(state.state_dicts["policy"])
    except RuntimeError as err:
        raise ValueError(f"{Path(directory) / WEIGHTS}: the weights do not fit the {record.metadata.algo} policy of "
                         f"{Path(directory) / METADATA} ({err})") from None
    policy.set_training_mode(False)
    normalization = load_normalization(directory, record.normalization, record.metadata.observation_size)
    return PolicyCheckpoint(policy, normalization, record.metadata)


def restore_training(directory: str | Path, model: BaseAlgorithm, normalization: VecNormalize) -> CheckpointRecord:
    """Put a checkpoint into a freshly built ``model`` (the run's algo and settings, on its env) and its
    ``normalization`` env: state dicts (policy, optimizers), torch variables, ``num_timesteps``, the update count,
    the normalisation statistics and (if saved) the replay buffer. ``ValueError`` naming the file if anything does
    not fit."""
    directory = Path(directory)
    record = read_record(directory)
    if type(model) is not ALGORITHMS[record.metadata.algo]:
        raise ValueError(f"{directory / METADATA}: a {record.metadata.algo} checkpoint, the run trains a "
                         f"{type(model).__name__}")
    state = load_model_state(directory)
    try:
        model.set_parameters(state.state_dicts, exact_match=True, device=model.device)
    except (RuntimeError, ValueError, KeyError) as err:
        raise ValueError(f"{directory / WEIGHTS}: the state dicts do not fit the run's model ({err})") from None
    _, variable_names = model._get_torch_save_params()
    expected = {name for name in variable_names if _getattr_path(model, name) is not None}
    if set(state.variables) != expected:
        raise ValueError(f"{directory / WEIGHTS}: torch variables {sorted(state.variables)}, the run's model has "
                         f"{sorted(expected)}")
    for name, value in state.variables.items():
        target = _getattr_path(model, name)
        if target.shape != value.shape:
            raise ValueError(f"{directory / WEIGHTS}: {name} has shape {tuple(value.shape)}, the model's "
                             f"{tuple(target.shape)}")
        target.data = value.to(target.device, target.dtype)  # .data: the optimizers keep the same parameter
    model.num_timesteps = record.metadata.num_timesteps
    model._n_updates = record.n_updates
    stats = load_normalization(directory, record.normalization, record.metadata.observation_size)
    stats.apply_to(normalization, directory / NORMALIZATION)
    if record.replay_buffer:
        if getattr(model, "replay_buffer", None) is None:
            raise ValueError(f"{directory / METADATA}: the checkpoint has a replay buffer, the model none")
        read_replay_buffer(directory).apply_to(model.replay_buffer, directory / REPLAY_BUFFER)
    return record


def _getattr_path(value: Any, path: str) -> Any:
    for name in path.split("."):
        value = getattr(value, name)
    return value

