"""Frictionless contact of the soft body's surface nodes with static obstacles: a table plane and boxes.

Each surface node that penetrates an obstacle by depth d > 0 (along the obstacle's outward normal n) gets
the smooth penalty energy k d^2 / 2 (force k d n, Hessian k n n^T), k in N/m per node. Boxes are oriented
(pose: centre + wxyz quaternion) and push a node out through their nearest face.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import warp as wp

from dom_tasks.common.checks import is_finite, require
from dom_tasks.softbody.node_kernels import rotate_wxyz


@dataclass(frozen=True)
class TablePlane:
    """The half-space z < ``height`` (metres) is solid."""

    height: float = 0.0

    def __post_init__(self):
        require("table height", self.height, is_finite(self.height), "finite")


@dataclass(frozen=True)
class StaticBox:
    """A solid box: ``center`` (3,) m, ``half_extents`` (3,) m, orientation ``quat_wxyz`` (4,)."""

    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)

    def __post_init__(self):
        center, half, quat = (np.asarray(v, dtype=np.float64) for v in (self.center, self.half_extents,
                                                                          self.quat_wxyz))
        if center.shape != (3,) or half.shape != (3,) or quat.shape != (4,):
            raise ValueError("a box needs center (3,), half_extents (3,) and quat_wxyz (4,)")
        if not (np.all(np.isfinite(center)) and np.all(np.isfinite(half)) and np.all(np.isfinite(quat))):
            raise ValueError(f"box center, half extents and quaternion must be finite, got {self}")
        if np.any(half <= 0):
            raise ValueError(f"box half extents must be positive, got {self.half_extents}")
        if not np.linalg.norm(quat) > 0:
            raise ValueError("box quaternion must be non-zero")


Obstacle = TablePlane | StaticBox


class ContactSet:
    """Obstacles packed for the kernels: ``planes`` (P,) float64 heights and ``boxes`` (B, 10) float64 rows
    (centre, half extents, unit wxyz quaternion), on ``device``."""

    def __init__(self, obstacles: Sequence[Obstacle], device):
        heights, boxes = [], []
        for obstacle in obstacles:
            if isinstance(obstacle, TablePlane):
                heights.append(float(obstacle.height))
            elif isinstance(obstacle, StaticBox):
                q = np.asarray(obstacle.quat_wxyz, dtype=np.float64)
                boxes.append(np.concatenate([obstacle.center, obstacle.half_extents, q / np.linalg.norm(q)]))
            else:
                raise ValueError(f"unknown obstacle {obstacle!r}: use TablePlane or StaticBox")
        self.num_planes, self.num_boxes = len(heights), len(boxes)
        self.planes = wp.array(np.array(heights, dtype=np.float64).reshape(-1), dtype=wp.float64, device=device)
        self.boxes = wp.array(np.array(boxes, dtype=np.float64).reshape(-1, 10), dtype=wp.float64, device=device)

    @property
    def empty(self) -> bool:
        return self.num_planes + self.num_boxes == 0


@wp.func
def box_penetration(p: wp.vec3d, boxes: wp.array2d(dtype=wp.float64), b: int):
    """(depth, outward normal) of point p in box b; depth <= 0 outside."""
    c = wp.vec3d(boxes[b, 0], boxes[b, 1], boxes[b, 2])
    q = wp.vec4d(boxes[b, 6], boxes[b, 7], boxes[b, 8], boxes[b, 9])
    q_inv = wp.vec4d(q[0], -q[1], -q[2], -q[3])
    local = rotate_wxyz(q_inv, p - c)
    depth = wp.float64(1.0e30)
    axis = wp.int32(0)
    for i in range(3):
        d = boxes[b, 3 + i] - wp.abs(local[i])
        if d < depth:
            depth = d
            axis = i
    n_local = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    n_local[axis] = wp.sign(local[axis])
    if local[axis] == wp.float64(0.0):
        n_local[axis] = wp.float64(1.0)
    return depth, rotate_wxyz(q, n_local)


@wp.kernel
def contact_kernel(x: wp.array(dtype=wp.vec3d), surface_nodes: wp.array(dtype=wp.int32),
                   planes: wp.array(dtype=wp.float64), boxes: wp.array2d(dtype=wp.float64),
                   stiffness: wp.float64, num_nodes: int, fixed: wp.array(dtype=wp.int32),
                   diag_index: wp.array(dtype=wp.int32), blocks_per_env: int,
                   hessian_envs: wp.array(dtype=wp.int32),
                   energy: wp.array(dtype=wp.float64), gradient: wp.array(dtype=wp.vec3d),
                   values: wp.array(dtype=wp.mat33d)):
    """Thread e * S + s handles surface node s of env e: adds the penalty energy to ``energy`` (num_envs,),
    its gradient to ``gradient`` and (in the envs where ``hessian_envs`` (num_envs,) is 1, free nodes only)
    k n n^T to the diagonal block."""
    tid = wp.tid()
    num_surface = surface_nodes.shape[0]
    env = tid // num_surface
    i = surface_nodes[tid - env * num_surface]
    node = env * num_nodes + i
    p = x[node]
    e = wp.float64(0.0)
    g = wp.vec3d()
    h = wp.mat33d()
    for k in range(planes.shape[0]):
        d = planes[k] - p[2]
        if d > wp.float64(0.0):
            n = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(1.0))
            e += wp.float64(0.5) * stiffness * d * d
            g -= stiffness * d * n
            h += stiffness * wp.outer(n, n)
    for b in range(boxes.shape[0]):
        d, n = box_penetration(p, boxes, b)
        if d > wp.float64(0.0):
            e += wp.float64(0.5) * stiffness * d * d
            g -= stiffness * d * n
            h += stiffness * wp.outer(n, n)
    if e > wp.float64(0.0):
        wp.atomic_add(energy, env, e)
        wp.atomic_add(gradient, node, g)
        if hessian_envs[env] == 1 and fixed[i] == 0:
            wp.atomic_add(values, diag_index[i] + env * blocks_per_env, h)
