"""Rigid shapes that hide the sponge from the ray-cast camera: boxes and cylinders posed per env.

:class:`Occluders` holds ``S`` primitive shapes for each of ``E`` envs (their sizes shared, their world poses per
env); :func:`arm_occluders` builds the UR3 links nearest the sponge (clamp, wrist) at the arms' TCP poses from the
UR3's URDF, :func:`static_box_occluders` a fixed box such as Task B's block. The Warp functions
:func:`ray_shape_entry` intersect a ray with one shape, for :mod:`dom_tasks.scene.raycast_camera`'s kernel.

Poses are (x, y, z, qw, qx, qy, qz): metres and a unit quaternion in wxyz order (SAPIEN / ManiSkill).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from xml.etree import ElementTree

import numpy as np
import torch
import warp as wp
from scipy.spatial.transform import Rotation

from dom_tasks.agents.ur3_model import ur3_urdf

BOX = 0
"""Shape kind: a box, ``sizes`` its half extents (m) along its frame's x, y, z."""
CYLINDER = 1
"""Shape kind: a cylinder about its frame's z axis, ``sizes`` (radius, radius, half length) m."""


@dataclass(frozen=True)
class Occluders:
    """``S`` rigid shapes per env, in the world.

    Attributes:
        kinds: ``(S,)`` int32, :data:`BOX` or :data:`CYLINDER`.
        sizes: ``(S, 3)`` float32 m: a box's half extents, a cylinder's (radius, radius, half length).
        poses: ``(E, S, 7)`` float32 world poses (x, y, z, qw, qx, qy, qz) of each shape's frame (its centre).
    """

    kinds: np.ndarray
    sizes: np.ndarray
    poses: np.ndarray

    def __post_init__(self):
        kinds, sizes, poses = (np.asarray(a) for a in (self.kinds, self.sizes, self.poses))
        if kinds.ndim != 1 or sizes.shape != (len(kinds), 3) or poses.ndim != 3 or poses.shape[1:] != (len(kinds), 7):
            raise ValueError(f"Occluders need kinds (S,), sizes (S, 3) and poses (E, S, 7); got {kinds.shape}, "
                             f"{sizes.shape} and {poses.shape}")
        if not np.isin(kinds, (BOX, CYLINDER)).all():
            raise ValueError(f"shape kinds must be BOX ({BOX}) or CYLINDER ({CYLINDER}), got {np.unique(kinds)}")
        if not (np.isfinite(sizes).all() and np.isfinite(poses).all()) or (sizes <= 0).any():
            raise ValueError("occluder sizes must be finite and positive and their poses finite")
        object.__setattr__(self, "kinds", kinds.astype(np.int32))
        object.__setattr__(self, "sizes", sizes.astype(np.float32))
        object.__setattr__(self, "poses", poses.astype(np.float32))

    @property
    def num_envs(self) -> int:
        return self.poses.shape[0]

    @property
    def num_shapes(self) -> int:
        return len(self.kinds)

    @staticmethod
    def concat(*groups: Occluders) -> Occluders:
        """The shapes of all ``groups`` (of the same envs) together."""
        if len({group.num_envs for group in groups}) != 1:
            raise ValueError(f"occluder groups cover different env counts: {[g.num_envs for g in groups]}")
        return Occluders(np.concatenate([g.kinds for g in groups]), np.concatenate([g.sizes for g in groups]),
                         np.concatenate([g.poses for g in groups], axis=1))

    def warp_arrays(self, device: str) -> tuple[wp.array, wp.array, wp.array, wp.array]:
        """What :func:`ray_shape_entry` reads, on ``device``: ``kinds (S,) int32``, ``sizes (S,) vec3``, the world
        to shape transforms ``(E, S)`` (Warp's (p, q xyzw)) and bounding spheres ``(E, S) vec4`` (centre, radius m)."""
        world_to_shape = Rotation.from_quat(self.poses[..., [4, 5, 6, 3]].reshape(-1, 4)).inv()
        shift = -world_to_shape.apply(self.poses[..., :3].reshape(-1, 3))
        inverse = np.concatenate([shift, world_to_shape.as_quat()], axis=1).reshape(self.poses.shape)
        radius = np.linalg.norm(np.where(self.kinds[:, None] == BOX, self.sizes, self.sizes * [1, 0, 1]), axis=1)
        spheres = np.concatenate([self.poses[..., :3], np.broadcast_to(radius, self.poses.shape[:2])[..., None]], -1)
        return (wp.array(self.kinds, dtype=wp.int32, device=device),
                wp.array(self.sizes, dtype=wp.vec3, device=device),
                wp.array(inverse.astype(np.float32), dtype=wp.transform, device=device),
                wp.array(spheres.astype(np.float32), dtype=wp.vec4, device=device))


