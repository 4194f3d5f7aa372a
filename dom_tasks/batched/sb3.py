"""stable-baselines3's ``VecEnv`` over a :class:`~dom_tasks.batched.env.BatchedSpongeEnv` (one process).

Public API: :class:`BatchedSB3VecEnv`. Observations and rewards are numpy (float32); an env that terminates
(success, failed FEM solve) or is truncated (the task's episode length) is reset in the same step, its last
observation in ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` set as SB3's
``DummyVecEnv`` does. Each env's info: ``is_success``, ``fail``, ``stage``, ``error_norm`` (m),
``clipped_actions``, ``joint_limit_hits``, ``seed`` (the episode's: its targets were drawn from it) and, after a
failed solve, ``fem_message``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from dom_tasks.batched.env import BatchedSpongeEnv
from dom_tasks.batched.finished import env_row, step_and_reset, to_numpy

INFO_KEYS = ("fail", "stage", "error_norm", "clipped_actions", "joint_limit_hits")
"""The batched env's info entries copied into each env's SB3 info (as Python scalars)."""


class BatchedSB3VecEnv(VecEnv):
    """SB3's vectorised env of ``env.num_envs`` sponge envs, stepped together.

    Args:
        env: the batched env (its ``obs_mode`` decides the observation space: a Box for ``"state"``, a Dict
            for ``"features"``, SB3's ``MultiInputPolicy``).
    """

    def __init__(self, env: BatchedSpongeEnv):
        self.env = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        """Reset every env (the seeds given to :meth:`seed`, else random ones); the seeds are used once."""
        seeds = None if all(seed is None for seed in self._seeds) else [
            int(np.random.randint(2**31)) if seed is None else int(seed) for seed in self._seeds]
        obs, _ = self.env.reset(seed=seeds)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return to_numpy(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait before step_async")
        seeds = [None if targets is None else targets.seed for targets in self.env.targets]  # this step's episodes
        step = step_and_reset(self.env, self._actions)
        self._actions = None
        infos: list[dict[str, Any]] = []
        for index in range(self.num_envs):
            info = {key: step.info[key][index].item() for key in INFO_KEYS}
            info["seed"] = seeds[index]
            info["is_success"] = bool(step.info["success"][index])
            if info["fail"]:
                info["fem_message"] = step.info["fem_message"][index]
            if step.done[index]:
                info["terminal_observation"] = env_row(step.final_obs, index)
                info["TimeLimit.truncated"] = bool(step.truncated[index] and not step.terminated[index])
            infos.append(info)
        return step.obs, step.reward.astype(np.float32), step.done, infos

    def close(self) -> None:
        """Nothing to release (one process)."""

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The batched env's attribute ``attr_name``, once per env of ``indices`` (the envs share one object)."""
        return [getattr(self.env, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Refused: the envs are one object, so an attribute cannot differ between them."""
        raise NotImplementedError("BatchedSB3VecEnv.set_attr: the envs share one BatchedSpongeEnv; set the "
                                  "attribute on .env")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Calls the batched env's ``method_name`` once (it acts on all envs); the result is repeated per env."""
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs

