"""A trained RL policy on disk: one directory with the SB3 model, its VecNormalize statistics and metadata.

Layout of a checkpoint directory (written by :func:`save_checkpoint`, read by :func:`load_checkpoint`)::

    model.zip          the SB3 model (PPO or SAC), ``model.save``
    vecnormalize.pkl   the observation/reward normalisation (``VecNormalize.save``)
    policy.json        algo, num_timesteps, speed_limit (rad/s), observation_size, env_id, perception
    replay_buffer.pkl  SAC only, when saved for resuming
"""

from __future__ import annotations

import json
import pickle
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}
MODEL, NORMALIZATION, METADATA, REPLAY_BUFFER = "model.zip", "vecnormalize.pkl", "policy.json", "replay_buffer.pkl"


@dataclass(frozen=True)
class PolicyMetadata:
    """What a checkpoint was trained on: ``speed_limit`` rad/s scales its unit actions."""

    algo: str
    num_timesteps: int
    speed_limit: float
    observation_size: int
    env_id: str
    perception: str


@dataclass
class PolicyCheckpoint:
    """A loaded policy: ``action(observation)`` maps a raw policy observation to a unit action ``(12,)``."""

    model: BaseAlgorithm
    normalization: VecNormalize
    metadata: PolicyMetadata

    def action(self, observation: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Unit action ``(12,)`` in ``[-1, 1]`` for one raw observation ``(observation_size,)``."""
        observation = np.asarray(observation, dtype=np.float32)
        if observation.shape != (self.metadata.observation_size,):
            raise ValueError(f"the policy takes observations of shape ({self.metadata.observation_size},), "
                             f"got {observation.shape}")
        normalized = self.normalization.normalize_obs(observation[None])
        action, _ = self.model.predict(normalized, deterministic=deterministic)
        return np.asarray(action, dtype=np.float64).reshape(-1)


def save_checkpoint(directory: str | Path, model: BaseAlgorithm, normalization: VecNormalize,
                    metadata: PolicyMetadata, replay_buffer: bool = False) -> Path:
    """Write ``model``, ``normalization`` and ``metadata`` into ``directory`` (created); returns it."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    model.save(directory / MODEL)
    normalization.save(str(directory / NORMALIZATION))
    if replay_buffer:
        model.save_replay_buffer(directory / REPLAY_BUFFER)
    (directory / METADATA).write_text(json.dumps(asdict(metadata), indent=2))
    return directory


def load_metadata(directory: str | Path) -> PolicyMetadata:
    """The :class:`PolicyMetadata` of a checkpoint directory; a clear error if it is not one."""
    directory = Path(directory)
    missing = [name for name in (MODEL, NORMALIZATION, METADATA) if not (directory / name).exists()]
    if missing:
        raise FileNotFoundError(f"{directory} is not an RL checkpoint directory (missing {', '.join(missing)}); "
                                "tools/train_rl.py writes them under <run dir>/checkpoints/, best/ and final/")
    return PolicyMetadata(**json.loads((directory / METADATA).read_text()))


def load_checkpoint(directory: str | Path, device: str = "cpu") -> PolicyCheckpoint:
    """Load a checkpoint directory for acting (the normalisation frozen: no statistics updates)."""
    metadata = load_metadata(directory)
    if metadata.algo not in ALGORITHMS:
        raise ValueError(f"unknown algo {metadata.algo!r} in {directory}; known: {sorted(ALGORITHMS)}")
    model = ALGORITHMS[metadata.algo].load(Path(directory) / MODEL, device=device)
    with open(Path(directory) / NORMALIZATION, "rb") as file:
        normalization = pickle.load(file)  # a VecNormalize without its venv: enough for normalize_obs
    normalization.training = False
    return PolicyCheckpoint(model, normalization, metadata)
