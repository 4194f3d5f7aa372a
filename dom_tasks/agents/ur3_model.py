"""The UR3 (CB3) with a rigid clamp: kinematics, limits, masses and shapes, and its URDF.

Public API:

- :data:`UR3_DH`: the arm's standard Denavit-Hartenberg table (metres, radians) with joint limits; the one
  place these numbers live.
- :data:`CLAMP`: the clamp's dimensions; its grasp box (where a grasped object is held) in the TCP frame.
- :func:`ur3_urdf` (URDF text) and :func:`ur3_urdf_path` (that text written once to a cache file).

Frames follow ROS ``ur_description`` (default kinematics): ``base_link`` is the mounting frame, the DH base
frame ``base_link_inertia`` is it turned by pi about z (so at q = 0 the arm stretches along +x of
``base_link``), joint ``i``'s origin is ``Tx(a_{i-1}) Rx(alpha_{i-1}) Tz(d_i)`` in link ``i-1`` and its axis
is the link's z axis; ``tool0`` is the flange frame (z out of the flange). So ``tool0`` in ``base_link``
is ``Rz(pi) * prod_i Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``.

The clamp is a rigid C shape on the flange: a spine along the tool axis and two parallel jaws reaching out
along tool +x, ``jaw_gap`` apart along the tool axis. With the tool pointing down, a flat sponge's edge sits
between the upper and lower jaw. ``tcp`` is the centre of the space between the jaws, oriented as ``tool0``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from dom_tasks.agents.urdf_builder import Joint, Link, Shape, cached_urdf_file, urdf_xml

PI = np.pi


@dataclass(frozen=True)
class DHJoint:
    """One revolute joint: standard DH ``d``, ``a`` (m), ``alpha`` (rad); limits in rad, rad/s, N m."""

    name: str
    d: float
    a: float
    alpha: float
    position_limit: float
    velocity_limit: float
    effort_limit: float


UR3_DH: tuple[DHJoint, ...] = (
    DHJoint("shoulder_pan_joint", d=0.1519, a=0.0, alpha=PI / 2, position_limit=2 * PI,
            velocity_limit=PI, effort_limit=56.0),
    DHJoint("shoulder_lift_joint", d=0.0, a=-0.24365, alpha=0.0, position_limit=2 * PI,
            velocity_limit=PI, effort_limit=56.0),
    DHJoint("elbow_joint", d=0.0, a=-0.21325, alpha=0.0, position_limit=PI,
            velocity_limit=PI, effort_limit=28.0),
    DHJoint("wrist_1_joint", d=0.11235, a=0.0, alpha=PI / 2, position_limit=2 * PI,
            velocity_limit=2 * PI, effort_limit=12.0),
    DHJoint("wrist_2_joint", d=0.08535, a=0.0, alpha=-PI / 2, position_limit=2 * PI,
            velocity_limit=2 * PI, effort_limit=12.0),
    DHJoint("wrist_3_joint", d=0.0819, a=0.0, alpha=0.0, position_limit=2 * PI,
            velocity_limit=2 * PI, effort_limit=12.0),
)  # fmt: skip
"""The UR3 (CB3) DH table; joints in chain order."""

JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in UR3_DH)
ARM_LINK_NAMES = ("shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link",
                  "wrist_3_link")  # fmt: skip
"""The link each joint of :data:`UR3_DH` moves."""


@dataclass(frozen=True)
class ClampSpec:
    """Dimensions (m) and mass (kg) of the rigid C clamp on the flange; see the module docstring."""

    plate_radius: float = 0.032
    plate_thickness: float = 0.008
    neck: float = 0.010  # spine length between the plate and the upper jaw
    spine_thickness: float = 0.012  # along tool x, behind the jaws (x < 0)
    jaw_length: float = 0.040  # along tool +x
    jaw_width: float = 0.040  # along tool y
    jaw_thickness: float = 0.008  # along tool z
    jaw_gap: float = 0.040  # between the jaws' inner faces, along tool z
    mass: float = 0.15

    @property
    def tcp_offset(self) -> np.ndarray:
        """(3,) position of ``tcp`` in ``tool0`` (m): the centre of the gap between the jaws."""
        z = self.plate_thickness + self.neck + self.jaw_thickness + self.jaw_gap / 2
        return np.array([self.jaw_length / 2, 0.0, z])

    @property
    def grasp_half_extents(self) -> np.ndarray:
        """(3,) half extents (m) of the box between the jaws, centred on ``tcp`` and aligned with it."""
        return np.array([self.jaw_length, self.jaw_width, self.jaw_gap]) / 2

    def shapes(self) -> tuple[Shape, ...]:
        """The plate, spine and two jaws in the ``tool0`` frame."""
        upper_z = self.plate_thickness + self.neck + self.jaw_thickness / 2
        lower_z = upper_z + self.jaw_thickness + self.jaw_gap
        spine_top = self.plate_thickness
        spine_bottom = lower_z + self.jaw_thickness / 2
        jaw_x = (self.jaw_length - self.spine_thickness) / 2
        jaw_size = (self.jaw_length + self.spine_thickness, self.jaw_width, self.jaw_thickness)
        return (
            Shape("cylinder", (self.plate_radius, self.plate_thickness), (0, 0, self.plate_thickness / 2),
                  rgba=CLAMP_GREY),
            Shape("box", (self.spine_thickness, self.jaw_width, spine_bottom - spine_top),
                  (-self.spine_thickness / 2, 0, (spine_top + spine_bottom) / 2), rgba=CLAMP_GREY),
            Shape("box", jaw_size, (jaw_x, 0, upper_z), rgba=CLAMP_GREY),
            Shape("box", jaw_size, (jaw_x, 0, lower_z), rgba=CLAMP_GREY),
        )  # fmt: skip


CLAMP = ClampSpec()

UR_GREY = (0.78, 0.79, 0.80, 1.0)
UR_BLUE = (0.42, 0.62, 0.80, 1.0)
CLAMP_GREY = (0.25, 0.25, 0.27, 1.0)

# Shape helpers: cylinders along a link axis. ``z0``/``z1`` bound the cylinder along that axis.
ALONG_X = (0.0, PI / 2, 0.0)
ALONG_Y = (-PI / 2, 0.0, 0.0)


def _z_cylinder(radius, z0, z1, x=0.0, y=0.0, rgba=UR_GREY) -> Shape:
    return Shape("cylinder", (radius, z1 - z0), (x, y, (z0 + z1) / 2), rgba=rgba)


def _x_tube(radius, x0, x1, z) -> Shape:
    return Shape("cylinder", (radius, abs(x1 - x0)), ((x0 + x1) / 2, 0.0, z), ALONG_X, UR_GREY)


def _arm_links() -> list[Link]:
    """The seven arm links with the UR3's masses (kg) and shapes that look like it.

    The physical upper arm sits ``SHOULDER_OFFSET`` along the shoulder-lift axis and the forearm
    ``FOREARM_OFFSET``; the DH table hides these offsets (d4 = 0.11235 is their net effect).
    """
    d1, a2, a3 = UR3_DH[0].d, UR3_DH[1].a, UR3_DH[2].a
    d4, d5, d6 = UR3_DH[3].d, UR3_DH[4].d, UR3_DH[5].d
    shoulder_offset, forearm_offset = 0.1198, 0.0273
    base_height = 0.086
    return [
        Link("base_link"),
        Link("base_link_inertia", 2.0, (
            _z_cylinder(0.064, 0.0, base_height),
            _z_cylinder(0.066, 0.0, 0.012, rgba=UR_BLUE),
        )),
        Link("shoulder_link", 2.0, (
            _z_cylinder(0.046, base_height - d1, 0.046),
            Shape("cylinder", (0.046, 0.092), (0.0, 0.0, 0.0), ALONG_Y, UR_GREY),
        )),
        Link("upper_arm_link", 3.42, (
            _z_cylinder(0.046, 0.046, shoulder_offset + 0.04),
            _z_cylinder(0.047, shoulder_offset + 0.04, shoulder_offset + 0.05, rgba=UR_BLUE),
            _x_tube(0.034, 0.0, a2, shoulder_offset),
            _z_cylinder(0.040, forearm_offset + 0.04, shoulder_offset + 0.04, x=a2),
        )),
        Link("forearm_link", 1.26, (
            _z_cylinder(0.040, -0.01, forearm_offset + 0.04),
            _z_cylinder(0.041, -0.02, -0.01, rgba=UR_BLUE),
            _x_tube(0.028, 0.0, a3, forearm_offset),
        )),
        Link("wrist_1_link", 0.8, (
            _z_cylinder(0.032, forearm_offset - d4 - 0.03, 0.032),
            _z_cylinder(0.033, 0.032, 0.040, rgba=UR_BLUE),
        )),
        Link("wrist_2_link", 0.8, (
            _z_cylinder(0.032, -d5 + 0.03, 0.032),
            _z_cylinder(0.033, 0.032, 0.040, rgba=UR_BLUE),
        )),
        Link("wrist_3_link", 0.35, (
            _z_cylinder(0.032, -d6 + 0.03, -0.006),
            _z_cylinder(0.033, -0.006, 0.0, rgba=UR_BLUE),
        )),
    ]


def _joint_origin(previous: DHJoint | None, joint: DHJoint | None):
    """``Tx(a_prev) Rx(alpha_prev) Tz(d)`` as URDF (xyz, rpy); ``None`` stands for a zero row."""
    a, alpha = (previous.a, previous.alpha) if previous else (0.0, 0.0)
    d = joint.d if joint else 0.0
    return (a, -np.sin(alpha) * d, np.cos(alpha) * d), (alpha, 0.0, 0.0)


def ur3_urdf(clamp: ClampSpec = CLAMP) -> str:
    """URDF text of the UR3 with ``clamp``; links ``base_link`` -> ... -> ``tool0`` -> ``clamp`` -> ``tcp``."""
    links = _arm_links() + [Link("tool0"), Link("clamp", clamp.mass, clamp.shapes()), Link("tcp")]
    joints = [Joint("base_link-base_link_inertia", "fixed", "base_link", "base_link_inertia", rpy=(0, 0, PI))]
    parents = ("base_link_inertia",) + ARM_LINK_NAMES[:-1]
    for index, (dh, parent, child) in enumerate(zip(UR3_DH, parents, ARM_LINK_NAMES, strict=True)):
        xyz, rpy = _joint_origin(UR3_DH[index - 1] if index else None, dh)
        limit = dh.position_limit
        joints.append(Joint(dh.name, "revolute", parent, child, xyz, rpy, (-limit, limit),
                            dh.velocity_limit, dh.effort_limit))  # fmt: skip
    xyz, rpy = _joint_origin(UR3_DH[-1], None)
    joints += [
        Joint("wrist_3-tool0", "fixed", "wrist_3_link", "tool0", xyz, rpy),
        Joint("tool0-clamp", "fixed", "tool0", "clamp"),
        Joint("clamp-tcp", "fixed", "clamp", "tcp", tuple(clamp.tcp_offset)),
    ]
    return urdf_xml("ur3", links, joints)


@cache
def ur3_urdf_path() -> Path:
    """Path of a cache file holding :func:`ur3_urdf` (written on first use, nothing downloaded)."""
    return cached_urdf_file("ur3", ur3_urdf())
