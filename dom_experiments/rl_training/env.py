"""A sponge task as a plain gymnasium env for SB3: flat feature observations, unit joint-velocity actions.

:class:`FeatureObservationEnv` wraps a ManiSkill sponge task (one CPU env, as ``gym.make`` returns it) and
shows it the way the controllers see it: a perception plugin's features through the runner's
:class:`~dom_experiments.loop.features.FeatureReader`, flattened by
:func:`control_plugins.rl.features.policy_observation` in one of its layouts (float32, unbatched). Actions are
``(12,)`` in ``[-1, 1]`` times the task's joint speed clip (rad/s). Rewards and episode ends are a
:class:`~dom_experiments.rl_training.reward.PolicyReward`'s (with its defaults, the task's dense reward and
episodes). It does the unbatching that ManiSkill's ``CPUGymWrapper`` does (which cannot sit under the feature
reader: the reader reads ManiSkill's batched info), and its ``info`` holds only per-step scalars: ``error_norm`` m,
``stage``, ``success`` / ``is_success`` (what SB3's EvalCallback counts), ``fem_converged``, ``fem_failure``,
``clipped_actions``, ``seed`` (the episode's: ManiSkill's episode seed, which drew its targets).

With ``render_backend="none"`` the task cannot render, so success counts the features only (Task A's marker
check needs the camera).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

import dom_tasks.envs  # noqa: F401  (registers the tasks)
import perception
from control_plugins.common.controller import ControlObservation
from control_plugins.rl.features import joint_velocities, observation_size, policy_observation
from dom_experiments.loop.features import FeatureReader
from dom_experiments.rl_training.reward import PolicyReward
from dom_tasks.common.joints import NUM_JOINTS

INFO_KEYS = ("error_norm", "stage", "success", "fem_converged", "clipped_actions")


def make_feature_env(env_id: str, env_kwargs: Mapping[str, Any], layout: str, reward: PolicyReward,
                     perception_cfg: Mapping[str, Any] | str = "oracle",
                     max_episode_steps: int | None = None) -> FeatureObservationEnv:
    """``gym.make(env_id, **env_kwargs)`` (dense reward) wrapped in :class:`FeatureObservationEnv` with observations
    of ``layout``, ``reward`` and the perception plugin ``perception_cfg`` (a name or a config mapping);
    ``max_episode_steps`` overrides the task's episode limit (control steps)."""
    kwargs = {"reward_mode": "dense", **env_kwargs}
    if max_episode_steps is not None:
        if max_episode_steps <= 0:
            raise ValueError(f"max_episode_steps must be > 0, got {max_episode_steps}")
        kwargs["max_episode_steps"] = max_episode_steps
    env = gym.make(env_id, **kwargs)
    return FeatureObservationEnv(env, perception.make(perception_cfg),
                                 kwargs.get("max_episode_steps", env.unwrapped.task_spec.max_episode_steps), layout,
                                 reward)


class FeatureObservationEnv(gym.Wrapper):
    """Flat ``Box`` observations ``(observation_size(3n, layout),)`` and ``Box(-1, 1, (12,))`` actions; see the
    module.

    Args:
        env: a ManiSkill sponge task from ``gym.make`` (``num_envs = 1``, CPU simulation).
        extractor: the perception plugin that gives the features (oracle: the privileged material points).
        max_episode_steps: the episode's time limit in control steps (``env``'s).
        layout: the observation layout.
        reward: the reward, and whether success ends an episode.
    """

    def __init__(self, env: gym.Env, extractor: perception.KeypointExtractor, max_episode_steps: int, layout: str,
                 reward: PolicyReward):
        super().__init__(env)
        self.task = env.unwrapped
        if self.task.num_envs != 1:
            raise ValueError(f"FeatureObservationEnv takes one env per process, got num_envs={self.task.num_envs}")
        self.reader = FeatureReader(extractor, env)
        self.speed_limit = float(self.task.task_options.joint_speed_clip)
        self.max_episode_steps = max_episode_steps
        self.layout, self.reward = layout, reward
        size = observation_size(3 * self.task.task_spec.roi_size, layout)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (size,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (NUM_JOINTS,), np.float32)
        self.targets: list[np.ndarray] = []
        self.stage, self.stage_start, self.error = 0, 0.0, 0.0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.reader.select_roi(obs, info)
        self.targets = [self.reader.target_features(info, stage) for stage in range(len(self.task.targets))]
        self.stage, self.stage_start = 0, 0.0
        self.error = float(info["error_norm"][0])  # m, ground truth: the next step's "before"
        return self._observation(obs, info), self._info(info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(joint_velocities(action, self.speed_limit))
        stage = int(info["stage"][0])
        switched = stage != self.stage
        if switched:
            self.stage, self.stage_start = stage, self._time(info)
        plain = self._info(info)
        before, self.error = None if switched else self.error, plain["error_norm"]
        if plain["fem_failure"]:
            steps_left = self.max_episode_steps - int(info["elapsed_steps"][0])
            reward = self.reward.failed_step(plain["error_norm"], steps_left)
        else:
            reward = self.reward.step(plain["error_norm"], plain["is_success"], before)
        ends = bool(terminated[0]) and (self.reward.terminate_on_success or plain["fem_failure"])
        plain["seed"] = int(self.task._episode_seed[0])
        return self._observation(obs, info), reward, ends, bool(truncated[0]), plain

    def control_observation(self, obs: Any, info: Mapping[str, Any]) -> ControlObservation:
        """What a controller would receive now (as in :func:`dom_experiments.loop.trial.run_trial`)."""
        return ControlObservation(t=self._time(info) - self.stage_start, dt=self.task.control_timestep,
                                  q=info["q"][0].numpy(), p=self.reader.features(obs, info),
                                  p_star=self.targets[self.stage], stage=self.stage)

    def _observation(self, obs: Any, info: Mapping[str, Any]) -> np.ndarray:
        return policy_observation(self.control_observation(obs, info), self.layout)

    def _time(self, info: Mapping[str, Any]) -> float:
        return int(info["elapsed_steps"][0]) * self.task.control_timestep

    @staticmethod
    def _info(info: Mapping[str, Any]) -> dict[str, Any]:
        plain = {key: info[key][0].item() for key in INFO_KEYS}
        plain["is_success"] = bool(plain["success"])
        plain["fem_failure"] = not plain["fem_converged"]  # the env ends the episode on one
        return plain
