"""The batched sponge env: ``num_envs`` copies of a dom task in one object, kinematic arms, one FEM for all.

Public API: :class:`BatchedSpongeEnv` (``reset``, ``step``, ``advance_stage``, ``sponge_cloud``, ``sponge_pixels``,
``material_jacobian``, ``feature_jacobian``), :data:`OBS_MODES`, :class:`StepTimings`.

Each step, for all envs at once: joint velocities (E, 12) rad/s -> clipped and integrated
(:class:`~dom_tasks.batched.arms.KinematicArms`) -> forward kinematics to the TCP poses (torch, on ``device``)
-> one ``SoftBodySim.solve`` of every env's sponge (Warp, on ``device``) -> stage switch, evaluation,
observations. The task is the ManiSkill task's own: its :class:`~dom_tasks.tasks.spec.SpongeTaskSpec`
(sponge, grasps, stages, ROI, threshold, episode length) placed by
:func:`~dom_tasks.tasks.placement.place_task_sponge`, targets drawn by
:func:`~dom_tasks.tasks.targets.draw_stage_target` (:class:`~dom_tasks.batched.targets.TargetSampler`: per
seed, cached), with the same :class:`~dom_tasks.tasks.options.SpongeTaskOptions`, counted, switched, scored and
rewarded by the same task core (:class:`~dom_tasks.tasks.core.TaskCore`, here of ``num_envs`` envs). What it
leaves out: rigid-body dynamics of the arms (the ManiSkill env's PhysX drives trail the commanded motion by
~1e-4 rad, see :mod:`dom_tasks.batched.arms`) and the rendered camera (Task A's marker check; the features
alone decide success, as in the ManiSkill env with ``render_backend="none"``); ``obs_mode="pointcloud"``
ray-casts the top camera's view of the sponges instead (:mod:`dom_tasks.batched.camera`).

Per env, as in the ManiSkill env: ``terminated`` = success or a failed FEM solve (a failed solve only, with
``terminate_on_success=False``), ``truncated`` = the task's ``max_episode_steps`` reached; nothing resets by
itself (``reset(env_ids=...)`` does; the SB3 and gymnasium adapters reset finished envs). A failed solve (after
the solver's retries, within ``fem_max_substeps`` and the time budget) refuses that env's step: its joints go back
to where they were, its sponge stays as it was, ``info["fail"]`` is True and ``info["fem_message"]`` holds the
solver's message; a further ``step`` raises RuntimeError naming the envs until they are reset. An env that was
never reset has no episode: ``step`` and ``advance_stage`` raise ``gymnasium.error.ResetNeeded`` naming it (as
gymnasium's order enforcing refuses the ManiSkill env's step before its reset).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
import torch
from gymnasium.error import ResetNeeded
from mani_skill.utils.registration import REGISTERED_ENVS

import dom_tasks.envs  # noqa: F401  (registers the tasks, whose classes hold their definitions)
from dom_tasks.batched.arms import KinematicArms
from dom_tasks.batched.camera import task_camera
from dom_tasks.batched.kinematics import DualArmKinematics
from dom_tasks.batched.observations import OBS_MODES, observation_space, observe, sponge_cloud, sponge_pixels
from dom_tasks.batched.targets import EpisodeTargets, TargetSampler
from dom_tasks.softbody import SoftBodySim, SolveStatus, TablePlane
from dom_tasks.softbody.sharded import ShardedSoftBodySim
from dom_tasks.tasks.core import TaskCore
from dom_tasks.tasks.feature_jacobian import SpongeJacobian
from dom_tasks.tasks.options import SpongeTaskOptions
from dom_tasks.tasks.placement import place_task_sponge
from dom_tasks.tasks.spec import SpongeTaskSpec
from dom_tasks.tasks.sponge_env import START_QPOS, SpongeTaskEnv

REWARD_MODES = ("dense", "normalized_dense")
"""``dense``: minus the ROI error norm (m) plus the task's success bonus; ``normalized_dense``: that over the
bonus (the ManiSkill env's two)."""


class StepTimings(NamedTuple):
    """Wall times of the last step, s: ``kinematics`` (action check, integration, forward kinematics),
    ``fem`` (the solve of all envs), ``rest`` (stage switch, evaluation), ``observation`` (in ``pointcloud`` mode
    chiefly the ray cast of all envs) and ``total``."""

    kinematics: float
    fem: float
    rest: float
    observation: float
    total: float


class BatchedSpongeEnv:
    """``num_envs`` envs of one dom task (see the module docstring).

    Args:
        task: a task id (``"DOM-SlitOpen-v1"``, ``"DOM-SquareGrab-v1"``, ``"DOM-LetterShape-v1"``).
        num_envs: E >= 1.
        device: ``"cpu"`` or ``"cuda:N"``: the FEM (Warp) and the arms (torch) run there; observations,
            rewards and info are torch tensors on the CPU.
        obs_mode: one of :data:`OBS_MODES`: ``"state"`` (E, 64) float32, ``"features"`` or ``"pointcloud"`` (dicts;
            see :mod:`dom_tasks.batched.observations`).
        reward_mode: one of :data:`REWARD_MODES`.
        max_episode_steps: control steps after which an episode is truncated (default: the task's, as
            ``gym.make`` gives the ManiSkill env).
        target_cache_size: seeds whose targets are kept (:class:`~dom_tasks.batched.targets.TargetSampler`).
        fem_workers: processes the envs' FEM solves are spread over (1: this one; more:
            :class:`~dom_tasks.softbody.sharded.ShardedSoftBodySim`, one Ray actor per shard of the envs, each on
            a core of its own; what that gains is in docs/softbody.md).
        terminate_on_success: end an episode at its first successful step (the ManiSkill env's episodes); False:
            only a failed solve or the time limit ends it (an RL policy that must learn to stay there).
        **task_options: :class:`~dom_tasks.tasks.options.SpongeTaskOptions` fields (as ``gym.make`` takes them;
            ``fem_device``, if given, must be ``device``). ``fem_time_budget_s`` is per env: the solve of all
            envs gets ``num_envs`` times it.

    Attributes:
        task_id, task_core (the task's options, counters and evaluation: :class:`~dom_tasks.tasks.core.TaskCore`),
        task_spec and task_options (the core's), max_episode_steps, geometry (the placed sponge, grasps,
        material points, ROI), num_envs, device, arms, sim (the E-env FEM: a SoftBodySim, or with ``fem_workers``
        > 1 a ShardedSoftBodySim), camera (the ray-cast top camera; ``pointcloud`` mode only, else None),
        targets (per env, its :class:`EpisodeTargets`),
        elapsed_steps, joint_limit_hits ((E,) int64 each), the core's counters stage, clipped_actions,
        fem_failed_at ((E,) int64 each; -1: no failure) and fem_messages (per env, the failed solve's message),
        fem_status (the last solve's), step_timings (:class:`StepTimings`), single_observation_space,
        single_action_space.

    A reset costs: the arms and the sponge put back at the start (copies), and the targets of each reset env's
    seed (cached: a look-up; a new seed: one equilibrium solve per stage on a one-env FEM, 0.2-2 s on a CPU
    core). The start equilibrium is solved once, at construction.
    """

    render_mode: str | None = None
    """No rendering (the vector adapters read it, as gymnasium's and SB3's envs have one)."""

    def __init__(self, task: str, num_envs: int = 1, device: str = "cpu", obs_mode: str = "state",
                 reward_mode: str = "dense", max_episode_steps: int | None = None, target_cache_size: int = 4096,
                 fem_workers: int = 1, terminate_on_success: bool = True, **task_options):
        if task not in REGISTERED_ENVS or not issubclass(REGISTERED_ENVS[task].cls, SpongeTaskEnv):
            tasks = [uid for uid, spec in REGISTERED_ENVS.items() if issubclass(spec.cls, SpongeTaskEnv)]
            raise ValueError(f"task must be one of {tasks}, got {task!r}")
        if not (isinstance(num_envs, int) and not isinstance(num_envs, bool) and num_envs >= 1):
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if obs_mode not in OBS_MODES:
            raise ValueError(f"obs_mode must be one of {OBS_MODES}, got {obs_mode!r}")
        if max_episode_steps is not None and not (isinstance(max_episode_steps, int) and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}")
        if not (isinstance(fem_workers, int) and not isinstance(fem_workers, bool) and 1 <= fem_workers <= num_envs):
            raise ValueError(f"fem_workers must be an integer in [1, num_envs = {num_envs}], got {fem_workers!r}")
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {reward_mode!r}")
        if task_options.get("fem_device", device) != device:
            raise ValueError(f"fem_device={task_options['fem_device']!r} differs from device={device!r}: the batched "
                             "env runs its FEM on its device")
        options = SpongeTaskOptions.from_keywords({**task_options, "fem_device": device})
        task_class: type[SpongeTaskEnv] = REGISTERED_ENVS[task].cls
        self.task_id, spec = task, task_class.task_spec
        self.num_envs, self.device = num_envs, torch.device(device)
        self.obs_mode, self.reward_mode = obs_mode, reward_mode
        if not isinstance(terminate_on_success, bool):
            raise ValueError(f"terminate_on_success must be True or False, got {terminate_on_success!r}")
        self.terminate_on_success = terminate_on_success
        self.max_episode_steps = spec.max_episode_steps if max_episode_steps is None else max_episode_steps
        self.geometry = geometry = place_task_sponge(spec, options.mesh_pitch)
        self.task_core = TaskCore(spec, options, geometry.roi, task_class.success_bonus, num_envs)
        obstacles = (TablePlane(0.0), *(() if spec.obstacles is None else spec.obstacles(geometry.rest_to_world)))
        self.arms = KinematicArms(geometry.layout, num_envs, options.joint_speed_clip, options.control_freq, device)
        # PhysX keeps joint positions in float32: the ManiSkill env's arms start at START_QPOS rounded so
        self.start_q = torch.as_tensor(START_QPOS.astype(np.float32), dtype=torch.float64)
        start_poses = self.arms.kinematics.tcp_poses(self.start_q[None].to(self.device)).cpu().numpy()

        def make_sim(envs: int, budget: float | None, workers: int = 1) -> SoftBodySim | ShardedSoftBodySim:
            settings = replace(options.solver_settings(), time_budget=budget)
            arguments = dict(device=device, num_envs=envs, obstacles=obstacles, settings=settings)
            sim = (SoftBodySim(geometry.mesh, options.material, **arguments) if workers == 1 else
                   ShardedSoftBodySim(geometry.mesh, options.material, **arguments, workers=workers))
            for ids, pose in zip(geometry.grasp_ids, start_poses[0], strict=True):
                sim.add_grasp(ids, pose)
            return sim

        reset_sim = make_sim(1, options.fem_reset_time_budget_s)
        status = reset_sim.solve(start_poses)
        if not status.converged.all():
            raise RuntimeError(f"the sponge found no equilibrium at the start pose: {status}")
        self.start_positions = reset_sim.positions[0]
        step_budget = None if options.fem_time_budget_s is None else num_envs * float(options.fem_time_budget_s)
        self.sim = make_sim(num_envs, step_budget, fem_workers)
        self.sampler = TargetSampler(spec, reset_sim, self.start_positions,
                                     DualArmKinematics(geometry.layout.base_poses()), START_QPOS,
                                     geometry.material_points, options.target_scale, task_class.TARGET_ATTEMPTS,
                                     target_cache_size)
        self._main_rng = np.random.RandomState()
        self.targets: list[EpisodeTargets | None] = [None] * num_envs
        self._target_points = np.zeros((num_envs, len(spec.stages), spec.num_material_points, 3), np.float32)
        self.elapsed_steps = torch.zeros(num_envs, dtype=torch.int64)
        self.joint_limit_hits = torch.zeros(num_envs, dtype=torch.int64)
        self.fem_status: SolveStatus | None = None
        self.step_timings: StepTimings | None = None
        clip = options.joint_speed_clip
        self.single_action_space = gym.spaces.Box(-clip, clip, (12,), np.float32)
        self.single_observation_space = observation_space(obs_mode, spec, options)
        self.camera = task_camera(spec, options, geometry, num_envs, device) if obs_mode == "pointcloud" else None
        self._jacobian: SpongeJacobian | None = None  # made by the first material_jacobian()

    @property
    def task_spec(self) -> SpongeTaskSpec:
        """The task (the core's)."""
        return self.task_core.spec

    @property
    def task_options(self) -> SpongeTaskOptions:
        """The task options (the core's; ``fem_device`` is :attr:`device`)."""
        return self.task_core.options

    @property
    def stage(self) -> torch.Tensor:
        """(E,) int64, each env's current stage (the core's)."""
        return self.task_core.stage

    @property
    def clipped_actions(self) -> torch.Tensor:
        """(E,) int64, each episode's clipped action components (the core's)."""
        return self.task_core.clipped_actions

    @property
    def fem_failed_at(self) -> torch.Tensor:
        """(E,) int64, the step of the failed solve that ended each env's episode, -1: none (the core's)."""
        return self.task_core.fem_failed_at

    @property
    def fem_messages(self) -> list[str]:
        """Per env, the message of the failed solve that ended its episode, "" while it goes on (the core's)."""
        return self.task_core.fem_messages

    # ------------------------------------------------------------------ episodes
    def reset(self, seed=None, env_ids=None, options: dict | None = None) -> tuple[Any, dict]:
        """Start new episodes in envs ``env_ids`` (a sequence or tensor of indices, or a (E,) bool mask;
        default all); the other envs are left as they are. ``seed``: None (random), an int (the first reset
        env gets it, the others seeds drawn from it as ManiSkill does), or one int per reset env. Returns the
        observation and info of all envs (``info["reset"]`` (E,) bool marks the envs reset;
        ``info["target_material_points"]`` (E, stages, M, 3) m)."""
        if options:
            raise ValueError(f"reset: options are not used by the batched env, got {options!r}")
        envs = self._env_ids(env_ids)
        seeds = self._seeds(seed, len(envs))
        for env, env_seed in zip(envs.tolist(), seeds, strict=True):
            self.targets[env] = self.sampler(env_seed)
            self._target_points[env] = np.stack([stage.material_points for stage in self.targets[env].stages])
        self.arms.reset(envs.to(self.device), self.start_q)
        self.sim.reset(envs.numpy(), positions=self.start_positions)
        self.task_core.start_episodes(envs)
        for counter in (self.elapsed_steps, self.joint_limit_hits):
            counter[envs] = 0
        reset = torch.zeros(self.num_envs, dtype=torch.bool)
        reset[envs] = True
        info = self._evaluate(torch.zeros(self.num_envs, dtype=torch.bool), self._material_points(),
                              self.arms.tcp_poses().cpu())
        info.update(reset=reset, target_material_points=torch.from_numpy(self._target_points.copy()))
        return observe(self, info), info

    def step(self, action) -> tuple[Any, torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        """One control step of every env: ``action`` (E, 12) rad/s (or (12,) for all, or the dict
        ``{"ur3-0": ..., "ur3-1": ...}``); refused before anything moves if it is not (TypeError, ValueError:
        :meth:`KinematicArms.check <dom_tasks.batched.arms.KinematicArms.check>`), if an env was never reset
        (``ResetNeeded``) or ended on a failed solve (RuntimeError). Returns ``obs``, ``reward`` (E,) float32,
        ``terminated``, ``truncated`` (E,) bool and ``info`` (E, ...) tensors."""
        self._require_episodes("step", torch.arange(self.num_envs))
        failed_before = self.task_core.ended_envs()
        if len(failed_before):
            first = int(failed_before[0])
            raise RuntimeError(f"env(s) {failed_before.tolist()} ended on a failed FEM solve (at step(s) "
                               f"{self.fem_failed_at[failed_before].tolist()}: {self.fem_messages[first]}); reset "
                               "them (reset(env_ids=...))")
        start = time.perf_counter()
        checked = self.arms.check(action)
        q_before = self.arms.q.clone()
        arm_step = self.arms.step(checked)
        poses = self.arms.tcp_poses().cpu()
        kinematics_done = time.perf_counter()
        self.fem_status = status = self.sim.solve(poses.numpy())
        fem_done = time.perf_counter()
        failed = torch.from_numpy(~status.converged)
        self.arms.q[failed.to(self.device)] = q_before[failed.to(self.device)]  # the sponge kept its state too
        if failed.any():
            poses = self.arms.tcp_poses().cpu()
        self.task_core.count_clipped(arm_step.clipped)
        self.joint_limit_hits += arm_step.at_limit
        self.elapsed_steps += 1
        self.task_core.record_failures(failed, self.elapsed_steps, status.message)
        points = self._material_points()
        self.task_core.switch_stages(points, self._target_points, ~failed)
        info = self._evaluate(failed, points, poses)
        evaluated = time.perf_counter()
        obs = observe(self, info)
        observed = time.perf_counter()
        reward = self.task_core.reward(info, normalized=self.reward_mode == "normalized_dense")
        terminated = info["success"] | info["fail"] if self.terminate_on_success else info["fail"].clone()
        truncated = self.elapsed_steps >= self.max_episode_steps
        end = time.perf_counter()
        self.step_timings = StepTimings(kinematics_done - start, fem_done - kinematics_done,
                                        end - fem_done - (observed - evaluated), observed - evaluated, end - start)
        return obs, reward, terminated, truncated, info

    def advance_stage(self, env_ids=None) -> None:
        """Move envs ``env_ids`` (default all) to their next stage now (what ``stage_switch="perceived"`` leaves
        to the caller); nothing changed and ValueError if one of them is in its last stage, ``ResetNeeded`` if one
        was never reset."""
        envs = self._env_ids(env_ids)
        self._require_episodes("advance_stage", envs)
        last = self.task_core.advance_stage(envs)
        if len(last):
            raise ValueError(f"advance_stage: env(s) {last.tolist()} already in the last stage "
                             f"({self.task_core.num_stages - 1})")

    def sponge_cloud(self, obs: dict, env_index: int = 0) -> np.ndarray:
        """Env ``env_index``'s sponge camera points (M, 3) float32 world m from a ``"pointcloud"`` observation
        (:func:`~dom_tasks.batched.observations.sponge_cloud`; as the ManiSkill env's ``sponge_cloud(obs)``)."""
        return sponge_cloud(obs, env_index)

    def sponge_pixels(self, obs: dict, env_index: int = 0) -> np.ndarray:
        """The pixels (M,) that saw :meth:`sponge_cloud`'s points (as the ManiSkill env's ``sponge_pixels(obs)``)."""
        return sponge_pixels(obs, env_index)

    # ------------------------------------------------------------------ evaluation
    def material_points(self) -> torch.Tensor:
        """(E, M, 3) float32 current positions of the material points, m."""
        return torch.from_numpy(self._material_points())

    def material_jacobian(self, env_ids=None) -> torch.Tensor:
        """(E', 3 M, 12) float64 m/rad: d material points / d joint positions of envs ``env_ids`` (indices or a
        (E,) bool mask, default all: E' of them) at their current equilibria, rows 3 p + c (point p, axis c),
        columns the action's joints (:mod:`dom_tasks.tasks.feature_jacobian`; exact in this env, whose arms
        are their kinematics). Valid after reset and every step; ``ResetNeeded`` for an env never reset,
        RuntimeError for one whose episode ended on a failed solve. Costs one Hessian assembly and one
        factorisation per env (docs/softbody.md)."""
        jacobian, envs = self._jacobian_of("material_jacobian", env_ids)
        return torch.from_numpy(jacobian.material(self.arms.q[envs.to(self.device)], envs.numpy()))

    def feature_jacobian(self, env_ids=None) -> torch.Tensor:
        """(E', 3 R, 12) float64 m/rad: the ROI features' rows of :meth:`material_jacobian` (``info["features"]``'s
        order; the task's ROI, the same in every stage)."""
        jacobian, envs = self._jacobian_of("feature_jacobian", env_ids)
        return torch.from_numpy(jacobian.features(self.arms.q[envs.to(self.device)], envs.numpy()))

    def _jacobian_of(self, call: str, env_ids) -> tuple[SpongeJacobian, torch.Tensor]:
        """The sponge's :class:`~dom_tasks.tasks.feature_jacobian.SpongeJacobian` (made at the first call) and
        ``env_ids`` as indices, after ``call``'s refusals (an env never reset, or ended on a failed solve)."""
        envs = self._env_ids(env_ids)
        self._require_episodes(call, envs)
        failed = [env for env in envs.tolist() if int(self.fem_failed_at[env]) >= 0]
        if failed:
            raise RuntimeError(f"{call}: env(s) {failed} ended on a failed FEM solve (at step(s) "
                               f"{self.fem_failed_at[failed].tolist()}): no equilibrium at their joints; reset them")
        if self._jacobian is None:
            self._jacobian = SpongeJacobian(self.sim, self.arms.kinematics, self.geometry.material_points,
                                            self.task_core.roi)
        return self._jacobian, envs

    def _material_points(self) -> np.ndarray:
        positions = self.sim.positions_torch()
        return self.geometry.material_points.positions_torch(positions).cpu().numpy().astype(np.float32)

    def _evaluate(self, failed: torch.Tensor, points: np.ndarray, poses: torch.Tensor) -> dict:
        """The task core's evaluation (:meth:`TaskCore.evaluate <dom_tasks.tasks.core.TaskCore.evaluate>`, the
        ManiSkill env's ``info`` entries per env) with this env's ``q`` (E, 12) rad and ``tcp_poses`` (E, 2, 7),
        its ``joint_limit_hits`` and ``elapsed_steps``, and ``fem_message`` a list of E str; ``failed`` (E,) bool
        are this step's failed solves, ``points`` (E, M, 3) float32 the current material points, ``poses`` the TCP
        poses."""
        evaluation = self.task_core.evaluate(points, self._target_points, failed)
        return evaluation.info(dict(q=self.arms.q.cpu().clone(), tcp_poses=poses),
                               dict(joint_limit_hits=self.joint_limit_hits.clone(),
                                    elapsed_steps=self.elapsed_steps.clone()), list(self.fem_messages))

    # ------------------------------------------------------------------ helpers
    def _env_ids(self, env_ids) -> torch.Tensor:
        """``env_ids`` (None, indices or a (E,) bool mask) as sorted unique int64 indices; ValueError if out of
        range."""
        if env_ids is None:
            return torch.arange(self.num_envs)
        ids = torch.as_tensor(np.asarray(env_ids.cpu() if hasattr(env_ids, "cpu") else env_ids))
        if ids.dtype == torch.bool:
            if ids.shape != (self.num_envs,):
                raise ValueError(f"env_ids as a mask must have shape ({self.num_envs},), got {tuple(ids.shape)}")
            return torch.nonzero(ids)[:, 0]
        if ids.dtype.is_floating_point or ids.ndim > 1 or ((ids < 0) | (ids >= self.num_envs)).any():
            raise ValueError(f"env_ids must be indices in [0, {self.num_envs}) or a bool mask, got {env_ids!r}")
        return torch.unique(ids.reshape(-1).long())

    def _require_episodes(self, call: str, envs: torch.Tensor) -> None:
        """``ResetNeeded`` naming ``call`` and the envs of ``envs`` (int64 indices) that were never reset."""
        never = [env for env in envs.tolist() if self.targets[env] is None]
        if never:
            what = "reset()" if len(never) == self.num_envs else f"reset(env_ids={never})"
            raise ResetNeeded(f"{call}: env(s) {never} never reset: call {what} first")

    def _seeds(self, seed, count: int) -> list[int]:
        if seed is None:
            return self._main_rng.randint(2**31, size=count).tolist()
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed), *np.random.RandomState(int(seed)).randint(2**31, size=count - 1).tolist()]
        seeds = [int(value) for value in seed]
        if len(seeds) != count:
            raise ValueError(f"reset: {len(seeds)} seeds for {count} env(s) being reset")
        return seeds
