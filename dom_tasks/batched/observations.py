"""The batched env's observations: what each ``obs_mode`` holds, its layout and its gymnasium space.

Public API: :data:`OBS_MODES`, :func:`state_layout`, :func:`observe`, :func:`observation_space`.

- ``"state"``: (E, 64) float32, the entries of :func:`state_layout` side by side: the joint positions ``q``
  (12) rad, the TCP poses ``tcp_poses`` (14: per arm position m and quaternion wxyz), the ROI ``features`` (18)
  and ``target_features`` (18) m (those of the ManiSkill env's ``info``), the ``stage`` (1) and the episode
  ``time`` (1) s.
- ``"features"``: a dict of the oracle's ground truth as the ManiSkill env's ``info`` gives it:
  ``material_points`` (E, M, 3), ``features`` and ``target_features`` (E, 18) m, plus ``q`` (E, 12) rad and
  ``stage`` (E, 1).

A ``"pointcloud"`` mode plugs in here: an entry of :data:`OBS_MODES`, its space in :func:`observation_space`
and its value in :func:`observe` (the Warp ray-cast camera's cloud of each env's deformed sponge).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from dom_tasks.common.joints import NUM_JOINTS
from dom_tasks.tasks.spec import SpongeTaskSpec

OBS_MODES = ("state", "features")
"""The observation modes of the batched env."""


def state_layout(spec: SpongeTaskSpec) -> tuple[tuple[str, int], ...]:
    """(name, width) of the ``"state"`` observation's entries, in order, for task ``spec``."""
    features = 3 * spec.roi_size
    return (("q", NUM_JOINTS), ("tcp_poses", 14), ("features", features), ("target_features", features),
            ("stage", 1), ("time", 1))


def observe(env, info: dict):
    """The observation of ``env`` (a :class:`~dom_tasks.batched.env.BatchedSpongeEnv`) in its ``obs_mode``,
    from the ``info`` of the same state."""
    stage = info["stage"].float()[:, None]
    if env.obs_mode == "features":
        return dict(material_points=info["material_points"], features=info["features"],
                    target_features=info["target_features"], q=info["q"].float(), stage=stage)
    time = info["elapsed_steps"].double()[:, None] / env.task_options.control_freq
    return torch.cat([info["q"], info["tcp_poses"].reshape(env.num_envs, -1), info["features"].double(),
                      info["target_features"].double(), stage.double(), time], dim=1).float()


def observation_space(obs_mode: str, spec: SpongeTaskSpec) -> gym.Space:
    """The gymnasium space of one env's observation in ``obs_mode``."""
    features = 3 * spec.roi_size
    if obs_mode == "features":
        unbounded = dict(low=-np.inf, high=np.inf, dtype=np.float32)
        return gym.spaces.Dict(material_points=gym.spaces.Box(shape=(spec.num_material_points, 3), **unbounded),
                               features=gym.spaces.Box(shape=(features,), **unbounded),
                               target_features=gym.spaces.Box(shape=(features,), **unbounded),
                               q=gym.spaces.Box(shape=(NUM_JOINTS,), **unbounded),
                               stage=gym.spaces.Box(0.0, len(spec.stages) - 1, (1,), np.float32))
    width = sum(size for _, size in state_layout(spec))
    return gym.spaces.Box(-np.inf, np.inf, (width,), np.float32)
