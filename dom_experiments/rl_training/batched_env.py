"""The batched sponge env as an RL policy sees it: ``[p, p*, q, stage, t]`` observations, unit actions, one process.

:func:`make_batched_policy_env` builds ``num_envs`` envs of a task in one
:class:`~dom_tasks.batched.env.BatchedSpongeEnv` (``state`` observations, kinematic arms, one FEM solve for all)
behind SB3's :class:`~dom_tasks.batched.sb3.BatchedSB3VecEnv`, wrapped in :class:`PolicyObservationVecEnv`: each
env's observation is :func:`control_plugins.rl.features.policy_observation` (in a layout of
:data:`~control_plugins.rl.features.OBSERVATION_LAYOUTS`) of the
:class:`~control_plugins.common.controller.ControlObservation` a controller would get (the oracle's ROI features
``p`` and the stage's target ``p*``, m; ``q`` rad; the stage; ``t`` s since the stage started), the same numbers
as :class:`~dom_experiments.rl_training.env.FeatureObservationEnv` gives on the ManiSkill env, so a policy trained
here runs as the ``rl`` controller unchanged. Actions ``(E, 12)`` in ``[-1, 1]`` are scaled by the joint speed
limit (rad/s). Rewards and episode ends are a :class:`~dom_experiments.rl_training.reward.PolicyReward`'s. Each
env's info adds ``fem_failure`` (the episode ended on a failed FEM solve) to the adapter's.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from control_plugins.common.controller import ControlObservation
from control_plugins.rl.features import joint_velocities, observation_size, policy_observation
from dom_experiments.rl_training.reward import PolicyReward
from dom_tasks.batched import BatchedSB3VecEnv, BatchedSpongeEnv
from dom_tasks.batched.observations import state_layout
from dom_tasks.common.joints import NUM_JOINTS

MANISKILL_ONLY = ("obs_mode", "sim_backend", "render_backend")
"""Keys of a task config's ``env_kwargs`` that choose the ManiSkill env's simulator and renderer (the batched env
has neither; it always gives ``state`` observations here)."""


def make_batched_policy_env(env_id: str, num_envs: int, env_kwargs: Mapping[str, Any], seed: int, layout: str,
                            reward: PolicyReward, max_episode_steps: int | None = None,
                            fem_workers: int = 1) -> PolicyObservationVecEnv:
    """``num_envs`` envs of task ``env_id`` in one batched env, seeded ``seed`` (the first reset gives env ``i``
    the seed ``seed + i``, as SB3's ``make_vec_env`` does), as :class:`PolicyObservationVecEnv` with observations of
    ``layout`` and ``reward``.

    ``env_kwargs``: the task config's (``gym.make``'s) keyword arguments; those of :data:`MANISKILL_ONLY` are
    left out, ``fem_device`` becomes the batched env's ``device``, the rest are task options. ``fem_workers``: the
    processes its FEM solves are spread over (:class:`~dom_tasks.batched.env.BatchedSpongeEnv`'s).
    """
    options = {key: value for key, value in env_kwargs.items() if key not in MANISKILL_ONLY}
    device = options.pop("fem_device", "cpu")
    env = BatchedSpongeEnv(env_id, num_envs=num_envs, device=device, obs_mode="state", reward_mode="dense",
                           max_episode_steps=max_episode_steps, fem_workers=fem_workers,
                           terminate_on_success=reward.terminate_on_success, **options)
    vec_env = BatchedSB3VecEnv(env)
    vec_env.seed(seed)
    return PolicyObservationVecEnv(vec_env, layout, reward)


class PolicyObservationVecEnv(VecEnvWrapper):
    """``Box(observation_size(3n, layout),)`` observations and ``Box(-1, 1, (12,))`` actions over a
    :class:`~dom_tasks.batched.sb3.BatchedSB3VecEnv` in ``state`` mode (see the module).

    Args:
        venv: the batched env's adapter; its env's ``terminate_on_success`` must be ``reward``'s.
        layout: the observation layout.
        reward: the reward, and whether success ends an episode.

    Attributes:
        speed_limit: the joint speed clip, rad/s (a unit action component is this).
    """

    def __init__(self, venv: BatchedSB3VecEnv, layout: str, reward: PolicyReward):
        env: BatchedSpongeEnv = venv.env
        if env.obs_mode != "state":
            raise ValueError(f"PolicyObservationVecEnv reads the batched env's state observation, got obs_mode="
                             f"{env.obs_mode!r}")
        if env.terminate_on_success != reward.terminate_on_success:
            raise ValueError(f"the batched env's terminate_on_success={env.terminate_on_success} differs from the "
                             f"reward's {reward.terminate_on_success}")
        self.layout, self.reward = layout, reward
        widths = dict(state_layout(env.task_spec))
        offsets = np.cumsum([0] + list(widths.values()))
        self._slices = {name: slice(offsets[i], offsets[i + 1]) for i, name in enumerate(widths)}
        self.speed_limit = float(env.task_options.joint_speed_clip)
        self.control_timestep = 1.0 / env.task_options.control_freq
        self.max_episode_steps = env.max_episode_steps
        size = observation_size(widths["features"], layout)
        super().__init__(venv, gym.spaces.Box(-np.inf, np.inf, (size,), np.float32),
                         gym.spaces.Box(-1.0, 1.0, (NUM_JOINTS,), np.float32))
        self._stage = np.zeros(self.num_envs, dtype=np.int64)
        self._stage_start = np.zeros(self.num_envs)
        self._error = np.zeros(self.num_envs)  # m, each env's ground-truth error now (the next step's "before")

    def reset(self) -> VecEnvObs:
        state = self.venv.reset()
        self._stage[:] = self._column(state, "stage")
        self._stage_start[:] = self._column(state, "time")
        self._error[:] = self._errors(state)
        return self._policy_observations(state)

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(np.stack([joint_velocities(action, self.speed_limit) for action in actions]))

    def step_wait(self) -> VecEnvStepReturn:
        state, rewards, dones, infos = self.venv.step_wait()
        for index, (done, info) in enumerate(zip(dones, infos, strict=True)):
            info["fem_failure"] = bool(info["fail"])
            after = info["terminal_observation"][None] if done else state[index][None]
            switched = self._follow_stage(after, index)
            rewards[index] = self.reward.step(info["error_norm"], info["is_success"],
                                              None if switched else self._error[index])
            self._error[index] = info["error_norm"]
            if done:
                if info["fem_failure"]:
                    elapsed = round(float(self._column(after, "time")[0]) / self.control_timestep)
                    rewards[index] = self.reward.failed_step(info["error_norm"], self.max_episode_steps - elapsed)
                info["terminal_observation"] = self._policy_observations(after, [index])[0]
                self._stage[index], self._stage_start[index] = 0, 0.0
                self._error[index] = self._errors(state[index][None])[0]  # the next episode's start
        return self._policy_observations(state), rewards, dones, infos

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """This wrapper's ``speed_limit`` and ``control_timestep`` per env; other attributes the batched env's."""
        if attr_name in ("speed_limit", "control_timestep"):
            return [getattr(self, attr_name) for _ in self.venv._get_indices(indices)]
        return self.venv.get_attr(attr_name, indices)

    def _follow_stage(self, state: np.ndarray, index: int) -> bool:
        """Note env ``index``'s stage switch (the stage's clock starts at the step that switched); whether it
        switched."""
        stage = int(self._column(state, "stage")[0])
        if stage == self._stage[index]:
            return False
        self._stage[index], self._stage_start[index] = stage, float(self._column(state, "time")[0])
        return True

    def _errors(self, state: np.ndarray) -> np.ndarray:
        """``(len(state),)`` m: the ground-truth ROI error norm of ``state`` rows (the oracle's features)."""
        return np.linalg.norm(state[:, self._slices["features"]].astype(np.float64)
                              - state[:, self._slices["target_features"]], axis=1)

    def _policy_observations(self, state: np.ndarray, envs: list[int] | None = None) -> np.ndarray:
        """``(len(state), observation_size)`` float32 of the ``state`` rows of envs ``envs`` (default: all, in
        order)."""
        envs = range(len(state)) if envs is None else envs
        rows = []
        for row, env in zip(state.astype(np.float64), envs, strict=True):
            part = {name: row[where] for name, where in self._slices.items()}
            rows.append(policy_observation(ControlObservation(
                t=float(part["time"][0]) - self._stage_start[env], dt=self.control_timestep, q=part["q"],
                p=part["features"], p_star=part["target_features"], stage=int(part["stage"][0])), self.layout))
        return np.stack(rows)

    def _column(self, state: np.ndarray, name: str) -> np.ndarray:
        return state[:, self._slices[name]][:, 0]
