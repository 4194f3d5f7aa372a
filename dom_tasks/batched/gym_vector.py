"""gymnasium's vector API (``gymnasium.vector.VectorEnv``) over a :class:`~dom_tasks.batched.env.BatchedSpongeEnv`.

Public API: :class:`BatchedGymVectorEnv`. ``autoreset_mode`` is ``SAME_STEP``: an env that terminates or is
truncated is reset within the step; its last observation and info are in ``infos["final_obs"]`` and
``infos["final_info"]`` (masks ``infos["_final_obs"]``, ``infos["_final_info"]``), as gymnasium's
``SyncVectorEnv`` gives them in that mode. ``infos`` holds the batched env's info entries as (E, ...) numpy
arrays (``fem_message`` as an object array of str).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from dom_tasks.batched.env import BatchedSpongeEnv
from dom_tasks.batched.finished import env_row, step_and_reset, to_numpy


class BatchedGymVectorEnv(VectorEnv):
    """gymnasium's vector env of ``env.num_envs`` sponge envs, stepped together (one process)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, env: BatchedSpongeEnv):
        self.env = env
        self.num_envs = env.num_envs
        self.single_observation_space, self.single_action_space = env.single_observation_space, env.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None) -> tuple[Any, dict]:
        """Reset every env; ``seed`` an int (env i gets ``seed + i``, gymnasium's convention) or one per env."""
        if isinstance(seed, (int, np.integer)):
            seed = [int(seed) + index for index in range(self.num_envs)]
        obs, info = self.env.reset(seed=seed, options=options)
        return to_numpy(obs), _infos(to_numpy(info))

    def step(self, actions) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        step = step_and_reset(self.env, actions)
        infos = _infos(step.info)
        if step.done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            final_info = np.full(self.num_envs, None, dtype=object)
            for index in np.flatnonzero(step.done):
                final_obs[index] = env_row(step.final_obs, index)
                final_info[index] = {key: value[index] for key, value in infos.items()}
            infos.update(final_obs=final_obs, _final_obs=step.done.copy(), final_info=final_info,
                         _final_info=step.done.copy())
        return step.obs, step.reward.astype(np.float32), step.terminated, step.truncated, infos


def _infos(info: dict) -> dict[str, Any]:
    return {key: np.asarray(value, dtype=object) if isinstance(value, list) else value for key, value in info.items()}

