"""The typed schema of ``tools/train_rl.py``'s config (``configs/train_rl.yaml``): every key, its type and its
default, in one place. A wrong type (``n_envs=many``) or an unknown key (``eval.nope=1``) is refused at
composition, naming the key and the value. ``ppo`` and ``sac`` are SB3's keyword arguments of the algorithm
(``stable_baselines3.PPO`` / ``SAC``), which SB3 checks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from dom_experiments.config.plugin_schema import SCHEMA_GROUP
from dom_experiments.loop.schema import TaskSchema
from dom_experiments.rl_training.reward import PolicyReward


@dataclass
class NormalizeSchema:
    """``stable_baselines3.common.vec_env.VecNormalize``'s options, saved with each checkpoint."""

    norm_obs: bool = True
    norm_reward: bool = True
    clip_obs: float = 10.0
    clip_reward: float = 10.0


@dataclass
class EvalSchema:
    """SB3's ``EvalCallback`` on a separate env (seeds ``seed + 10000 + i``).

    Attributes:
        every: environment steps between evaluations.
        episodes: episodes per evaluation.
        deterministic: the policy's mean action.
    """

    every: int = 10_000
    episodes: int = 5
    deterministic: bool = True


def _net_arch() -> dict[str, Any]:
    return {"net_arch": [256, 256]}


@dataclass
class TrainRLToolSchema:
    """``configs/train_rl.yaml``.

    Attributes:
        task: the ``configs/task`` option trained on.
        perception: the features' perception (``oracle``; Key-Grid needs ``env=maniskill``, ``perception=keygrid``
            with its weights, ``env_kwargs.obs_mode=pointcloud`` and ``env_kwargs.render_backend=sapien_cpu``: it
            reads the camera, much slower).
        env: ``batched``: ``n_envs`` sponges in one process (oracle features, kinematic arms); ``maniskill``: one
            ManiSkill env per process, any perception (SubprocVecEnv).
        algo: ``ppo`` or ``sac``.
        observation: the policy's observation layout (:data:`control_plugins.rl.features.OBSERVATION_LAYOUTS`):
            ``error`` (goal-conditioned ``[e, q, stage]``) or ``features`` (``[p, p*, q, stage, t]``).
        reward: :class:`~dom_experiments.rl_training.reward.PolicyReward` (weights, whether success ends an episode).
        seed: the policy's and the training envs' seed.
        total_timesteps: environment steps in total (a resumed run continues up to this).
        n_envs: envs stepped together (``env=maniskill``: one process each).
        fem_workers: ``env=batched``: processes the envs' FEM solves are spread over (Ray actors, a core each; 2 on
            a 2-core machine: docs/softbody.md measures it). A resumed run may change it.
        max_episode_steps: control steps per episode; None = the task's (Task A: 400 = 40 s). 100 (10 s): oracle PPC
            converges on Task A in 3-4 s, and the policy has no clock, so it acts the same in a longer trial; the
            two-stage tasks B and C need more (``max_episode_steps=250``).
        env_kwargs: overrides of the task's env_kwargs for training speed: no rendering (``obs_mode=state``,
            ``render_backend=none``), so success counts the features only (Task A's marker check needs the camera),
            and the coarse sponge (``mesh_pitch=0.02``: 240 nodes instead of 1,395, docs/softbody.md measures it);
            the policy is evaluated on the default sponge (docs/rl.md).
        normalize: :class:`NormalizeSchema`.
        checkpoint_every: environment steps between checkpoints.
        save_replay_buffer: SAC: keep the replay buffer in ``checkpoints/`` (for resuming).
        eval: :class:`EvalSchema`.
        device: torch device of the policy.
        verbose: SB3's verbosity (1 prints its tables; the progress bar is apart).
        progress: a progress bar of the environment steps, with the recent episodes' success rate.
        torch_threads: the policy's torch threads (the envs take the other cores).
        resume: a run directory to continue.
        ppo, sac: the algorithm's SB3 keyword arguments. SAC's ``gamma`` 0.95 (a 20-step horizon: the progress
            term gives each step its effect) and ``gradient_steps`` 8 per step of the ``n_envs`` envs (an update
            for every 2 transitions); docs/rl.md measures the choices.
    """

    task: TaskSchema = field(default_factory=TaskSchema)
    perception: Any = "???"
    env: str = "batched"
    algo: str = "sac"
    observation: str = "error"
    reward: PolicyReward = field(default_factory=PolicyReward)
    seed: int = 0
    total_timesteps: int = 100_000
    n_envs: int = 16
    fem_workers: int = 1
    max_episode_steps: Optional[int] = 100  # noqa: UP045  (OmegaConf reads typing.Optional)
    env_kwargs: dict[str, Any] = field(default_factory=lambda: {"obs_mode": "state", "render_backend": "none",
                                                                "mesh_pitch": 0.02})
    normalize: NormalizeSchema = field(default_factory=NormalizeSchema)
    checkpoint_every: int = 10_000
    save_replay_buffer: bool = True
    eval: EvalSchema = field(default_factory=EvalSchema)
    device: str = "cpu"
    verbose: int = 0
    progress: bool = True
    torch_threads: int = 1
    resume: Optional[str] = None  # noqa: UP045
    ppo: dict[str, Any] = field(default_factory=lambda: {
        "learning_rate": 3.0e-4, "n_steps": 1024, "batch_size": 64, "n_epochs": 10, "gamma": 0.99,
        "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0, "policy_kwargs": _net_arch()})
    sac: dict[str, Any] = field(default_factory=lambda: {
        "learning_rate": 3.0e-4, "buffer_size": 200_000, "learning_starts": 1000, "batch_size": 256, "tau": 0.005,
        "gamma": 0.95, "train_freq": 1, "gradient_steps": 8, "policy_kwargs": _net_arch()})


def store_schemas() -> None:
    """Store ``schema/tool/train_rl`` in Hydra's ConfigStore."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group=f"{SCHEMA_GROUP}/tool", name="train_rl", node=TrainRLToolSchema,
                                 provider="dom")
