"""What the vector adapters share: the batched env's tensors as numpy, and the reset of finished envs.

Public API: :func:`to_numpy`, :func:`env_row` and :func:`step_and_reset` (-> :class:`AutoReset`: one step of
the batched env with the envs that finished reset in the same step, their last observation and info kept: the
SB3 and gymnasium ``SAME_STEP`` way).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch

from dom_tasks.batched.env import BatchedSpongeEnv


def to_numpy(value: Any) -> Any:
    """Tensors (and dicts of them) as numpy arrays; lists and other values as they are."""
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy()
    if isinstance(value, dict):
        return {key: to_numpy(item) for key, item in value.items()}
    return value


class AutoReset(NamedTuple):
    """A step with the finished envs reset: ``obs`` (the new episodes' first observation where ``done``),
    ``reward``, ``terminated``, ``truncated``, ``done`` (E,) numpy, ``info`` (the step's, numpy),
    ``final_obs`` (the finished envs' last observation: the whole batch's, read where ``done``)."""

    obs: Any
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    done: np.ndarray
    info: dict
    final_obs: Any


def step_and_reset(env: BatchedSpongeEnv, actions, seeds: list[int | None] | None = None) -> AutoReset:
    """``env.step(actions)``, then ``env.reset`` of the envs that terminated or were truncated (``seeds``: one
    per env, None for a random seed; default all random)."""
    obs, reward, terminated, truncated, info = env.step(actions)
    done = terminated | truncated
    final_obs = to_numpy(obs)
    if done.any():
        envs = torch.nonzero(done)[:, 0]
        chosen = [None if seeds is None else seeds[env] for env in envs.tolist()]
        seed = None if all(value is None for value in chosen) else [
            int(np.random.randint(2**31)) if value is None else value for value in chosen]
        obs, _ = env.reset(seed=seed, env_ids=envs)
    return AutoReset(to_numpy(obs), to_numpy(reward), to_numpy(terminated), to_numpy(truncated), to_numpy(done),
                     to_numpy(info), final_obs)


def env_row(obs: Any, index: int) -> Any:
    """Env ``index``'s observation out of a batch's (an array, or a dict of arrays)."""
    return {key: value[index] for key, value in obs.items()} if isinstance(obs, dict) else obs[index]
