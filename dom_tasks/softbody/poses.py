"""Rigid poses as 7-vectors: position (x, y, z) metres, then a unit quaternion in (w, x, y, z) order (the
SAPIEN / ManiSkill convention). Vectorised numpy over leading dimensions."""

from __future__ import annotations

import numpy as np


def validate_poses(poses, shape: tuple[int, ...]) -> np.ndarray:
    """``poses`` as float64 of ``shape + (7,)`` with normalised quaternions; ValueError if the shape is
    wrong, a value is not finite or a quaternion is zero. Accepts numpy arrays, torch tensors, lists."""
    if hasattr(poses, "detach"):
        poses = poses.detach().cpu().numpy()
    poses = np.array(poses, dtype=np.float64)
    if poses.shape != tuple(shape) + (7,):
        raise ValueError(f"poses must have shape {tuple(shape) + (7,)}, got {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise ValueError("poses contain NaN or inf")
    norms = np.linalg.norm(poses[..., 3:], axis=-1, keepdims=True)
    if np.any(norms < 1e-12):
        raise ValueError("pose quaternion (w, x, y, z) must be non-zero")
    poses[..., 3:] /= norms
    return poses


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4) wxyz."""
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + q[..., :1] * t + np.cross(u, t)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotation_angle(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Angle (radians, in [0, pi]) of the rotation from q0 to q1, both (..., 4) unit wxyz."""
    dot = np.abs(np.sum(q0 * q1, axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def interpolate_poses(p0: np.ndarray, p1: np.ndarray, s: float) -> np.ndarray:
    """Poses a fraction ``s`` in [0, 1] of the way from p0 to p1 (..., 7): linear in position, slerp in
    rotation (the short way)."""
    out = p0 + s * (p1 - p0)
    q0, q1 = p0[..., 3:], p1[..., 3:].copy()
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    small = sin < 1e-9
    w0 = np.where(small, 1.0 - s, np.sin((1.0 - s) * theta) / np.where(small, 1.0, sin))
    w1 = np.where(small, s, np.sin(s * theta) / np.where(small, 1.0, sin))
    q = w0 * q0 + w1 * q1
    out[..., 3:] = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return out
