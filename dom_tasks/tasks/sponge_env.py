"""Base of the sponge tasks: two UR3s hold a Warp FEM sponge above a table, under a top camera.

Each control step: joint velocities (12,) rad/s -> PhysX moves the arms -> the two TCP poses ->
``SoftBodySim.solve`` (one quasi-static equilibrium per control step, the paper's Assumption 2; the clamps'
nodes move rigidly with the TCPs, Assumption 1) -> the sponge's render mesh -> sensors.

Observations follow ManiSkill (``obs_mode="state"`` / ``"pointcloud"`` / ...); privileged ground truth is in
``info``: ``material_points`` (1, 32, 3) m, the ROI ``features`` (1, 18) and ``target_features``, errors,
stage, success, whether the FEM converged (its full status, with timings, is ``env.fem_status``). At reset,
``info`` also holds, per stage, ``target_clouds`` (the camera's sponge points (M, 3) m at the target, when
rendering) with their ``target_pixels`` (M,) (the row-major pixels that saw them) and ``target_material_points``
(1, stages, 32, 3) m.

Actions: a flat (12,) or (1, 12) array (left arm first) or ManiSkill's dict ``{"ur3-0": (6,), "ur3-1": (6,)}``,
rad/s. Checked before anything is counted or sent (:func:`~dom_tasks.agents.dual_arm.check_action`): another
type (a string, None) raises TypeError; another shape or key set, a NaN or inf ("non-finite") or a component
more than 1e6 times the speed limit raises ValueError, naming what was received, the shapes allowed and the
limit. Components beyond the limit by less are clipped and counted in ``info["clipped_actions"]`` (the
episode's total). ``env.step_timings`` holds the last step's wall times, s: ``physx``, ``fem``,
``render_mesh`` and ``total`` (the rest of ``total`` is evaluation, rendering and observations).

A failed FEM solve ends the episode (:meth:`SpongeTaskEnv.step`): the solver retries it with more sub-steps
within ``fem_max_substeps`` and ``fem_time_budget_s``; if it still fails, the step is undone (arms back to
where they were, the sponge unchanged), ``info["fail"]`` is True (so ``terminated``), ``info["fem_converged"]``
False and ``info["fem_message"]`` the solver's message; a further step raises RuntimeError until ``reset``.

The env state is the whole task (:meth:`SpongeTaskEnv.get_state_dict`): the arms, the sponge's FEM state
(with what its solver carries between steps), the stage and counters, the episode's targets; ``get_state`` is
it flat, float64, and ``set_state`` / ``set_state_dict`` put it back, so ``RecordEpisode`` records it and
ManiSkill's ``replay_trajectory`` replays an episode.

Task options (:class:`~dom_tasks.tasks.options.SpongeTaskOptions`, ``gym.make`` keywords) are
``env.task_options``. One env per process: ``num_envs`` must be 1 (see :data:`ONLY_ENV`). The task's contract
(options, counters, stage switch, evaluation, reward) is its task core's (:attr:`SpongeTaskEnv.task_core`, a
:class:`~dom_tasks.tasks.core.TaskCore` of one env), the same as the batched env's.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import replace
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import sapien
import torch
from mani_skill.agents.multi_agent import MultiAgent
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.structs.types import SimConfig

from dom_tasks.agents import (
    READY_QPOS,
    action_dict,
    arms_state,
    check_action,
    flat_qpos,
    reset_arms,
    restore_arms,
    tcp_poses,
)
from dom_tasks.agents.dual_arm import arms_drive_state, set_arms_drive_state
from dom_tasks.scene.camera import (
    CAMERA_UID,
    add_position_noise,
    capture_object_cloud,
    focal_px,
    select_pixels,
    select_points,
    top_camera_config,
)
from dom_tasks.scene.depth_noise import depth_noise_rng
from dom_tasks.scene.sponge_render import SpongeRenderMesh
from dom_tasks.softbody import SoftBodySim, SolveStatus, TablePlane
from dom_tasks.tasks.core import TaskCore
from dom_tasks.tasks.feature_jacobian import SpongeJacobian
from dom_tasks.tasks.options import SpongeTaskOptions
from dom_tasks.tasks.placement import place_task_sponge
from dom_tasks.tasks.spec import SpongeTaskSpec
from dom_tasks.tasks.surface_error import SurfaceSplit, TriangleSurface, surface_split
from dom_tasks.tasks.targets import ArmIK, draw_stage_target, reach_offsets

TABLE_HALF_SIZE = (0.6, 0.4, 0.02)
"""m: the table top is at z = 0, where the arms' bases stand."""

ONLY_ENV = 0
"""The index of the env in ManiSkill's batched arrays (``(num_envs, ...)``) and in the FEM's: a
:class:`SpongeTaskEnv` holds one sponge, in one PhysX CPU scene, so ``num_envs == 1`` (refused otherwise at
construction) and every ``[ONLY_ENV]`` below is that one env, not a choice among several."""

