"""The top-view camera (a RealSense-D435-like view down at the sponge) and the sponge's point cloud."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from mani_skill.sensors.camera import Camera, CameraConfig
from mani_skill.utils import sapien_utils

CAMERA_UID = "top"


def top_camera_config(target=(0.0, 0.0, 0.1), height: float = 0.25, width_px: int = 320, height_px: int = 240,
                      fov_deg: float = 45.0) -> CameraConfig:
    """A camera ``height`` m above ``target`` (m, world), looking straight down; image x along world x.

    ``fov_deg`` is the vertical field of view. Near/far clip at 0.01/2 m.
    """
    eye = np.asarray(target, dtype=float) + [0.0, 0.0, height]
    pose = sapien_utils.look_at(eye=eye.tolist(), target=list(target), up=[0.0, 1.0, 0.0])
    return CameraConfig(CAMERA_UID, pose, width_px, height_px, np.deg2rad(fov_deg), 0.01, 2.0)


def select_points(xyzw: torch.Tensor, segmentation: torch.Tensor, segmentation_id: int) -> np.ndarray:
    """World points ``(M, 3)`` float32 (m) of one object from a camera cloud of one env, in pixel order.

    Args:
        xyzw: ``(P, 4)`` world points, w = 0 for background pixels.
        segmentation: ``(P, 1)`` or ``(P,)`` per-point ids.
        segmentation_id: the object's id.
    """
    return xyzw[_object_mask(xyzw, segmentation, segmentation_id), :3].detach().cpu().numpy().astype(np.float32)


def select_pixels(xyzw: torch.Tensor, segmentation: torch.Tensor, segmentation_id: int) -> np.ndarray:
    """Row-major pixel indices ``(M,)`` int64 of :func:`select_points`' points (the same arguments), in its order."""
    return np.flatnonzero(_object_mask(xyzw, segmentation, segmentation_id).cpu().numpy())


class ObjectCapture(NamedTuple):
    """One rendered view of an object: its world ``points (M, 3)`` float32 m, the ``pixels (M,)`` that saw them
    (row-major indices) and the camera's ``rgb (H, W, 3)`` frame."""

    points: np.ndarray
    pixels: np.ndarray
    rgb: np.ndarray


def capture_object_cloud(camera: Camera, segmentation_id: int) -> ObjectCapture:
    """Render ``camera`` now; return the object's world points, their pixels and the RGB frame.

    The scene's render state must be up to date (``scene.update_render``) before calling.
    """
    camera.capture()
    images = camera.get_obs(rgb=True, depth=False, position=True, segmentation=True)
    position = images["position"].float()
    position[..., :3] /= 1000.0  # millimetres -> metres, OpenGL camera frame
    segmentation = images["segmentation"].reshape(-1)
    homogeneous = torch.cat([position[..., :3], (images["segmentation"] != 0).float()], dim=-1).reshape(-1, 4)
    cam2world = camera.get_params()["cam2world_gl"][0].to(homogeneous.device)
    xyzw = homogeneous @ cam2world.T
    return ObjectCapture(select_points(xyzw, segmentation, segmentation_id),
                         select_pixels(xyzw, segmentation, segmentation_id), images["rgb"][0].cpu().numpy())


def _object_mask(xyzw: torch.Tensor, segmentation: torch.Tensor, segmentation_id: int) -> torch.Tensor:
    return (segmentation.reshape(-1) == segmentation_id) & (xyzw[:, 3] > 0)
