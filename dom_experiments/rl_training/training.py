"""Train an SB3 policy (PPO or SAC) on a sponge task's features; resumable; what ``tools/train_rl.py`` calls.

A run directory holds::

    train_rl.yaml                    the resolved config (a resumed run must match, except total_timesteps)
    checkpoints/step_<N>/            every ``checkpoint_every`` steps and at the end (see rl_checkpoint)
    best/                            the checkpoint with the best mean evaluation return so far
    final/                           the checkpoint at the end of training
    sessions/<k>_from_<N>/           per launch: session.json (command, commit, start and end), monitor/ (training
                                     episodes), eval/ (evaluation episodes: 0.monitor.csv, evaluations.npz)
    tensorboard/                     SB3's TensorBoard logs
    learning_curve.png

Launching :func:`train_policy` on a directory with checkpoints continues from the latest one up to
``total_timesteps``: the model is built from the config as for a new run, then the checkpoint's state dicts
(policy, optimizers), torch variables, step count, VecNormalize statistics and SAC's replay buffer are put into it
(:func:`control_plugins.rl.checkpoint.restore_training`; nothing is unpickled). A latest checkpoint in the old,
pickled format is refused with the command that converts it. Environments (``env``): ``batched``
(the default): all ``n_envs`` in one :class:`~dom_tasks.batched.env.BatchedSpongeEnv` in this process
(:mod:`dom_experiments.rl_training.batched_env`; the oracle's features, kinematic arms), the evaluation env a
second one of one env; ``maniskill``: one ManiSkill CPU env per process (``SubprocVecEnv``; ``DummyVecEnv`` for one
env) with any perception plugin, the evaluation env in this process.
"""

from __future__ import annotations

import logging
import re
import sys
from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import yaml
from mani_skill.utils.registration import REGISTERED_ENVS
from stable_baselines3.common.callbacks import EvalCallback, EveryNTimesteps
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecMonitor, VecNormalize

from control_plugins.rl import checkpoint as rl_checkpoint
from control_plugins.rl.checkpoint import ALGORITHMS, PolicyMetadata
from control_plugins.rl.features import OBSERVATION_LAYOUTS
from dom_experiments.rl_training.batched_env import make_batched_policy_env
from dom_experiments.rl_training.callbacks import ProgressCallback, SaveCheckpointCallback, save_model_checkpoint
from dom_experiments.rl_training.curves import best_eval_return, learning_curve_figure, session_dirs
from dom_experiments.rl_training.env import make_feature_env
from dom_experiments.rl_training.reward import PolicyReward
from dom_experiments.storage.files import write_json, write_text
from dom_experiments.storage.provenance import source_state
from dom_tasks.common.checks import require, require_integer

log = logging.getLogger(__name__)

CONFIG = "train_rl.yaml"
RESUMABLE_KEYS = ("total_timesteps", "progress", "fem_workers")
"""Config keys a resumed run may change (``fem_workers`` changes where the solves run, not what they give)."""
ENVS = ("batched", "maniskill")
"""The environments ``cfg["env"]`` chooses between (see the module)."""
EVAL_SEED_OFFSET = 10_000
"""Evaluation episodes use seeds ``seed + EVAL_SEED_OFFSET + i``, apart from the training envs' seeds."""
MONITOR_KEYS = ("is_success", "fem_failure", "seed", "error_norm")
"""Per training and evaluation episode in the Monitor logs, beside return, length and time: the last step's success,
failed solve and true error (m), and the episode's seed (the record that held-out seeds were never trained on)."""
STEP_DIR = re.compile(r"^step_(\d+)$")
SESSION_RECORD = "session.json"
"""Per session: the command, the source commit (and whether the checkout was dirty), start and end (UTC, steps)."""


def train_policy(cfg: Mapping[str, Any], run_dir: str | Path) -> Path:
    """Train per ``cfg`` (the resolved ``configs/train_rl.yaml``) into ``run_dir``; returns ``final/``.

    ``cfg`` keys: ``env`` (one of :data:`ENVS`), ``task`` and ``perception`` groups, ``algo`` (``ppo`` |
    ``sac``) with its SB3 keyword arguments under ``cfg[algo]``, ``observation`` (the layout), ``reward``
    (:class:`~dom_experiments.rl_training.reward.PolicyReward`'s fields), ``seed``, ``total_timesteps``, ``n_envs``,
    ``env_kwargs`` (override the task's), ``max_episode_steps``, ``normalize`` (VecNormalize's norm_obs,
    norm_reward, clip_obs, clip_reward), ``checkpoint_every``, ``save_replay_buffer``, ``eval`` (every, episodes,
    deterministic), ``device``, ``verbose``.
    """
    run_dir = Path(run_dir)
    algo = cfg["algo"]
    if algo not in ALGORITHMS:
        raise ValueError(f"algo must be one of {sorted(ALGORITHMS)}, got {algo!r}")
    require("env", cfg["env"], cfg["env"] in ENVS, f"one of {ENVS}")
    require("observation", cfg["observation"], cfg["observation"] in OBSERVATION_LAYOUTS,
            f"one of {OBSERVATION_LAYOUTS}")
    if cfg["env"] == "batched" and cfg["perception"]["name"] != "oracle":
        raise ValueError(f"env=batched gives the oracle's features; perception={cfg['perception']['name']} needs "
                         "env=maniskill (the camera and the perception plugin in each env's process)")
    for name in ("n_envs", "total_timesteps", "fem_workers"):
        require_integer(name, cfg[name], 1)
    if cfg["fem_workers"] > 1 and cfg["env"] != "batched":
        raise ValueError(f"fem_workers={cfg['fem_workers']} spreads the batched env's solves over processes; "
                         f"env={cfg['env']} runs one env per process already (leave fem_workers=1)")
    _check_same_run(cfg, run_dir)
    resume = latest_checkpoint(run_dir)
    start = 0 if resume is None else int(STEP_DIR.match(resume.name).group(1))
    session = run_dir / "sessions" / f"{len(session_dirs(run_dir)):03d}_from_{start:09d}"
    record = _start_session(session, start)
    envs = _vec_env(cfg, cfg["n_envs"], cfg["seed"], session / "monitor", cfg["fem_workers"])
    train_env = VecNormalize(envs, gamma=cfg[algo].get("gamma", 0.99), **cfg["normalize"])
    eval_env = VecNormalize(_vec_env(cfg, 1, cfg["seed"] + EVAL_SEED_OFFSET, session / "eval"),
                            training=False, norm_reward=False, clip_obs=cfg["normalize"]["clip_obs"])
    try:
        tensorboard = str(run_dir / "tensorboard")
        model = _load(cfg, resume, train_env, tensorboard) if resume else _new(cfg, train_env, tensorboard)
        metadata = PolicyMetadata(algo=algo, num_timesteps=start, speed_limit=train_env.get_attr("speed_limit")[0],
                                  observation_size=train_env.observation_space.shape[0],
                                  env_id=cfg["task"]["env_id"], perception=cfg["perception"]["name"],
                                  observation=cfg["observation"])
        callbacks = _callbacks(cfg, run_dir, session, metadata, eval_env, model.num_timesteps)
        remaining = cfg["total_timesteps"] - model.num_timesteps
        if remaining > 0:
            try:
                model.learn(remaining, callback=callbacks, reset_num_timesteps=resume is None, tb_log_name=algo)
            finally:  # keep what was learnt when interrupted, too
                save_model_checkpoint(_step_dir(run_dir, model.num_timesteps), model, metadata, _replay(cfg))
                write_json(session / SESSION_RECORD, {**record, "ended": _now(), "end_steps": model.num_timesteps})
        final = save_model_checkpoint(run_dir / "final", model, metadata)
    finally:
        train_env.close()
        eval_env.close()
    learning_curve_figure(run_dir, f"{cfg['task']['name']} / {cfg['perception']['name']} / {algo.upper()}",
                          REGISTERED_ENVS[cfg["task"]["env_id"]].cls.task_spec.success_threshold)
    return final


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The checkpoint directory with the most steps under ``run_dir/checkpoints``, or None (one a save was
    interrupted in, without ``policy.json``, is passed over); ``ValueError`` with the command that converts it if
    that one is in the old, pickled format."""
    def saved(p: Path) -> bool:
        return all((p / name).exists() for name in rl_checkpoint.FILES) or (p / rl_checkpoint.OLD_FILES[0]).exists()

    found = [(int(m.group(1)), p) for p in Path(run_dir, "checkpoints").glob("step_*") if (m := STEP_DIR.match(p.name))
             and saved(p)]
    if not found:
        return None
    return rl_checkpoint.check_directory(max(found)[1])


def _vec_env(cfg: Mapping[str, Any], n_envs: int, seed: int, monitor_dir: Path, fem_workers: int = 1) -> VecEnv:
    monitor_dir.mkdir(parents=True, exist_ok=True)
    task_kwargs = {**cfg["task"]["env_kwargs"], **cfg["env_kwargs"]}
    reward = PolicyReward(**cfg["reward"])
    if cfg["env"] == "batched":
        env = make_batched_policy_env(cfg["task"]["env_id"], n_envs, task_kwargs, seed, cfg["observation"], reward,
                                      cfg["max_episode_steps"], fem_workers)
        return VecMonitor(env, str(monitor_dir / "0.monitor.csv"), info_keywords=MONITOR_KEYS)
    env_kwargs = dict(env_id=cfg["task"]["env_id"], env_kwargs=task_kwargs, layout=cfg["observation"], reward=reward,
                      perception_cfg=cfg["perception"], max_episode_steps=cfg["max_episode_steps"])
    return make_vec_env(make_feature_env, n_envs, seed, env_kwargs=env_kwargs, monitor_dir=str(monitor_dir),
                        monitor_kwargs=dict(info_keywords=MONITOR_KEYS),
                        vec_env_cls=SubprocVecEnv if n_envs > 1 else DummyVecEnv)


def _new(cfg: Mapping[str, Any], env: VecNormalize, tensorboard: str):
    return ALGORITHMS[cfg["algo"]]("MlpPolicy", env, seed=cfg["seed"], device=cfg["device"], verbose=cfg["verbose"],
                                   tensorboard_log=tensorboard, **cfg[cfg["algo"]])


def _load(cfg: Mapping[str, Any], checkpoint: Path, env: VecNormalize, tensorboard: str):
    """A model built as :func:`_new`, then the checkpoint put into it and ``env`` (its normalisation)."""
    model = _new(cfg, env, tensorboard)
    rl_checkpoint.restore_training(checkpoint, model, env)
    log.info(f"resuming from {checkpoint} at {model.num_timesteps} steps")
    return model


def _callbacks(cfg, run_dir: Path, session: Path, metadata: PolicyMetadata, eval_env: VecNormalize,
               start: int) -> list:
    periodic = SaveCheckpointCallback(lambda steps: _step_dir(run_dir, steps), metadata, replay_buffer=_replay(cfg))
    best = SaveCheckpointCallback(lambda _: run_dir / "best", metadata)
    evaluation = EvalCallback(eval_env, n_eval_episodes=cfg["eval"]["episodes"],
                              eval_freq=max(cfg["eval"]["every"] // cfg["n_envs"], 1), log_path=str(session / "eval"),
                              deterministic=cfg["eval"]["deterministic"], callback_on_new_best=best,
                              verbose=cfg["verbose"])
    evaluation.best_mean_reward = best_eval_return(run_dir)  # a resumed run keeps its best
    every = EveryNTimesteps(cfg["checkpoint_every"], periodic)
    every.last_time_trigger = start  # counts from the resumed step
    return [every, evaluation, *([ProgressCallback(cfg["total_timesteps"], start)] if cfg["progress"] else [])]


def _replay(cfg: Mapping[str, Any]) -> bool:
    """Whether checkpoints hold the replay buffer (SAC, for resuming)."""
    return cfg["algo"] == "sac" and cfg["save_replay_buffer"]


def _start_session(session: Path, start: int) -> dict[str, Any]:
    """Write ``session.json`` (the launch: command, source commit, start time and step) and return it."""
    source = source_state()
    record = {"command": " ".join(sys.argv), "commit": source.commit, "dirty": source.dirty, "started": _now(),
              "start_steps": start}
    session.mkdir(parents=True, exist_ok=True)
    write_json(session / SESSION_RECORD, record)
    return record


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _step_dir(run_dir: Path, steps: int) -> Path:
    return run_dir / "checkpoints" / f"step_{steps:09d}"


def _check_same_run(cfg: Mapping[str, Any], run_dir: Path) -> None:
    """Write the config, or check that a resumed run directory was trained with the same one."""
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / CONFIG
    fixed = {k: v for k, v in cfg.items() if k not in RESUMABLE_KEYS}
    if path.exists():
        before = {k: v for k, v in yaml.safe_load(path.read_text()).items() if k not in RESUMABLE_KEYS}
        if before != fixed:
            changed = sorted(k for k in set(before) | set(fixed) if before.get(k) != fixed.get(k))
            raise ValueError(f"{run_dir} was trained with another config (differs in {', '.join(changed)}); "
                             "resume with the same overrides, or start a new run directory")
    write_text(path, yaml.safe_dump(dict(cfg), sort_keys=True))
