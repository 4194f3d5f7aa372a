"""A minimal URDF writer for robots built from primitive shapes, with inertias computed from the shapes.

Public API:

- :class:`Shape`: a box or cylinder placed in a link frame (metres, radians).
- :class:`Link`, :class:`Joint`: the tree; a link's mass is spread over its shapes by volume, so its centre
  of mass and inertia tensor follow from the geometry (:func:`link_inertial`).
- :func:`urdf_xml` renders the tree as URDF text; :func:`cached_urdf_file` writes it once to a cache file
  named by its content hash and returns the path (URDF loaders want a file).

Cylinders follow URDF: their axis is the shape frame's z axis. All shapes are used for both
visuals and collisions.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
from scipy.spatial.transform import Rotation

from dom_tasks.common.atomic_files import write_atomically

SHAPE_KINDS = ("box", "cylinder")
JOINT_KINDS = ("revolute", "fixed")


@dataclass(frozen=True)
class Shape:
    """A primitive shape in its link's frame.

    ``kind`` is ``"box"`` (``size`` = full extents x, y, z) or ``"cylinder"`` (``size`` = (radius, length)).
    ``xyz`` (m) and ``rpy`` (rad, URDF fixed-axis roll-pitch-yaw) place the shape; ``rgba`` in [0, 1].
    """

    kind: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)

    def __post_init__(self):
        expected = {"box": 3, "cylinder": 2}
        if self.kind not in SHAPE_KINDS:
            raise ValueError(f"shape kind {self.kind!r} is not one of {SHAPE_KINDS}")
        if len(self.size) != expected[self.kind] or min(self.size) <= 0:
            raise ValueError(f"{self.kind} needs {expected[self.kind]} positive sizes, got {self.size}")

    @property
    def volume(self) -> float:
        """Volume in m^3."""
        if self.kind == "box":
            return float(np.prod(self.size))
        radius, length = self.size
        return float(np.pi * radius**2 * length)

    def unit_inertia(self) -> np.ndarray:
        """(3, 3) inertia per kg about the shape's centre, in the shape frame (m^2)."""
        if self.kind == "box":
            x2, y2, z2 = np.square(self.size)
            return np.diag([y2 + z2, x2 + z2, x2 + y2]) / 12.0
        radius, length = self.size
        transverse = (3.0 * radius**2 + length**2) / 12.0
        return np.diag([transverse, transverse, radius**2 / 2.0])

    def rotation(self) -> np.ndarray:
        """(3, 3) rotation of the shape frame in the link frame."""
        return Rotation.from_euler("xyz", self.rpy).as_matrix()


@dataclass(frozen=True)
class Link:
    """A link: ``mass`` (kg) spread over ``shapes``; a link with no shapes is a massless frame."""

    name: str
    mass: float = 0.0
    shapes: tuple[Shape, ...] = ()

    def __post_init__(self):
        if (self.mass > 0) != bool(self.shapes):
            raise ValueError(f"link {self.name!r}: a positive mass needs shapes and shapes need a mass")


@dataclass(frozen=True)
class Joint:
    """A joint from ``parent`` to ``child``; origin ``xyz`` (m) and ``rpy`` (rad) in the parent frame.

    Revolute joints turn about their frame's z axis and need ``limits`` = (lower, upper) rad,
    ``velocity`` (rad/s) and ``effort`` (N m).
    """

    name: str
    kind: str
    parent: str
    child: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    limits: tuple[float, float] | None = None
    velocity: float | None = None
    effort: float | None = None

    def __post_init__(self):
        if self.kind not in JOINT_KINDS:
            raise ValueError(f"joint kind {self.kind!r} is not one of {JOINT_KINDS}")
        if self.kind == "revolute" and None in (self.limits, self.velocity, self.effort):
            raise ValueError(f"revolute joint {self.name!r} needs limits, velocity and effort")


