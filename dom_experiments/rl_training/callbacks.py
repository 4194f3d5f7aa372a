"""SB3 callbacks of a training run: checkpoint directories that the ``rl`` controller and resuming read, and a
progress bar."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from tqdm import tqdm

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


class ProgressCallback(BaseCallback):
    """A tqdm bar of the environment steps up to ``total`` (from ``start``, a resumed run's step), with the share of
    the last ``window`` training episodes that ended in success. (SB3's ``ProgressBarCallback`` draws with
    ``rich``, which dom does not depend on; tqdm it does.)"""

    def __init__(self, total: int, start: int = 0, window: int = 100):
        super().__init__()
        self.total, self.start, self.window = total, start, window
        self.bar: tqdm | None = None
        self.successes: list[bool] = []

    def _on_training_start(self) -> None:
        self.bar = tqdm(total=self.total, initial=self.start, unit="step", desc="train_rl", dynamic_ncols=True)

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
            if done:
                self.successes = [*self.successes[-(self.window - 1):], bool(info.get("is_success", False))]
        self.bar.update(int(self.model.num_timesteps) - self.bar.n)
        if self.successes:
            self.bar.set_postfix_str(f"success {100 * sum(self.successes) / len(self.successes):.0f} % of the "
                                     f"last {len(self.successes)} episodes", refresh=False)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()
