"""Small RL checkpoints for the checkpoint-format tests: PPO and SAC on a gymnasium env of the feature env's spaces
(observations ``(50,)``, unit actions ``(12,)``) that needs no simulator."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from control_plugins.rl.checkpoint import PolicyMetadata, save_checkpoint

OBSERVATIONS, ACTIONS, SPEED = 50, 12, 0.03


class TinyEnv(gym.Env):
    """Random observations, reward minus the action's norm, episodes of 8 steps."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (OBSERVATIONS,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (ACTIONS,), np.float32)

    def __init__(self):
        self.rng, self.steps = np.random.default_rng(0), 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.steps = 0
        return self.rng.normal(size=OBSERVATIONS).astype(np.float32), {}

    def step(self, action):
        self.steps += 1
        obs = self.rng.normal(size=OBSERVATIONS).astype(np.float32)
        return obs, -float(np.linalg.norm(action)), False, self.steps >= 8, {}


def tiny_model(algo: str) -> tuple[BaseAlgorithm, VecNormalize]:
    """An untrained ``algo`` model (small networks; SAC with a 64-step buffer) on a VecNormalize of
    :class:`TinyEnv` whose statistics are not the identity."""
    venv = VecNormalize(DummyVecEnv([TinyEnv]))
    rng = np.random.default_rng(1)
    venv.obs_rms.mean, venv.obs_rms.var = rng.normal(size=OBSERVATIONS), rng.uniform(0.1, 4.0, OBSERVATIONS)
    kwargs = dict(seed=0, device="cpu", policy_kwargs=dict(net_arch=[16]))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, **kwargs) if algo == "ppo" else \
        SAC("MlpPolicy", venv, buffer_size=64, learning_starts=4, batch_size=4, **kwargs)
    return model, venv


def tiny_checkpoint(directory: Path, algo: str = "ppo", replay_buffer: bool = False) -> Path:
    """A checkpoint directory of :func:`tiny_model` (SAC: after 8 steps, so its replay buffer holds some)."""
    model, venv = tiny_model(algo)
    if algo == "sac":
        model.learn(8)
    metadata = PolicyMetadata(algo, int(model.num_timesteps), SPEED, OBSERVATIONS, "Tiny-v0", "oracle")
    return save_checkpoint(directory, model, venv, metadata, replay_buffer=replay_buffer)