START_QPOS = np.concatenate([READY_QPOS, READY_QPOS])
"""(12,) rad: both arms in the ``ready`` keyframe, the start of every episode."""


TARGET_STATE_KEYS = ("qpos", "tcp_poses", "material_points", "positions")
"""The entries of a target (:meth:`SpongeTaskEnv._stage_target`) that the env state holds."""

RESTORED_FAILURE = "the restored state's episode had ended on a failed FEM solve"
"""The failure message of an episode restored (:meth:`SpongeTaskEnv.set_state_dict`) after its failed solve."""


def unflatten_state(template: dict, flat: torch.Tensor) -> dict:
    """The state dict of the nested layout of ``template`` (leaves (1, D_i)) read from ``flat`` (1, sum D_i),
    in ``template``'s order: the inverse of ManiSkill's ``flatten_state_dict``."""
    state, start = {}, 0
    for key, value in template.items():
        if isinstance(value, dict):
            size = sum(leaf.shape[-1] for leaf in _leaves(value))
            state[key] = unflatten_state(value, flat[:, start: start + size])
        else:
            size = value.shape[-1] if value.ndim > 1 else 1
            state[key] = flat[:, start: start + size].to(value.dtype)
        start += size
    return state


def _leaves(tree: dict) -> Iterator[torch.Tensor]:
    for value in tree.values():
        yield from _leaves(value) if isinstance(value, dict) else (value,)


def _float64(value) -> np.ndarray:
    """A state leaf (numpy or torch, any shape) as a flat float64 numpy array."""
    return np.asarray(value.cpu() if hasattr(value, "cpu") else value, dtype=np.float64).reshape(-1)


def _scalar(value) -> float:
    """A state leaf holding one number, as a float."""
    return float(_float64(value)[0])


