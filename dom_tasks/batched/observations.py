"""The batched env's observations: what each ``obs_mode`` holds, its layout and its gymnasium space.

Public API: :data:`OBS_MODES`, :func:`state_layout`, :func:`observe`, :func:`observation_space`,
:func:`sponge_cloud`, :func:`sponge_pixels`.

- ``"state"``: (E, 64) float32, the entries of :func:`state_layout` side by side: the joint positions ``q``
  (12) rad, the TCP poses ``tcp_poses`` (14: per arm position m and quaternion wxyz), the ROI ``features`` (18)
  and ``target_features`` (18) m (those of the ManiSkill env's ``info``), the ``stage`` (1) and the episode
  ``time`` (1) s.
- ``"features"``: a dict of the oracle's ground truth as the ManiSkill env's ``info`` gives it:
  ``material_points`` (E, M, 3), ``features`` and ``target_features`` (E, 18) m, plus ``q`` (E, 12) rad and
  ``stage`` (E, 1).

- ``"pointcloud"``: a dict of the ``"state"`` observation (``state`` (E, 64)) and the ray-cast top camera's view
  of each env's sponge (:mod:`dom_tasks.batched.camera`): ``points`` (E, H * W, 3) float32 world m per pixel
  (row-major from the top left; 0 where the pixel does not see the sponge) and ``hit`` (E, H * W) bool, the
  pixels that see it. Fixed shapes with a mask rather than a list of (M_i, 3) clouds, so that the observation
  has a gymnasium space, stacks in the vector adapters and slices per env like the other modes (as ManiSkill's
  own ``xyzw`` and ``segmentation``); :func:`sponge_cloud` takes one env's (M_i, 3) cloud out of it, the points
  ``capture_object_cloud`` gives for the ManiSkill env's sponge, in the same pixel order. With the
  ``depth_noise`` task option the frame is a D435-class camera's (:meth:`RaycastCamera.add_noise
  <dom_tasks.scene.raycast_camera.RaycastCamera.add_noise>`), each env's noise drawn from the generator of its
  episode's seed and step (:func:`~dom_tasks.scene.depth_noise.depth_noise_rng`, as the ManiSkill env's).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from dom_tasks.batched.camera import task_occluders
from dom_tasks.common.joints import NUM_JOINTS
from dom_tasks.scene.depth_noise import depth_noise_rng
from dom_tasks.tasks.options import SpongeTaskOptions
from dom_tasks.tasks.spec import SpongeTaskSpec

OBS_MODES = ("state", "features", "pointcloud")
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
    state = torch.cat([info["q"], info["tcp_poses"].reshape(env.num_envs, -1), info["features"].double(),
                       info["target_features"].double(), stage.double(), time], dim=1).float()
    if env.obs_mode == "state":
        return state
    frame = env.camera.cast(env.sim.positions_warp, task_occluders(env.task_spec, env.geometry, info["tcp_poses"],
                                                                    info["q"]))
    noise = env.task_options.depth_noise
    if noise is not None:
        seeds = [0 if targets is None else targets.seed for targets in env.targets]  # 0: an env never reset
        rngs = [depth_noise_rng(seed, step) for seed, step in zip(seeds, info["elapsed_steps"].tolist(), strict=True)]
        frame = env.camera.add_noise(frame, noise, rngs)
    return dict(state=state, points=frame.points.cpu(), hit=frame.hit.cpu())


def sponge_cloud(obs: dict, env_index: int = 0) -> np.ndarray:
    """The sponge's camera points (M, 3) float32 world m of env ``env_index`` from a ``"pointcloud"`` observation
    (of all envs, as the batched env returns it)."""
    if not isinstance(obs, dict) or "hit" not in obs:
        raise ValueError("sponge_cloud needs a \"pointcloud\" observation (a dict with points and hit)")
    if not 0 <= env_index < len(obs["hit"]):
        raise IndexError(f"env_index must be in [0, {len(obs['hit'])}), got {env_index}")
    return obs["points"][env_index][obs["hit"][env_index]].numpy()


def sponge_pixels(obs: dict, env_index: int = 0) -> np.ndarray:
    """The row-major pixel indices (M,) int64 that saw :func:`sponge_cloud`'s points (the same arguments), in its
    order."""
    sponge_cloud(obs, env_index)  # the same checks
    return np.flatnonzero(obs["hit"][env_index].numpy())


def observation_space(obs_mode: str, spec: SpongeTaskSpec, options: SpongeTaskOptions) -> gym.Space:
    """The gymnasium space of one env's observation in ``obs_mode`` (``options``: the camera's size)."""
    features = 3 * spec.roi_size
    if obs_mode == "features":
        unbounded = dict(low=-np.inf, high=np.inf, dtype=np.float32)
        return gym.spaces.Dict(material_points=gym.spaces.Box(shape=(spec.num_material_points, 3), **unbounded),
                               features=gym.spaces.Box(shape=(features,), **unbounded),
                               target_features=gym.spaces.Box(shape=(features,), **unbounded),
                               q=gym.spaces.Box(shape=(NUM_JOINTS,), **unbounded),
                               stage=gym.spaces.Box(0.0, len(spec.stages) - 1, (1,), np.float32))
    width = sum(size for _, size in state_layout(spec))
    state = gym.spaces.Box(-np.inf, np.inf, (width,), np.float32)
    if obs_mode == "state":
        return state
    pixels = options.camera_pixels
    return gym.spaces.Dict(state=state, points=gym.spaces.Box(-np.inf, np.inf, (pixels, 3), np.float32),
                           hit=gym.spaces.MultiBinary(pixels))
