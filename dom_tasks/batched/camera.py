"""The batched env's top camera: the ManiSkill task's top camera, ray-cast with Warp against every env's sponge.

Public API: :func:`task_camera`, :func:`task_occluders`.

The camera is :func:`~dom_tasks.scene.camera.top_camera_config` of the task (the ManiSkill env's
``_default_sensor_configs``: above the placed sponge's centre at the task's ``camera_height``, the options'
``camera_width`` x ``camera_height`` px) as a :class:`~dom_tasks.scene.raycast_camera.RaycastCamera`; what hides
the sponge is what the rendered camera sees in front of it: both arms' clamps and wrists, and the task's static
boxes (Task B's block).
"""

from __future__ import annotations

import numpy as np
import torch

from dom_tasks.scene.camera import top_camera_config
from dom_tasks.scene.occluders import Occluders, arm_occluders, static_box_occluders
from dom_tasks.scene.raycast_camera import PinholeCamera, RaycastCamera
from dom_tasks.softbody import StaticBox
from dom_tasks.tasks.options import SpongeTaskOptions
from dom_tasks.tasks.placement import TaskGeometry
from dom_tasks.tasks.spec import SpongeTaskSpec


def task_camera(spec: SpongeTaskSpec, options: SpongeTaskOptions, geometry: TaskGeometry, num_envs: int,
                device: str) -> RaycastCamera:
    """The ray-cast top camera of ``num_envs`` envs of task ``spec`` (placed as ``geometry``) on Warp ``device``."""
    lo, hi = geometry.mesh.bounds()
    config = top_camera_config((lo + hi) / 2, spec.camera_height, options.camera_width, options.camera_height)
    return RaycastCamera(geometry.mesh, PinholeCamera.from_config(config), num_envs, device)


def task_occluders(spec: SpongeTaskSpec, geometry: TaskGeometry, tcp_poses: torch.Tensor,
                   q: torch.Tensor) -> Occluders:
    """What can hide the sponges of E envs: the arms at ``tcp_poses`` (E, 2, 7) with joints ``q`` (E, 12) rad
    (their wrists' angles, joints 5 and 11), and the task's static boxes (its FEM obstacles other than the table;
    axis-aligned)."""
    groups = [arm_occluders(tcp_poses, q[:, [5, 11]])]
    for obstacle in () if spec.obstacles is None else spec.obstacles(geometry.rest_to_world):
        if not isinstance(obstacle, StaticBox) or not np.allclose(obstacle.quat_wxyz, (1.0, 0.0, 0.0, 0.0)):
            raise NotImplementedError(f"the ray-cast camera models axis-aligned static boxes only, got {obstacle!r}")
        groups.append(static_box_occluders(obstacle.center, obstacle.half_extents, len(q)))
    return Occluders.concat(*groups)
