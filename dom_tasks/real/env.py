"""The real env: the observation and action interface of a sponge task env that dom's trial loop uses, on two
UR3s and a RealSense (or, with ``dry_run``, on the simulator behind the stand-in and a software RealSense).

:func:`make_real_env` makes it; :class:`RealSpongeEnv` is it. What the loop reads is what a sim env gives:
``reset(seed)`` and ``step(q_dot (12,) rad/s)`` return an observation (``{"cloud", "pixels", "rgb"}``: the
sponge's points in the cell frame in pixel order, their pixel indices, the colour frame) and an ``info`` with
``q`` (1, 12) rad, ``stage``, ``material_points`` and ``features`` (the ROI's points, used only to pick the ROI
keypoints at the start), at reset the stages' ``target_clouds`` / ``target_pixels``, and the evaluation keys.
A real cell has no ground truth: ``error_norm`` is NaN and ``success`` False (the trial's ``perceived_success`` is
the paper's protocol), and the ROI points are the task's nominal ones at the grasp; the dry run reports the sim's.

Safety: the start is refused off-pose or with disagreeing controllers (:meth:`DualArm.check_start
<dom_tasks.real.arms.DualArm.check_start>`); every command passes the limits; the stream's watchdog stops the arms
when the loop stalls; any exception, Ctrl-C included, in :meth:`RealSpongeEnv.step` stops them, and so does the
end of each episode and :meth:`RealSpongeEnv.close`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from dom_tasks.real.arms import DualArm, rtde_interfaces
from dom_tasks.real.bridge_log import BridgeLog
from dom_tasks.real.calibration import CameraCalibration
from dom_tasks.real.camera_options import CameraFrame
from dom_tasks.real.options import RealEnvOptions
from dom_tasks.real.realsense import FrameProcessor, RealSensePipeline, SoftwareRealSense

START_QPOS = np.array([-0.326785, -1.176745, 1.950187, -2.344239, -1.570796, -1.897582] * 2)
"""(12,) rad: both arms in dom's ``ready`` keyframe (:data:`dom_tasks.agents.ur3.READY_QPOS`), every trial's start."""


DRY_RUN_DEPTH_UNITS = 1e-4
"""m per count of the dry run's depth frames: its software device's depth and colour come from one sim camera, so
the dry run streams them without ``rs.align`` (which drops edge pixels even then) and in 0.1 mm, whatever
``real.camera.align`` and ``depth_units`` say (those are the camera's)."""


@dataclass(frozen=True)
class RealTaskOptions:
    """What the trial loop reads of ``env.task_options``: ``stage_switch``, ``joint_speed_clip`` rad/s,
    ``control_freq`` Hz and ``camera_pixels`` (the processed depth image's pixels)."""

    stage_switch: str
    joint_speed_clip: float
    control_freq: int
    camera_pixels: int


class RealSpongeEnv(gym.Env):
    """A sponge task on a cell (see the module). Made by :func:`make_real_env`."""

    def __init__(self, task_class: type, options: RealEnvOptions, arms: DualArm, camera, processor: FrameProcessor,
                 stage_switch: str, sim_cell=None, marker_id: int | None = None):
        self.task_spec, self.options, self.arms = task_class.task_spec, options, arms
        self.camera, self.processor, self.sim_cell, self.marker_id = camera, processor, sim_cell, marker_id
        period = options.arms.stream.control_period_s
        self.control_timestep = period
        self.task_options = RealTaskOptions(stage_switch, options.arms.limits.joint_speed, round(1 / period),
                                            options.camera.output_pixels)
        if sim_cell is None and stage_switch != "perceived":
            raise ValueError("a real cell has no ground truth: stage_switch must be 'perceived'")
        self.targets: list[dict[str, np.ndarray]] = []
        self.stage, self.episode, self._frame, self._next_period = 0, -1, None, 0.0
        self._nominal = _nominal_roi(task_class) if sim_cell is None else None

    # ------------------------------------------------------------------ episodes
    def reset(self, seed: int | None = None, options=None):
        """End the last episode (arms stopped, its log written), record the targets, check the start (refused off
        pose), open the stream; returns ``(obs, info)`` (see the module)."""
        self._end_episode("episode end (reset)")
        self.episode += 1
        self.stage = 0
        sim_info = self.sim_cell.reset(seed) if self.sim_cell is not None else None
        self.targets = self._targets()
        self.arms.check_start(START_QPOS)
        self.arms.open_stream(threaded=self.sim_cell is None)
        self._next_period = self.arms.clock.now() + self.control_timestep
        obs = self._observe()
        info = self._info(sim_info)
        info["target_clouds"] = [target["cloud"] for target in self.targets]
        info["target_pixels"] = [target["pixels"] for target in self.targets]
        return obs, info

    def _targets(self) -> list[dict[str, np.ndarray]]:
        """The stages' target clouds: recorded from the sim's targets (dry run) or read from ``targets_file``."""
        if self.sim_cell is not None:
            frames = [self.processor.process(self.camera.frameset(*frame)) for frame in self.sim_cell.target_frames()]
            return [{"cloud": frame.points, "pixels": frame.pixels} for frame in frames]
        if not self.options.targets_file:
            raise ValueError("a real run needs real.targets_file: the stages' target clouds recorded from a "
                             "demonstration (docs/real.md)")
        with np.load(self.options.targets_file) as recorded:
            return [{"cloud": recorded[f"cloud_{stage}"], "pixels": recorded[f"pixels_{stage}"]}
                    for stage in range(len(self.task_spec.stages))]

    def step(self, action):
        """Command ``action (12,)`` rad/s for one control period; returns ``(obs, 0.0, terminated, False, info)``.
        Any exception (Ctrl-C included) stops the arms first, then propagates."""
        try:
            self.arms.stream.command(np.asarray(action, dtype=np.float64).reshape(-1))
            if self.sim_cell is not None:
                self.arms.run_period()
                sim_info = self.sim_cell.after_period(self.control_timestep)
            else:
                self.arms.clock.sleep_until(self._next_period)
                self._next_period = max(self._next_period + self.control_timestep, self.arms.clock.now())
                sim_info = None
            if self.arms.stream.stop_reason is not None:
                raise RuntimeError(f"the arms were stopped: {self.arms.stream.stop_reason}")
            obs = self._observe()
            info = self._info(sim_info)
        except BaseException as err:  # Ctrl-C included: stop the arms first
            self.arms.stop(f"{type(err).__name__} in step: {err}")
            raise
        terminated = bool(info["fail"][0])
        return obs, 0.0, terminated, False, info

    def advance_stage(self) -> None:
        """The next stage (the trial calls it on the perceived error); ValueError in the last one."""
        if self.stage >= len(self.task_spec.stages) - 1:
            raise ValueError(f"advance_stage: already in the last stage ({self.stage} of {len(self.targets)})")
        self.stage += 1
        if self.sim_cell is not None:
            self.sim_cell.sim.advance_stage()

    def task_success(self, stage_reached: bool) -> bool:
        """The task's own check on the colour frame (Task A: the ArUco marker seen)."""
        if not stage_reached or self.marker_id is None:
            return stage_reached
        from dom_tasks.scene.aruco import detect_marker

        return detect_marker(self._frame.rgb, self.marker_id)

    # ------------------------------------------------------------------ observations
    def _observe(self) -> dict[str, np.ndarray]:
        if self.sim_cell is not None:
            frameset = self.camera.frameset(*self.sim_cell.frame())
        else:
            frameset = self.camera.frameset()
        self._frame: CameraFrame = self.processor.process(frameset)
        return {"cloud": self._frame.points, "pixels": self._frame.pixels, "rgb": self._frame.rgb}

    def sponge_cloud(self, obs: dict) -> np.ndarray:
        """The sponge's points (M, 3) m in the cell frame, in pixel order."""
        return obs["cloud"]

    def sponge_pixels(self, obs: dict) -> np.ndarray:
        """The row-major indices (M,) of the processed image's pixels that saw :meth:`sponge_cloud`'s points."""
        return obs["pixels"]

    def _info(self, sim_info: dict | None) -> dict[str, Any]:
        q = torch.from_numpy(self.arms.q()[None])
        if sim_info is not None:  # the dry run: the sim's evaluation (its ground truth) and failures
            info = {key: sim_info[key] for key in ("material_points", "features", "error_norm", "success",
                                                   "stage_success", "fail", "fem_converged", "fem_message")}
            return {**info, "q": q, "stage": torch.tensor([self.stage])}
        points, features = self._nominal
        return {"q": q, "stage": torch.tensor([self.stage]), "material_points": torch.from_numpy(points[None]),
                "features": torch.from_numpy(features[None]), "error_norm": torch.tensor([np.nan]),
                "success": torch.tensor([False]), "stage_success": torch.tensor([False]),
                "fail": torch.tensor([False]), "fem_converged": torch.tensor([True]), "fem_message": ""}

    # ------------------------------------------------------------------ the end
    def _end_episode(self, reason: str) -> None:
        if self.arms.stream is not None:
            self.arms.stream.close(reason)
        if self.options.log_dir and self.episode >= 0:
            directory = Path(self.options.log_dir)
            directory.mkdir(parents=True, exist_ok=True)
            self.arms.log.save(directory / f"bridge_episode_{self.episode:03d}.npz")
        if self.episode >= 0:
            self.arms.log = BridgeLog()  # each episode's file holds that episode only

    def close(self) -> None:
        """End the episode, stop and disconnect the arms, close the camera (and the sim)."""
        self._end_episode("episode end (close)")
        self.arms.close()
        self.camera.close()
        if self.sim_cell is not None:
            self.sim_cell.close()

    @property
    def unwrapped(self):
        return self


def _nominal_roi(task_class: type) -> tuple[np.ndarray, np.ndarray]:
    """The task's material points (32, 3) and ROI features (3n,) m at the grasp, at rest: where a cell set up as the
    sim holds the sponge (only used to pick the ROI keypoints at the start)."""
    from dom_tasks.tasks.placement import place_task_sponge

    geometry = place_task_sponge(task_class.task_spec)
    points = geometry.material_points.positions(geometry.mesh.vertices).astype(np.float32)
    return points, points[geometry.roi].reshape(-1).astype(np.float32)


def make_real_env(env_id: str, env_kwargs: dict[str, Any], options: RealEnvOptions,
                  stage_switch: str = "perceived") -> RealSpongeEnv:
    """The real env of task ``env_id`` (a registered dom task: its spec, stages and threshold): on the cell of
    ``options`` or, with ``options.dry_run``, on the simulator made with ``env_kwargs``. Needs the extra
    (:class:`~dom_tasks.real.extra.MissingRealExtra` naming it when missing)."""
    from mani_skill.utils.registration import REGISTERED_ENVS

    import dom_tasks.envs  # noqa: F401  (registers the tasks)
    from dom_tasks.tasks.slit_open import MARKER_ID, SlitOpenEnv

    if env_id not in REGISTERED_ENVS:
        raise ValueError(f"env_id={env_id!r} is not a registered task")
    task_class = REGISTERED_ENVS[env_id].cls
    marker = MARKER_ID if issubclass(task_class, SlitOpenEnv) else None
    camera_options = options.camera
    if options.dry_run:  # one sim camera gives both streams: no alignment to do; depth in 0.1 mm
        camera_options = replace(camera_options, align=False, depth_units=DRY_RUN_DEPTH_UNITS)
        from dom_tasks.real.dry_run import SimCell

        cell = SimCell(env_id, env_kwargs, stage_switch, options.arms.hosts)
        calibration = (CameraCalibration.load(options.calibration_file) if options.calibration_file
                       else cell.calibration(camera_options.width, camera_options.height))
        arms = DualArm(cell.cell.interfaces(), options.arms, clock=cell.clock)
        camera = SoftwareRealSense(camera_options, calibration)
    else:
        if not options.calibration_file:
            raise ValueError("a real run needs real.calibration_file (tools/check_camera_calibration.py checks one)")
        calibration = CameraCalibration.load(options.calibration_file)
        cell, camera = None, RealSensePipeline(camera_options)
        arms = DualArm(rtde_interfaces(), options.arms)
    env = RealSpongeEnv(task_class, options, arms, camera, FrameProcessor(camera_options, calibration), stage_switch,
                        cell, marker)
    return env