class SpongeTaskEnv(BaseEnv):
    """A dual-UR3 sponge-shaping task; subclasses set :attr:`task_spec` and may add scene objects and checks.

    Task options: the keyword arguments of ``gym.make`` besides ManiSkill's own, the fields of
    :class:`~dom_tasks.tasks.options.SpongeTaskOptions` (``joint_speed_clip``, ``control_freq``,
    ``camera_width``, ``camera_height``, ``fem_device``, ``youngs_modulus``, ``poisson_ratio``, ``density``,
    ``target_scale``, ``stage_switch``, ``fem_max_substeps``, ``fem_time_budget_s``), validated at construction
    and kept as :attr:`task_options`. An unknown keyword raises TypeError with the valid ones. The options, the
    episode's counters (:attr:`stage`, :attr:`clipped_actions`, :attr:`fem_failure`) and the evaluation are
    :attr:`task_core`'s.

    ManiSkill builds the env in its hooks: :meth:`_load_agent` places the sponge between the clamps (which
    fixes where the arms stand) and loads the arms; :meth:`_load_scene` the table, the task's objects, the FEM
    sponge and its render mesh; :meth:`_after_reconfigure` grasps the sponge and solves its start equilibrium;
    :meth:`_initialize_episode` draws the episode's targets and puts arms and sponge at the start.
    """

    SUPPORTED_ROBOTS: ClassVar = [("ur3", "ur3")]
    SUPPORTED_REWARD_MODES: ClassVar = ("dense", "normalized_dense", "sparse", "none")
    task_spec: ClassVar[SpongeTaskSpec]
    success_bonus: ClassVar[float] = 1.0
    TARGET_ATTEMPTS: ClassVar[int] = 10

    task_options: SpongeTaskOptions
    """This env's task options (frozen)."""
    task_core: TaskCore
    """The task's options, counters and evaluation for this one env (built with the sponge, whose ROI it scores)."""
    fem_status: SolveStatus | None = None
    """The last control step's solve (None at reset): converged, message, tries, sub-steps, wall time."""
    sensors_show_scene: bool = False
    """Whether the sensors hold a picture of the scene as it is now (:meth:`capture_sensor_data`, e.g. the last
    observation's): cleared by every step, reset, state restore, ``render`` and every move of the sponge's render
    mesh.
    A check that looks through the camera (Task A's marker) reads that picture instead of rendering again."""

    def __init__(self, *, num_envs: int = 1, robot_uids=("ur3", "ur3"), **kwargs):
        if num_envs != 1:
            raise ValueError(
                f"{type(self).__name__}: num_envs={num_envs}, but a SpongeTaskEnv holds one sponge per process "
                "(physx_cpu), so num_envs must be 1; for N sponges in one process use the batched env "
                "(dom_tasks.batched.BatchedSpongeEnv, kinematic arms), or run N processes (AsyncVectorEnv)"
            )
        self.task_options = self.task_options_of(kwargs)
        for name in SpongeTaskOptions.names():
            kwargs.pop(name, None)
        if isinstance(robot_uids, str) or tuple(robot_uids) not in self.SUPPORTED_ROBOTS:
            raise ValueError(f"sponge tasks use two UR3s, robot_uids=('ur3', 'ur3'); got {robot_uids}")
        self.sponge_sim: SoftBodySim | None = None
        self._start_positions: np.ndarray | None = None
        self._jacobian: SpongeJacobian | None = None  # of sponge_sim, made by the first material_jacobian()
        super().__init__(num_envs=num_envs, robot_uids=tuple(robot_uids), **kwargs)

    @classmethod
    def task_options_of(cls, kwargs: Mapping[str, Any]) -> SpongeTaskOptions:
        """The task options among ``gym.make`` keywords ``kwargs``, validated without building anything (what the
        experiment tools check at the door): ``TypeError`` naming keywords that are neither task nor ManiSkill
        options, ``ValueError`` naming a bad value (:meth:`SpongeTaskOptions.from_keywords
        <dom_tasks.tasks.options.SpongeTaskOptions.from_keywords>`)."""
        maniskill_options = set(inspect.signature(BaseEnv.__init__).parameters) - {"self", "args", "kwargs"}
        return SpongeTaskOptions.from_keywords(kwargs, cls.__name__, ("ManiSkill", maniskill_options))

    # ------------------------------------------------------------------ ManiSkill configuration
    @property
    def _default_sim_config(self):
        freq = self.task_options.control_freq
        return SimConfig(sim_freq=10 * freq, control_freq=freq)

    @property
    def _default_sensor_configs(self):
        return [top_camera_config(self.sponge_centre(), self.task_spec.camera_height,
                                  self.task_options.camera_width, self.task_options.camera_height)]

    @property
    def _default_human_render_camera_configs(self):
        centre = self.sponge_centre()
        pose = sapien_utils.look_at(eye=(centre + [0.0, -0.5, 0.45]).tolist(), target=centre.tolist())
        return [CameraConfig("overview", pose, 512, 384, np.deg2rad(55), 0.01, 3.0)]

    def sponge_centre(self) -> np.ndarray:
        """(3,) world centre of the rest sponge's bounding box, m."""
        lo, hi = self.mesh.bounds()
        return (lo + hi) / 2

    # ------------------------------------------------------------------ scene
    def _load_agent(self, options: dict):
        """Place the sponge (its length sets the arms' separation), then load the two arms facing each other.

        The arms are the UR3 with this env's ``joint_speed_clip`` (:attr:`SpongeTaskOptions.arm`, uid ``"ur3"``),
        built as ``BaseEnv._load_agent`` builds ``robot_uids``.
        """
        self._place_sponge()
        arm = self.task_options.arm
        self.agent = MultiAgent([arm(self.scene, self._control_freq, self._control_mode, agent_idx=index,
                                     initial_pose=pose, build_separate=False)
                                 for index, pose in enumerate(self.layout.base_poses())])

    def _place_sponge(self) -> None:
        """The task's sponge between the clamps at the ready TCP height (:func:`place_task_sponge
        <dom_tasks.tasks.placement.place_task_sponge>`): :attr:`mesh` (world rest positions, m),
        :attr:`rest_to_world`, :attr:`grasp_ids` (left, right node ids), :attr:`layout` (the arms' bases),
        :attr:`material_embedding` (the material points in the mesh), :attr:`material_ids` (the node nearest
        each: the point itself on the default mesh) and :attr:`roi` (indices into the material points). A
        function of :attr:`task_spec` and the ``mesh_pitch`` option only. The :attr:`task_core` that scores this
        sponge's ROI comes with it."""
        geometry = place_task_sponge(self.task_spec, self.task_options.mesh_pitch)
        self.mesh, self.rest_to_world, self.grasp_ids = geometry.mesh, geometry.rest_to_world, geometry.grasp_ids
        self.layout, self.roi = geometry.layout, geometry.roi
        self.material_embedding = geometry.material_points
        self.material_ids = geometry.material_points.node_ids
        self.task_core = TaskCore(self.task_spec, self.task_options, geometry.roi, self.success_bonus, num_envs=1)

    def _load_scene(self, options: dict):
        builder = self.scene.create_actor_builder()
        material = sapien.render.RenderMaterial(base_color=[0.55, 0.42, 0.3, 1.0], roughness=0.8)
        pose = sapien.Pose(p=[0.0, 0.0, -TABLE_HALF_SIZE[2]])
        builder.add_box_visual(pose, half_size=TABLE_HALF_SIZE, material=material)
        builder.add_box_collision(pose, half_size=TABLE_HALF_SIZE)
        builder.initial_pose = sapien.Pose()
        self.table = builder.build_static(name="table")
        self._load_task_objects()
        self.sponge_sim = SoftBodySim(self.mesh, self.task_options.material, device=self.task_options.fem_device,
                                      obstacles=(TablePlane(0.0), *self._obstacles()),
                                      settings=self.task_options.solver_settings())
        self._start_positions = None  # a new sponge: _after_reconfigure grasps it and solves its start
        self.sponge_render = None
        if self.render_backend_enabled:
            self.sponge_render = SpongeRenderMesh(self.scene.sub_scenes[ONLY_ENV], self.mesh.surface_faces_local())
            self._show_sponge()

    def _load_task_objects(self) -> None:
        """Hook: add the task's own scene objects (the marker, the block)."""

    def _obstacles(self) -> tuple:
        """The task's static contact obstacles for the FEM besides the table (:attr:`SpongeTaskSpec.obstacles
        <dom_tasks.tasks.spec.SpongeTaskSpec.obstacles>`)."""
        make = self.task_spec.obstacles
        return () if make is None else make(self.rest_to_world)

    def _after_reconfigure(self, options: dict):
        """The clamps grasp the sponge at the arms' start TCP poses; its equilibrium there is every episode's
        start (RuntimeError if the FEM finds none)."""
        reset_arms(self.agent, START_QPOS, self.layout)
        poses = tcp_poses(self.agent)[ONLY_ENV].cpu().numpy()
        for ids, pose in zip(self.grasp_ids, poses, strict=True):
            self.sponge_sim.add_grasp(ids, pose)
        with self._reset_time_budget():
            status = self.sponge_sim.solve(poses[None])
        if not status.converged.all():
            raise RuntimeError(f"the sponge found no equilibrium at the start pose: {status}")
        self._start_positions = self.sponge_sim.positions

    # ------------------------------------------------------------------ episodes
    def reset(self, seed=None, options=None):
        gym.Env.reset(self, seed=seed if isinstance(seed, int) else None)  # gymnasium's np_random, as checkers expect
        self.sensors_show_scene = False
        return super().reset(seed=seed, options=options)

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        reset_arms(self.agent, START_QPOS, self.layout)
        sim = self.sponge_sim
        sim.reset()
        sim.set_positions(self._start_positions)
        self._iks = [ArmIK(arm, pose) for arm, pose in zip(self.agent.agents, self.layout.base_poses(), strict=True)]
        self.target_redraws = 0
        with self._reset_time_budget():
            self.targets = [self._stage_target(index, stage, START_QPOS)
                            for index, stage in enumerate(self.task_spec.stages)]
        reset_arms(self.agent, START_QPOS, self.layout)
        sim.reset()
        sim.set_positions(self._start_positions)
        self._update_render()
        self.task_core.start_episodes(torch.tensor([ONLY_ENV]))
        self.fem_status = None
        self.step_timings: dict[str, float] = {}

    @contextmanager
    def _reset_time_budget(self) -> Iterator[None]:
        """The solves inside get :attr:`SpongeTaskOptions.fem_reset_time_budget_s
        <dom_tasks.tasks.options.SpongeTaskOptions.fem_reset_time_budget_s>` (a jump to a target takes longer
        than a control step's solve); the control steps' budget is back afterwards. Only the budget is
        swapped: the solver's other settings (its fault injection included) stay as they are."""
        solver = self.sponge_sim.solver
        step_budget = solver.settings.time_budget
        solver.settings = replace(solver.settings, time_budget=self.task_options.fem_reset_time_budget_s)
        try:
            yield
        finally:
            solver.settings = replace(solver.settings, time_budget=step_budget)

    def _stage_target(self, index: int, stage, start_qpos: np.ndarray) -> dict[str, Any]:
        """Sample the TCP targets of ``stage`` (stage ``index``), solve IK, and record the sponge's equilibrium there.

        A sample that IK cannot reach or where the FEM finds no equilibrium is drawn again (the sponge keeps
        its previous state then), up to :attr:`TARGET_ATTEMPTS` times.
        """
        def settle(qpos: np.ndarray, poses: np.ndarray) -> SolveStatus:
            reset_arms(self.agent, qpos, self.layout)
            return self.sponge_sim.solve(poses[None])

        qpos, poses, redraws = draw_stage_target(stage, self._episode_rng, self.task_options.target_scale,
                                                 lambda samples: self._reach(samples, start_qpos), settle,
                                                 self.TARGET_ATTEMPTS)
        self.target_redraws += redraws
        target = dict(name=stage.name, qpos=qpos, tcp_poses=poses, material_points=self.material_points(),
                      positions=self.sponge_sim.positions[ONLY_ENV])
        if self.render_backend_enabled:
            self._update_render()
            target["cloud"], target["pixels"], target["rgb"] = self._capture_target(index)
        return target

    def _reach(self, samples, start_qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint targets (12,) rad and TCP poses (2, 7) for per-arm (offset, yaw) samples; ValueError if
        IK cannot reach them."""
        starts = [start_qpos[6 * index: 6 * index + 6] for index in range(len(self._iks))]
        return reach_offsets(samples, [ik.tcp_pose(start) for ik, start in zip(self._iks, starts, strict=True)],
                             lambda targets: np.concatenate([ik.solve(target, start) for ik, target, start
                                                             in zip(self._iks, targets, starts, strict=True)]))

    @property
    def render_backend_enabled(self) -> bool:
        """Whether this env renders (``render_backend`` is not ``"none"``)."""
        return self.backend.render_device is not None

    def _show_sponge(self) -> None:
        """Move the sponge's render mesh (if rendering) to the FEM's current surface."""
        self.sensors_show_scene = False
        if self.sponge_render is not None:
            self.sponge_render.update(self.sponge_sim.surface_vertices()[ONLY_ENV])

    def _capture_target(self, stage: int):
        """The top camera's sponge capture now (:func:`~dom_tasks.scene.camera.capture_object_cloud`) as stage
        ``stage``'s target frame: with the ``depth_noise`` option, noised with that frame's generator."""
        noise = self.task_options.depth_noise
        rng = None if noise is None else depth_noise_rng(self._episode_seed[ONLY_ENV], 0, stage)
        return capture_object_cloud(self.scene.sensors[CAMERA_UID], self.sponge_render.segmentation_id, noise, rng)

    def _get_obs_sensor_data(self, apply_texture_transforms: bool = True) -> dict:
        """ManiSkill's sensor data; with the ``depth_noise`` option, the top camera's positions and segmentation
        (where the observation holds them, as ``pointcloud``'s does) noised
        (:func:`~dom_tasks.scene.camera.add_position_noise`) with the generator of the episode's seed and step."""
        sensor_obs = super()._get_obs_sensor_data(apply_texture_transforms)
        noise, images = self.task_options.depth_noise, sensor_obs.get(CAMERA_UID, {})
        if noise is not None and "position" in images:
            rng = depth_noise_rng(self._episode_seed[ONLY_ENV], int(self.elapsed_steps[ONLY_ENV]))
            sensor_obs[CAMERA_UID] = add_position_noise(images, focal_px(self.scene.sensors[CAMERA_UID]), noise, rng)
        return sensor_obs

    def capture_sensor_data(self):
        """ManiSkill's capture of every sensor (the scene's render state brought up to date first, as ManiSkill's
        observations do); afterwards :attr:`sensors_show_scene` holds until the scene changes."""
        super().capture_sensor_data()
        self.sensors_show_scene = True

    def render(self):
        """ManiSkill's ``render``; it updates the scene's render state, after which SAPIEN's sensors must take a
        new picture before one is read, so :attr:`sensors_show_scene` is cleared."""
        self.sensors_show_scene = False
        return super().render()

    def _update_render(self) -> None:
        """The sponge's render mesh and the scene's render state (sensors included) brought up to date."""
        if self.sponge_render is not None:
            self._show_sponge()
            self.scene.update_render(update_sensors=True, update_human_render_cameras=False)

    # ------------------------------------------------------------------ stepping
    def step(self, action):
        """One control step: ``action`` (12,) rad/s (see the module docstring for what is accepted) -> PhysX
        -> the FEM solve at the new TCP poses -> evaluation and observations.

        A solve that fails (after the solver's retries, within ``fem_max_substeps`` and ``fem_time_budget_s``)
        is an event, not a state: the step is refused as a whole (the arms' joint positions, velocities and
        drive targets are put back to what they were before it, the solver left the sponge as it was, the
        stage does not change), and the episode ends: ``terminated`` with ``info["fail"]`` True,
        ``info["fem_converged"]`` False and ``info["fem_message"]`` the solver's message (str). A further step
        before ``reset`` raises RuntimeError. :attr:`fem_failure` is then (the step, the message).
        """
        if self.fem_failure is not None:
            step, message = self.fem_failure
            raise RuntimeError(f"{type(self).__name__}: the episode ended on a failed FEM solve at step {step} "
                               f"({message}); reset the env")
        checked = check_action(self.agent, action)  # refusals come before anything is counted or sent
        self.task_core.count_clipped(torch.tensor([checked.beyond_bounds]))
        self.sensors_show_scene = False
        self._arms_before_step = arms_state(self.agent)
        start = time.perf_counter()
        result = super().step(action_dict(self.agent, checked.flat))
        self.step_timings["total"] = time.perf_counter() - start
        status = self.fem_status
        self.task_core.record_failures(torch.tensor([not status.all_converged]), self.elapsed_steps.cpu(),
                                       status.message)
        return result

    def _before_control_step(self):
        self._control_start = time.perf_counter()

    def _after_control_step(self):
        physx_done = time.perf_counter()
        poses = tcp_poses(self.agent).cpu().numpy()
        self.fem_status = self.sponge_sim.solve(poses)
        fem_done = time.perf_counter()
        if not self.fem_status.all_converged:  # the sponge kept its state: the arms go back to theirs
            restore_arms(self.agent, self._arms_before_step)
            self.step_timings = {"physx": physx_done - self._control_start, "fem": fem_done - physx_done,
                                 "render_mesh": 0.0}
            return
        self._show_sponge()
        self.step_timings = {"physx": physx_done - self._control_start, "fem": fem_done - physx_done,
                             "render_mesh": time.perf_counter() - fem_done}
        self.task_core.switch_stages(self.material_points()[None], self._target_points(), torch.tensor([True]))

    def advance_stage(self) -> None:
        """Move to the next stage now (what ``stage_switch="perceived"`` leaves to the caller); ValueError in
        the last stage. The next step's ``info`` reports the new stage and its errors."""
        if len(self.task_core.advance_stage(torch.tensor([ONLY_ENV]))):
            raise ValueError(f"advance_stage: already in the last stage ({self.stage} of {len(self.targets)})")

    # ------------------------------------------------------------------ counters (the task core's)
    @property
    def stage(self) -> int:
        """The current stage (0 first)."""
        return int(self.task_core.stage[ONLY_ENV])

    @property
    def clipped_actions(self) -> int:
        """The episode's clipped action components (``info["clipped_actions"]``)."""
        return int(self.task_core.clipped_actions[ONLY_ENV])

    @property
    def fem_failure(self) -> tuple[int, str] | None:
        """(step, solver's message) of the failed solve that ended this episode, None while it goes on."""
        failed_at = int(self.task_core.fem_failed_at[ONLY_ENV])
        return None if failed_at < 0 else (failed_at, self.task_core.fem_messages[ONLY_ENV])

    # ------------------------------------------------------------------ evaluation
    def material_points(self) -> np.ndarray:
        """(32, 3) current positions of the material points, m."""
        return self.material_embedding.positions(self.sponge_sim.positions[ONLY_ENV]).astype(np.float32)

    def material_jacobian(self) -> np.ndarray:
        """(3 M, 12) float64 m/rad: d material points / d joint positions at the current equilibrium (rows 3 p + c:
        point p, axis c; columns the action's joints, left arm first), through the arms' kinematics at PhysX's
        joint positions (:mod:`dom_tasks.tasks.feature_jacobian`; the same function as the batched env's). Valid
        after reset, every step and a state restore; RuntimeError once the episode ended on a failed solve. Costs
        one Hessian assembly and one factorisation (docs/softbody.md)."""
        return self._sponge_jacobian("material_jacobian").material(flat_qpos(self.agent))[ONLY_ENV]

    def feature_jacobian(self) -> np.ndarray:
        """(3 R, 12) float64 m/rad: the ROI features' rows of :meth:`material_jacobian` (``info["features"]``'s
        order; the task's ROI, the same in every stage)."""
        return self._sponge_jacobian("feature_jacobian").features(flat_qpos(self.agent))[ONLY_ENV]

    def _sponge_jacobian(self, call: str) -> SpongeJacobian:
        """The :class:`~dom_tasks.tasks.feature_jacobian.SpongeJacobian` of :attr:`sponge_sim` (made again for a
        new sponge); RuntimeError naming ``call`` once the episode ended on a failed solve."""
        if self.fem_failure is not None:
            step, message = self.fem_failure
            raise RuntimeError(f"{type(self).__name__}.{call}: the episode ended on a failed FEM solve at step {step} "
                               f"({message}): no equilibrium at the arms' joints; reset the env")
        if self._jacobian is None or self._jacobian.sim is not self.sponge_sim:
            from dom_tasks.batched.kinematics import DualArmKinematics  # (dom_tasks.batched imports this module)
            self._jacobian = SpongeJacobian(self.sponge_sim, DualArmKinematics(self.layout.base_poses()),
                                            self.material_embedding, self.roi)
        return self._jacobian

    def _target_points(self) -> np.ndarray:
        """(1, stages, 32, 3) float32 m, the episode's target material points (the task core's layout)."""
        return np.stack([target["material_points"] for target in self.targets])[None]

    def surface_split(self) -> SurfaceSplit:
        """The ROI material points' error against the current stage's target, split at the sponge's surface
        there into the part the shape shows and the part along the surface
        (:mod:`dom_tasks.tasks.surface_error`); the norm of ``total`` is ``info["true_error_norm"]``."""
        target = self.targets[self.stage]
        surface = TriangleSurface(target["positions"][self.mesh.surface_node_ids], self.mesh.surface_faces_local())
        return surface_split(self.material_points()[self.roi], target["material_points"][self.roi], surface)

    def task_success(self, stage_reached: bool) -> bool:
        """Hook: the task's own success condition on top of the features (Task A: the marker is seen); the
        evaluation asks it only in the last stage with its features reached and no failed solve."""
        return stage_reached

    def evaluate(self) -> dict:
        """The task core's evaluation (:meth:`TaskCore.evaluate <dom_tasks.tasks.core.TaskCore.evaluate>`) of the
        current state, as ``info`` entries (1, ...), ManiSkill's batch of the one env; ``fem_message`` is the last
        solve's message (str, "" at reset and after a state restore)."""
        status = self.fem_status
        failed = torch.tensor([status is not None and not status.all_converged])  # this step's solve
        evaluation = self.task_core.evaluate(self.material_points()[None], self._target_points(), failed,
                                             lambda env: self.task_success(True))
        return evaluation.info(dict(q=flat_qpos(self.agent)), {}, "" if status is None else status.message)

    def get_info(self) -> dict:
        info = super().get_info()
        if int(self.elapsed_steps[ONLY_ENV]) == 0:
            info["target_material_points"] = torch.from_numpy(self._target_points())  # (1, stages, 32, 3)
            if all("cloud" in target for target in self.targets):
                info["target_clouds"] = [target["cloud"] for target in self.targets]  # per stage, (M, 3)
                info["target_pixels"] = [target["pixels"] for target in self.targets]  # per stage, (M,)
        return info

    def _get_obs_extra(self, info: dict):
        return dict(tcp_pose=tcp_poses(self.agent).reshape(-1, 14), stage=torch.tensor([[float(self.stage)]]))

    def sponge_cloud(self, obs: dict) -> np.ndarray:
        """The sponge's camera points (M, 3) m from a ``pointcloud`` observation, in pixel order."""
        cloud = obs["pointcloud"]
        return select_points(cloud["xyzw"][ONLY_ENV], cloud["segmentation"][ONLY_ENV],
                             self.sponge_render.segmentation_id)

    def sponge_pixels(self, obs: dict) -> np.ndarray:
        """The row-major pixel indices (M,) int64 that saw :meth:`sponge_cloud`'s points, in its order."""
        cloud = obs["pointcloud"]
        return select_pixels(cloud["xyzw"][ONLY_ENV], cloud["segmentation"][ONLY_ENV],
                             self.sponge_render.segmentation_id)

    # ------------------------------------------------------------------ env state
    def get_state_dict(self) -> dict:
        """The whole task's state, each leaf (1, D) (ManiSkill's layout; ``get_state`` flattens it, float64):

        - ``articulations``, ``controller``: ManiSkill's own (the arms' root poses, joint positions and
          velocities; the controllers' state where they have one);
        - ``arm_drives``: ``qf``, ``drive_targets``, ``drive_velocities`` (12,) each (:func:`arms_drive_state
          <dom_tasks.agents.dual_arm.arms_drive_state>`);
        - ``sponge``: the FEM state (:meth:`SoftBodySim.state_dict
          <dom_tasks.softbody.sim.SoftBodySim.state_dict>`: node positions (N * 3,) m, grasp poses (2 * 7,),
          the solver's kept factorisation and warm start);
        - ``task``: ``elapsed_steps``, ``stage``, ``clipped_actions``, ``target_redraws`` and ``fem_failed_at``
          (the step of the failed solve that ended the episode, -1 while it goes on);
        - ``targets``: per stage, ``qpos`` (12,) rad, ``tcp_poses`` (2 * 7,), ``material_points`` (32 * 3,) m and
          the sponge's node ``positions`` (N * 3,) m there (the target clouds and RGB are rendered from them).
        """
        state = super().get_state_dict()
        state["arm_drives"] = arms_drive_state(self.agent)
        state["sponge"] = {key: torch.from_numpy(value) for key, value in self.sponge_sim.state_dict().items()}
        state["task"] = {key: torch.tensor([[value]], dtype=torch.float64) for key, value in dict(
            elapsed_steps=int(self.elapsed_steps[ONLY_ENV]), stage=self.stage, clipped_actions=self.clipped_actions,
            target_redraws=self.target_redraws, fem_failed_at=int(self.task_core.fem_failed_at[ONLY_ENV])).items()}
        state["targets"] = {key: torch.from_numpy(np.stack([np.asarray(target[key], dtype=np.float64).reshape(-1)
                                                            for target in self.targets]).reshape(1, -1))
                            for key in TARGET_STATE_KEYS}
        return state

    def set_state_dict(self, state: dict, env_idx: torch.Tensor | None = None) -> None:
        """Put the whole task back to ``state`` (from :meth:`get_state_dict`, or a step of a recorded
        trajectory's ``env_states``: leaves (D,) or (1, D), numpy or torch), also on an env whose episode drew
        other targets (they, their clouds and RGB, come from ``state``). The observation is then the saved
        one, bit for bit. The next step depends only on ``state`` (bit for bit the same after any history, in
        any env of the task); it equals the step that followed the saved state to float32 round-off (PhysX
        keeps the arms' link velocities from its last step, and setting the joint velocities recomputes them,
        an ulp or two apart), exactly from a reset's state. :attr:`fem_status` and :attr:`step_timings` are
        empty until then. ``env_idx``: ManiSkill's, the one env."""
        state = dict(state)
        self.sensors_show_scene = False
        drives, sponge, task, targets = (state.pop(key) for key in ("arm_drives", "sponge", "task", "targets"))
        controller = state.pop("controller", None)
        super().set_state_dict(state, env_idx)
        set_arms_drive_state(self.agent, drives)
        if controller is not None:
            self.agent.set_controller_state(controller)
        self.sponge_sim.load_state_dict(sponge)
        self._set_task_state({key: int(round(_scalar(value))) for key, value in task.items()})
        self._set_targets({key: _float64(value) for key, value in targets.items()})
        self._show_sponge()

    def get_state(self) -> torch.Tensor:
        """The state dict flattened as ManiSkill's ``get_state`` does (the leaves side by side, in order), but
        float64 (1, D), not float32, so that :meth:`set_state` of it is exact."""
        return torch.hstack([leaf.to(torch.float64) for leaf in _leaves(self.get_state_dict())])

    def set_state(self, state, env_idx: torch.Tensor | None = None) -> None:
        """Put back a flat :meth:`get_state` vector ((D,) or (1, D)): unflattened along the layout of this
        env's state dict (ManiSkill's own ``set_state`` knows only actors and articulations)."""
        flat = torch.as_tensor(np.asarray(state.cpu() if hasattr(state, "cpu") else state)).reshape(1, -1)
        self.set_state_dict(unflatten_state(self._init_raw_state, flat), env_idx)

    def _set_task_state(self, task: dict[str, int]) -> None:
        """The episode's counters from a state's ``task`` entries (ints)."""
        self._elapsed_steps[ONLY_ENV] = task["elapsed_steps"]
        self.target_redraws = task["target_redraws"]
        failed_at = task["fem_failed_at"]
        self.task_core.restore_counters(ONLY_ENV, task["stage"], task["clipped_actions"], failed_at,
                                        RESTORED_FAILURE if failed_at >= 0 else "")
        self.fem_status = None
        self.step_timings = {}

    def _set_targets(self, targets: dict[str, np.ndarray]) -> None:
        """The episode's targets from a state's ``targets`` entries (flat float64 arrays); where they differ
        from this episode's, their camera clouds and RGB are rendered again (when rendering)."""
        stages = len(self.task_spec.stages)
        shapes = dict(qpos=(stages, 12), tcp_poses=(stages, 2, 7), material_points=(stages, -1, 3),
                      positions=(stages, -1, 3))
        values = {key: targets[key].reshape(shapes[key]) for key in TARGET_STATE_KEYS}
        same = all(np.array_equal(values[key][index], np.asarray(target[key], dtype=np.float64))
                   for key in TARGET_STATE_KEYS for index, target in enumerate(self.targets))
        if same:
            return
        for index, target in enumerate(self.targets):
            target.update(qpos=values["qpos"][index].copy(), tcp_poses=values["tcp_poses"][index].copy(),
                          material_points=values["material_points"][index].astype(np.float32),
                          positions=values["positions"][index].copy())
        if self.render_backend_enabled:
            self._render_targets()

    def _render_targets(self) -> None:
        """Each target's camera cloud and RGB (``target["cloud"]``, ``["rgb"]``), rendered as at reset: the
        arms at the target joints, the sponge at its node positions there; the arms are put back after."""
        arms_now = arms_state(self.agent)
        for index, target in enumerate(self.targets):
            reset_arms(self.agent, target["qpos"], self.layout)
            self.sponge_render.update(target["positions"][self.mesh.surface_node_ids])
            self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
            target["cloud"], target["pixels"], target["rgb"] = self._capture_target(index)
        restore_arms(self.agent, arms_now)
        self._update_render()

    # ------------------------------------------------------------------ rewards
    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        """Minus the feature error norm (m), plus :attr:`success_bonus` on success (:meth:`TaskCore.reward
        <dom_tasks.tasks.core.TaskCore.reward>`)."""
        return self.task_core.reward(info)

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        """The dense reward over :attr:`success_bonus`."""
        return self.task_core.reward(info, normalized=True)
