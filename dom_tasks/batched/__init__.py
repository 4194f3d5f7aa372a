"""Batched sponge envs: N envs of a dom task in one object, on the CPU or a CUDA device (issue 19).

Public API:

- :class:`BatchedSpongeEnv` (:mod:`dom_tasks.batched.env`): ``reset(seed, env_ids)``, ``step(q_dot (E, 12))``,
  ``advance_stage(env_ids)``; kinematic arms, one FEM solve of all envs per step, the ManiSkill task's own
  definitions (see its module docstring for what is modelled).
- :class:`BatchedSB3VecEnv` (:mod:`dom_tasks.batched.sb3`): stable-baselines3's ``VecEnv`` over it.
- :class:`BatchedGymVectorEnv` (:mod:`dom_tasks.batched.gym_vector`): gymnasium's ``VectorEnv`` over it.
- Pieces: :mod:`~dom_tasks.batched.kinematics` (forward and inverse kinematics of the two UR3s, torch),
  :mod:`~dom_tasks.batched.arms` (joint-velocity integration, clipping, limits), :mod:`~dom_tasks.batched.targets`
  (per-seed targets, cached), :mod:`~dom_tasks.batched.observations` (the observation modes),
  :mod:`~dom_tasks.batched.camera` (the ray-cast top camera of ``pointcloud``).

::

    import torch
    from dom_tasks.batched import BatchedSpongeEnv
    env = BatchedSpongeEnv("DOM-SlitOpen-v1", num_envs=16, device="cpu")   # or device="cuda:0"
    obs, info = env.reset(seed=list(range(16)))
    obs, reward, terminated, truncated, info = env.step(0.01 * torch.ones(16, 12))   # rad/s
    env.reset(env_ids=terminated | truncated)
"""

from dom_tasks.batched.env import OBS_MODES, REWARD_MODES, BatchedSpongeEnv, StepTimings
from dom_tasks.batched.gym_vector import BatchedGymVectorEnv
from dom_tasks.batched.sb3 import BatchedSB3VecEnv

__all__ = ["OBS_MODES", "REWARD_MODES", "BatchedGymVectorEnv", "BatchedSB3VecEnv", "BatchedSpongeEnv", "StepTimings"]