def arm_occluders(tcp_poses, wrist_angles=None) -> Occluders:
    """The shapes of both arms' links nearest the sponge, at TCP poses ``(E, 2, 7)`` (left, right; numpy or torch).

    The links rigid with the TCP, ``clamp`` (mounting plate, spine, both jaws) and ``wrist_3_link``, and, given
    ``wrist_angles`` ``(E, 2)`` rad (each arm's ``wrist_3_joint``, its 6th joint), ``wrist_2_link`` too. Shapes and
    joints come from the UR3's URDF (:func:`~dom_tasks.agents.ur3_model.ur3_urdf`: what the renderer draws), each
    link placed by walking its joints up from ``tcp``.
    """
    poses = _as_numpy(tcp_poses).astype(np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (2, 7):
        raise ValueError(f"tcp_poses must be (E, 2, 7) (left, right; x, y, z, qw, qx, qy, qz), got {poses.shape}")
    envs = poses.shape[0]
    angles = None if wrist_angles is None else _as_numpy(wrist_angles).astype(np.float64).reshape(-1)
    if angles is not None and angles.shape != (2 * envs,):
        raise ValueError(f"wrist_angles must be (E, 2) = ({envs}, 2) rad, got {np.shape(wrist_angles)}")
    links, joints = _ur3_geometry()
    frame = np.tile(np.eye(4), (2 * envs, 1, 1))
    frame[:, :3, :3] = Rotation.from_quat(poses[..., [4, 5, 6, 3]].reshape(-1, 4)).as_matrix()
    frame[:, :3, 3] = poses[..., :3].reshape(-1, 3)
    kinds, sizes, placed = [], [], []
    link = "tcp"
    while link in joints:
        for kind, size, local in links.get(link, ()):
            kinds.append(kind)
            sizes.append(size)
            placed.append(frame @ local)  # (2E, 4, 4)
        parent, revolute, origin = joints[link]
        if (revolute and angles is None) or link == "wrist_2_link":
            break
        turn = np.tile(np.eye(4), (2 * envs, 1, 1))
        if revolute:
            turn[:, :3, :3] = Rotation.from_euler("z", angles[:, None]).as_matrix()
        frame = frame @ np.linalg.inv(origin @ turn)
        link = parent
    world = np.stack(placed, axis=1).reshape(envs, 2, len(placed), 4, 4).reshape(envs, -1, 4, 4)
    pose = np.concatenate([world[..., :3, 3], Rotation.from_matrix(world[..., :3, :3].reshape(-1, 3, 3))
                           .as_quat()[:, [3, 0, 1, 2]].reshape(*world.shape[:2], 4)], axis=-1)
    return Occluders(np.tile(kinds, 2), np.tile(np.array(sizes), (2, 1)), pose)


def static_box_occluders(center, half_extents, num_envs: int) -> Occluders:
    """One axis-aligned box at ``center`` (3,) m with ``half_extents`` (3,) m, the same in all ``num_envs``."""
    pose = np.concatenate([np.asarray(center, dtype=np.float64), [1.0, 0.0, 0.0, 0.0]])
    return Occluders(np.array([BOX]), np.asarray(half_extents, dtype=np.float64)[None],
                     np.tile(pose, (num_envs, 1, 1)))


@cache
def _ur3_geometry() -> tuple[dict, dict]:
    """From the UR3's URDF: per link its shapes ``[(kind, sizes (3,), pose in the link (4, 4))]``, and per child
    link its joint ``(parent, revolute, origin (4, 4))`` (a revolute joint turns about its frame's z axis)."""
    robot = ElementTree.fromstring(ur3_urdf())
    links = {}
    for link in robot.iter("link"):
        shapes = []
        for visual in link.iter("visual"):
            geometry = visual.find("geometry")
            box, cylinder = geometry.find("box"), geometry.find("cylinder")
            if box is not None:
                shapes.append((BOX, np.array(box.get("size").split(), float) / 2, _origin(visual)))
            elif cylinder is not None:
                radius, length = float(cylinder.get("radius")), float(cylinder.get("length"))
                shapes.append((CYLINDER, np.array([radius, radius, length / 2]), _origin(visual)))
            else:
                raise ValueError(f"UR3 link {link.get('name')!r} has a visual that is neither a box nor a cylinder")
        links[link.get("name")] = shapes
    joints = {joint.find("child").get("link"): (joint.find("parent").get("link"), joint.get("type") == "revolute",
                                                 _origin(joint)) for joint in robot.iter("joint")}
    return links, joints


def _origin(element) -> np.ndarray:
    """The ``(4, 4)`` transform of a URDF element's ``<origin xyz rpy>`` (fixed-axis roll, pitch, yaw)."""
    origin = element.find("origin")
    transform = np.eye(4)
    transform[:3, :3] = Rotation.from_euler("xyz", np.array(origin.get("rpy").split(), float)).as_matrix()
    transform[:3, 3] = np.array(origin.get("xyz").split(), float)
    return transform


def _as_numpy(value) -> np.ndarray:
    return value.detach().cpu().numpy() if isinstance(value, torch.Tensor) else np.asarray(value)


@wp.func
def ray_shape_entry(kind: int, size: wp.vec3, world_to_shape: wp.transform, sphere: wp.vec4, origin: wp.vec3,
                    direction: wp.vec3, t_min: float, t_max: float) -> float:
    """The ray parameter (m along the unit ``direction``) where the ray enters the shape within
    ``[t_min, t_max]``; ``t_min`` if it starts inside; ``t_max`` if it misses (at once if it passes outside the
    shape's bounding ``sphere``)."""
    to_centre = wp.vec3(sphere[0], sphere[1], sphere[2]) - origin
    along = wp.dot(to_centre, direction)
    if wp.dot(to_centre, to_centre) - along * along > sphere[3] * sphere[3]:
        return t_max
    o = wp.transform_point(world_to_shape, origin)
    d = wp.transform_vector(world_to_shape, direction)
    if kind == 0:
        return _ray_box_entry(size, o, d, t_min, t_max)
    return _ray_cylinder_entry(size[0], size[2], o, d, t_min, t_max)


@wp.func
def _slab(o: float, d: float, half: float, t_near: float, t_far: float) -> wp.vec2:
    """The interval ``[t_near, t_far]`` narrowed to where ``|o + t d| <= half`` (empty: near > far)."""
    if wp.abs(d) < 1.0e-12:
        if wp.abs(o) > half:
            return wp.vec2(1.0, 0.0)
        return wp.vec2(t_near, t_far)
    a = (-half - o) / d
    b = (half - o) / d
    return wp.vec2(wp.max(t_near, wp.min(a, b)), wp.min(t_far, wp.max(a, b)))


@wp.func
def _ray_box_entry(half: wp.vec3, o: wp.vec3, d: wp.vec3, t_min: float, t_max: float) -> float:
    span = _slab(o[0], d[0], half[0], t_min, t_max)
    span = _slab(o[1], d[1], half[1], span[0], span[1])
    span = _slab(o[2], d[2], half[2], span[0], span[1])
    if span[0] > span[1]:
        return t_max
    return span[0]


@wp.func
def _ray_cylinder_entry(radius: float, half_length: float, o: wp.vec3, d: wp.vec3, t_min: float,
                        t_max: float) -> float:
    span = _slab(o[2], d[2], half_length, t_min, t_max)  # between the caps
    a = d[0] * d[0] + d[1] * d[1]
    c = o[0] * o[0] + o[1] * o[1] - radius * radius
    if a < 1.0e-12:  # parallel to the axis
        if c > 0.0:
            return t_max
    else:
        b = o[0] * d[0] + o[1] * d[1]
        disc = b * b - a * c
        if disc < 0.0:
            return t_max
        root = wp.sqrt(disc)
        span = wp.vec2(wp.max(span[0], (-b - root) / a), wp.min(span[1], (-b + root) / a))
    if span[0] > span[1]:
        return t_max
    return span[0]
