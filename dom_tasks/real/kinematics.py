"""The UR3's forward kinematics in the controller's base frame, for the TCP workspace check: numpy only (the
limits run in the streaming thread, at the RTDE rate, with no simulator loaded).

The DH numbers are :data:`dom_tasks.agents.ur3_model.UR3_DH`'s (``tests/test_real_arm_limits.py`` holds them
equal; that module cannot be imported here without loading SAPIEN). The frame is the one ur_rtde's
``getActualTCPPose`` reports in: the DH base frame (ROS ``base``, which is ``base_link`` turned by pi about z).
"""

from __future__ import annotations

import numpy as np

UR3_DH_D = (0.1519, 0.0, 0.0, 0.11235, 0.08535, 0.0819)
"""m: the UR3 (CB3) standard DH ``d`` per joint."""
UR3_DH_A = (0.0, -0.24365, -0.21325, 0.0, 0.0, 0.0)
"""m: the standard DH ``a`` per joint."""
UR3_DH_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
"""rad: the standard DH ``alpha`` per joint."""

CLAMP_TCP_OFFSET = (0.02, 0.0, 0.046)
"""m: dom's clamp TCP in the flange frame (:attr:`dom_tasks.agents.ur3_model.ClampSpec.tcp_offset`)."""


def flange_pose(q: np.ndarray) -> np.ndarray:
    """``(..., 4, 4)`` flange (``tool0``) poses in the base frame, m, of joint positions ``q (..., 6)`` rad."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (6,):
        raise ValueError(f"q must be (..., 6) rad, got shape {q.shape}")
    pose = np.broadcast_to(np.eye(4), (*q.shape[:-1], 4, 4)).copy()
    for i in range(6):
        c, s = np.cos(q[..., i]), np.sin(q[..., i])
        ca, sa = np.cos(UR3_DH_ALPHA[i]), np.sin(UR3_DH_ALPHA[i])
        link = np.zeros((*q.shape[:-1], 4, 4))
        link[..., 0, 0], link[..., 0, 1], link[..., 0, 2], link[..., 0, 3] = c, -s * ca, s * sa, UR3_DH_A[i] * c
        link[..., 1, 0], link[..., 1, 1], link[..., 1, 2], link[..., 1, 3] = s, c * ca, -c * sa, UR3_DH_A[i] * s
        link[..., 2, 1], link[..., 2, 2], link[..., 2, 3] = sa, ca, UR3_DH_D[i]
        link[..., 3, 3] = 1.0
        pose = pose @ link
    return pose


def tcp_position(q: np.ndarray, tcp_offset=CLAMP_TCP_OFFSET) -> np.ndarray:
    """``(..., 3)`` TCP positions in the base frame, m, of ``q (..., 6)`` rad; ``tcp_offset (3,)`` m in the
    flange frame."""
    pose = flange_pose(q)
    return pose[..., :3, 3] + pose[..., :3, :3] @ np.asarray(tcp_offset, dtype=np.float64)