def link_inertial(link: Link) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass (3,) m and inertia tensor (3, 3) kg m^2 about it, in the link frame.

    The link's mass is shared among its shapes in proportion to their volumes (overlaps are counted
    twice, a small error for the slender links this is meant for).
    """
    volumes = np.array([s.volume for s in link.shapes])
    masses = link.mass * volumes / volumes.sum()
    centres = np.array([s.xyz for s in link.shapes])
    com = masses @ centres / link.mass
    inertia = np.zeros((3, 3))
    for shape, mass, centre in zip(link.shapes, masses, centres, strict=True):
        rot = shape.rotation()
        offset = centre - com
        inertia += mass * (rot @ shape.unit_inertia() @ rot.T)
        inertia += mass * (offset @ offset * np.eye(3) - np.outer(offset, offset))
    return com, inertia


def urdf_xml(robot_name: str, links: list[Link], joints: list[Joint]) -> str:
    """URDF text of the tree ``links`` + ``joints`` (numbers printed with 12 significant digits)."""
    names = {link.name for link in links}
    for joint in joints:
        if joint.parent not in names or joint.child not in names:
            raise ValueError(f"joint {joint.name!r} connects unknown links {joint.parent!r} -> {joint.child!r}")
    robot = ElementTree.Element("robot", name=robot_name)
    for link in links:
        _add_link(robot, link)
    for joint in joints:
        _add_joint(robot, joint)
    ElementTree.indent(robot)
    return ElementTree.tostring(robot, encoding="unicode") + "\n"


def cached_urdf_file(robot_name: str, text: str) -> Path:
    """Write ``text`` to ``<cache>/dom/<robot_name>-<hash>.urdf`` unless already there; return the path.

    ``<cache>`` is ``$XDG_CACHE_HOME`` or ``~/.cache``. The write is atomic, so concurrent processes agree.
    """
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "dom"
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = cache / f"{robot_name}-{digest}.urdf"
    if not path.is_file():
        cache.mkdir(parents=True, exist_ok=True)
        write_atomically(path, lambda file: file.write(text.encode()))
    return path


def _fmt(values) -> str:
    return " ".join(f"{0.0 if abs(v) < 1e-15 else float(v):.12g}" for v in values)


def _add_origin(parent: ElementTree.Element, xyz, rpy) -> None:
    ElementTree.SubElement(parent, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))


def _add_geometry(parent: ElementTree.Element, shape: Shape) -> None:
    geometry = ElementTree.SubElement(parent, "geometry")
    if shape.kind == "box":
        ElementTree.SubElement(geometry, "box", size=_fmt(shape.size))
    else:
        radius, length = shape.size
        ElementTree.SubElement(geometry, "cylinder", radius=_fmt([radius]), length=_fmt([length]))


def _add_link(robot: ElementTree.Element, link: Link) -> None:
    element = ElementTree.SubElement(robot, "link", name=link.name)
    if link.mass > 0:
        com, inertia = link_inertial(link)
        inertial = ElementTree.SubElement(element, "inertial")
        _add_origin(inertial, com, (0.0, 0.0, 0.0))
        ElementTree.SubElement(inertial, "mass", value=_fmt([link.mass]))
        ElementTree.SubElement(
            inertial,
            "inertia",
            ixx=_fmt([inertia[0, 0]]),
            ixy=_fmt([inertia[0, 1]]),
            ixz=_fmt([inertia[0, 2]]),
            iyy=_fmt([inertia[1, 1]]),
            iyz=_fmt([inertia[1, 2]]),
            izz=_fmt([inertia[2, 2]]),
        )
    for index, shape in enumerate(link.shapes):
        visual = ElementTree.SubElement(element, "visual", name=f"{link.name}_{index}")
        _add_origin(visual, shape.xyz, shape.rpy)
        _add_geometry(visual, shape)
        material = ElementTree.SubElement(visual, "material", name=f"{link.name}_{index}_color")
        ElementTree.SubElement(material, "color", rgba=_fmt(shape.rgba))
        collision = ElementTree.SubElement(element, "collision")
        _add_origin(collision, shape.xyz, shape.rpy)
        _add_geometry(collision, shape)


def _add_joint(robot: ElementTree.Element, joint: Joint) -> None:
    element = ElementTree.SubElement(robot, "joint", name=joint.name, type=joint.kind)
    ElementTree.SubElement(element, "parent", link=joint.parent)
    ElementTree.SubElement(element, "child", link=joint.child)
    _add_origin(element, joint.xyz, joint.rpy)
    if joint.kind == "revolute":
        ElementTree.SubElement(element, "axis", xyz="0 0 1")
        lower, upper = joint.limits
        ElementTree.SubElement(
            element,
            "limit",
            lower=_fmt([lower]),
            upper=_fmt([upper]),
            velocity=_fmt([joint.velocity]),
            effort=_fmt([joint.effort]),
        )
