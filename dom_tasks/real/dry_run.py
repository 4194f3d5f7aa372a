"""The dry run's cell: dom's ManiSkill task env behind the stand-in controllers, its top camera behind a software
RealSense. No hardware; the bridge (stream, limits, watchdog, start check, RealSense processing) runs as on the
robots, on a virtual clock in lock-step with the simulation.

Each control period the stream's RTDE cycles drive the stand-in arms (:mod:`dom_tasks.real.standin`); the sim env
then steps with the joint velocity they moved by on average, and the stand-ins take the sim arms' joints. The
camera frame is the sim top camera's depth (from its rendered positions) and colour, fed to a
:class:`~dom_tasks.real.realsense.SoftwareRealSense`. Imports SAPIEN and ManiSkill (made by
:func:`~dom_tasks.real.env.make_real_env` only).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

import dom_tasks.envs  # noqa: F401  (registers the tasks; configures the renderer first)
from dom_tasks.agents import arms_state, flat_qpos, reset_arms, restore_arms
from dom_tasks.real.calibration import CameraCalibration
from dom_tasks.real.clock import VirtualClock
from dom_tasks.real.standin import StandInArm, StandInCell
from dom_tasks.scene.camera import CAMERA_UID
from dom_tasks.scene.raycast_camera import PinholeCamera

BASE_LINK_TO_CONTROLLER_BASE = np.diag([-1.0, -1.0, 1.0, 1.0])
"""ur_rtde's base frame in ``base_link``: turned by pi about z (ROS ``ur_description``)."""


class SimCell:
    """The sim env of task ``env_id`` (``env_kwargs``: the task config's, rendering needed) as a cell: stand-in
    arms at ``hosts``, the top camera's frames, the sim's ground truth for the log."""

    def __init__(self, env_id: str, env_kwargs: dict[str, Any], stage_switch: str, hosts: tuple[str, ...]):
        kwargs = {**env_kwargs, "obs_mode": "state"}  # the camera is read here, once a step
        if kwargs.get("render_backend", "sapien_cpu") == "none":
            raise ValueError("the dry run reads the sim's top camera: task.env_kwargs.render_backend must render "
                             "(sapien_cpu, sapien_cuda), not 'none'")
        self.env = gym.make(env_id, **kwargs, stage_switch=stage_switch)
        self.sim = self.env.unwrapped
        self.clock = VirtualClock()
        q = flat_qpos(self.sim.agent)[0].numpy().astype(np.float64)
        self.arms = [StandInArm(q[6 * i: 6 * i + 6], clock=self.clock) for i in range(2)]
        self.cell = StandInCell(dict(zip(hosts, self.arms, strict=True)))
        self.info: dict[str, Any] = {}
        self._q_before = q

    def calibration(self, width: int, height: int) -> CameraCalibration:
        """The sim top camera's calibration (its intrinsics and pose; the arms' bases in the world)."""
        camera = self.sim.scene.sensors[CAMERA_UID]
        pinhole = PinholeCamera.from_config(camera.config)
        if (pinhole.width, pinhole.height) != (width, height):
            raise ValueError(f"the sim camera is {pinhole.width} x {pinhole.height} px; set real.camera.width and "
                             f"height to it (or the task's camera_width, camera_height to {width} x {height})")
        bases = []
        for pose in self.sim.layout.base_poses():
            matrix = pose.to_transformation_matrix()
            bases.append(matrix @ BASE_LINK_TO_CONTROLLER_BASE)
        return CameraCalibration(pinhole.cam2world, pinhole.intrinsic, width, height, np.stack(bases))

    def reset(self, seed: int | None) -> dict[str, Any]:
        """Reset the sim (its targets drawn from ``seed``); the stand-ins take its joints; returns its info."""
        _, self.info = self.env.reset(seed=seed)
        self._sync_arms(at_rest=True)
        return self.info

    def _sync_arms(self, at_rest: bool = False) -> None:
        """The stand-ins take the sim arms' joints (and, ``at_rest`` after a reset, their rest: no velocity left
        over from the last episode's stop ramp)."""
        q = flat_qpos(self.sim.agent)[0].numpy().astype(np.float64)
        for i, arm in enumerate(self.arms):
            arm.advance()
            arm.q = q[6 * i: 6 * i + 6].copy()
            if at_rest:
                arm.qd, arm.target_qd = np.zeros(6), np.zeros(6)
        self._q_before = q

    def after_period(self, period_s: float) -> dict[str, Any]:
        """Step the sim with the stand-ins' mean joint velocity over the last period; returns the sim's info."""
        for arm in self.arms:
            arm.advance()
        moved = np.concatenate([arm.q for arm in self.arms]) - self._q_before
        _, _, _, _, self.info = self.env.step(moved / period_s)
        self._sync_arms()
        return self.info

    def frame(self) -> tuple[np.ndarray, np.ndarray]:
        """The top camera now: depth ``(H, W)`` m along the optical axis (0: nothing within the far plane) and
        ``rgb (H, W, 3)`` uint8."""
        self.sim.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        camera = self.sim.scene.sensors[CAMERA_UID]
        camera.capture()
        images = camera.get_obs(rgb=True, depth=False, position=True, segmentation=False)
        position = images["position"][0].float().cpu().numpy()  # mm, OpenGL camera frame (looking along -z)
        depth = -position[..., 2] / 1000.0
        return np.where(depth > 0, depth, 0.0), images["rgb"][0].cpu().numpy()

    def target_frames(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Each stage's camera frame at its target (the demonstration: arms at the target joints, the sponge at its
        equilibrium there), the scene put back after."""
        frames, now = [], arms_state(self.sim.agent)
        for target in self.sim.targets:
            reset_arms(self.sim.agent, target["qpos"], self.sim.layout)
            self.sim.sponge_render.update(target["positions"][self.sim.mesh.surface_node_ids])
            frames.append(self.frame())
        restore_arms(self.sim.agent, now)
        self.sim._show_sponge()
        return frames

    def close(self) -> None:
        self.env.close()
