"""SB3 callbacks of a training run: checkpoint directories that the ``rl`` controller and resuming read."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from control_plugins.rl.checkpoint import PolicyMetadata, save_checkpoint

log = logging.getLogger(__name__)


class SaveCheckpointCallback(BaseCallback):
    """Saves a checkpoint directory (:func:`control_plugins.rl.checkpoint.save_checkpoint`) each time it runs.

    Use it under ``EveryNTimesteps`` for periodic checkpoints, or as EvalCallback's ``callback_on_new_best``.

    Args:
        directory: the directory to write, given the model's ``num_timesteps``.
        metadata: the run's metadata (its ``num_timesteps`` is filled in at each save).
        replay_buffer: also save the replay buffer (off-policy algorithms, for resuming).
    """

    def __init__(self, directory: Callable[[int], Path], metadata: PolicyMetadata, replay_buffer: bool = False):
        super().__init__()
        self.directory = directory
        self.metadata = metadata
        self.replay_buffer = replay_buffer

    def _on_step(self) -> bool:
        save_model_checkpoint(self.directory(int(self.model.num_timesteps)), self.model, self.metadata,
                              self.replay_buffer)
        return True


def save_model_checkpoint(directory: Path, model: BaseAlgorithm, metadata: PolicyMetadata,
                          replay_buffer: bool = False) -> Path:
    """Save ``model`` with its VecNormalize env and ``metadata`` at the model's step count into ``directory`` (logged:
    ``train_rl.log``)."""
    saved = save_checkpoint(directory, model, model.get_vec_normalize_env(),
                            replace(metadata, num_timesteps=int(model.num_timesteps)), replay_buffer)
    log.info(f"checkpoint at {int(model.num_timesteps)} steps: {saved}")
    return saved
