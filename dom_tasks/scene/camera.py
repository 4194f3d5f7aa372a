"""The top-view camera (a RealSense-D435-like view down at the sponge) and the sponge's point cloud.

With a depth-noise model (:mod:`dom_tasks.scene.depth_noise`), :func:`add_position_noise` gives the camera's
images as a D435-class camera would: its depth, read off the rendered positions, noised, and the positions moved
along their rays to it (pixels that lost their depth see nothing); :func:`capture_object_cloud` and the sponge
env's ``pointcloud`` observations take it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from mani_skill.sensors.camera import Camera, CameraConfig
from mani_skill.utils import sapien_utils

from dom_tasks.scene.depth_noise import DepthNoiseOptions, add_depth_noise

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


def capture_object_cloud(camera: Camera, segmentation_id: int, noise: DepthNoiseOptions | None = None,
                         rng: np.random.Generator | None = None) -> ObjectCapture:
    """Render ``camera`` now; return the object's world points, their pixels and the RGB frame; with ``noise``, of
    the depth noised so with generator ``rng`` (:func:`add_position_noise`).

    The scene's render state must be up to date (``scene.update_render``) before calling.
    """
    camera.capture()
    images = camera.get_obs(rgb=True, depth=False, position=True, segmentation=True)
    if noise is not None:
        images = add_position_noise(images, focal_px(camera), noise, rng)
    position = images["position"].float()
    position[..., :3] /= 1000.0  # millimetres -> metres, OpenGL camera frame
    segmentation = images["segmentation"].reshape(-1)
    homogeneous = torch.cat([position[..., :3], (images["segmentation"] != 0).float()], dim=-1).reshape(-1, 4)
    cam2world = camera.get_params()["cam2world_gl"][0].to(homogeneous.device)
    xyzw = homogeneous @ cam2world.T
    return ObjectCapture(select_points(xyzw, segmentation, segmentation_id),
                         select_pixels(xyzw, segmentation, segmentation_id), images["rgb"][0].cpu().numpy())


def focal_px(camera: Camera) -> float:
    """px, ``camera``'s focal length along the image's x (``fx``; the stereo baseline's axis)."""
    return float(camera.get_params()["intrinsic_cv"][0, 0, 0])


def add_position_noise(images: dict[str, torch.Tensor], focal: float, noise: DepthNoiseOptions,
                       rng: np.random.Generator) -> dict[str, torch.Tensor]:
    """A camera's ``images`` (``Camera.get_obs``'s of one env: ``position`` (1, H, W, 3) OpenGL camera frame, mm,
    ``segmentation`` (1, H, W, 1), others kept) as a D435-class camera would give them: the depth (minus the
    positions' z, m) through :func:`~dom_tasks.scene.depth_noise.add_depth_noise` with ``noise``, focal length
    ``focal`` px and ``rng``; ``position`` (float32 now) moved along each pixel's ray to the noisy depth, and
    ``segmentation`` 0 (nothing) where a pixel has no depth. Returns a new dict."""
    position = images["position"]
    depth = -position[0, ..., 2].double().cpu().numpy() / 1000.0
    noisy = add_depth_noise(depth, focal, noise, rng)
    moved = noisy.moved(position[0].double().cpu().numpy(), depth)
    seen = torch.from_numpy(noisy.z16 > 0).to(position.device)
    return {**images, "position": torch.from_numpy(moved.astype(np.float32)).to(position.device)[None],
            "segmentation": images["segmentation"] * seen[None, ..., None]}


def _object_mask(xyzw: torch.Tensor, segmentation: torch.Tensor, segmentation_id: int) -> torch.Tensor:
    return (segmentation.reshape(-1) == segmentation_id) & (xyzw[:, 3] > 0)
