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


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions q (..., 4) wxyz."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0], m[..., 0, 1], m[..., 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    m[..., 1, 0], m[..., 1, 1], m[..., 1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    m[..., 2, 0], m[..., 2, 1], m[..., 2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return m


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotation_angle(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Angle (radians, in [0, pi]) of the rotation from q0 to q1, both (..., 4) unit wxyz: the short way,
    whatever the quaternions' signs."""
    dot = np.abs(np.sum(q0 * q1, axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def signed_rotation_angle(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Angle (radians, in [0, 2 pi]) of the turn from q0 to q1, both (..., 4) unit wxyz, reading the signs:
    2 arccos(q0 . q1), so that q1 = -q0 is a full turn (and the same orientation)."""
    return 2.0 * np.arccos(np.clip(np.sum(q0 * q1, axis=-1), -1.0, 1.0))


MAX_TURN_DEGREES = 180.0
"""The largest turn of a grasp in one solve when quaternion signs count (more is ambiguous as a pose)."""


def check_turns(start: np.ndarray, target: np.ndarray) -> None:
    """ValueError if a grasp would turn by more than :data:`MAX_TURN_DEGREES` from ``start`` to ``target``
    ((E, G, 7) poses, unit quaternions) with the quaternions' signs read as part of the turn (see
    :func:`signed_rotation_angle`), naming the first such grasp (and env), its angle and the limit."""
    dot = np.sum(start[..., 3:] * target[..., 3:], axis=-1)
    over = dot < -1e-12  # more than 180 degrees (by more than round-off)
    if np.any(over):
        env, grasp = (int(i) for i in np.argwhere(over)[0])
        angle = np.degrees(signed_rotation_angle(start[env, grasp, 3:], target[env, grasp, 3:]))
        raise ValueError(
            f"grasp {grasp} (env {env}) would turn {angle:.1f} degrees in one solve, more than the limit of "
            f"{MAX_TURN_DEGREES:.0f} degrees (the target quaternion's sign counts: SolverSettings."
            f"signed_rotations): send the turn as several solves of at most {MAX_TURN_DEGREES:.0f} degrees, or "
            f"negate the target quaternion if the short way of {360.0 - angle:.1f} degrees is meant")


def align_quaternions(poses: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``poses`` (..., 7) with each quaternion negated where it points away from the one of ``reference``
    (same shape): the same orientations, each written as the short turn from its reference (e.g. a target
    read back from another library, whose sign convention differs, against the current pose)."""
    poses = np.array(poses, dtype=np.float64)
    flip = np.sum(poses[..., 3:] * np.asarray(reference)[..., 3:], axis=-1) < 0
    poses[..., 3:] = np.where(flip[..., None], -poses[..., 3:], poses[..., 3:])
    return poses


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
