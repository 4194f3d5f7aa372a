"""The limits every arm command passes before it is sent: joint speed, joint range, acceleration, TCP box.

:class:`ArmLimits` holds them for one arm; :func:`limit_command` applies them to a commanded joint velocity at
the measured joint position and returns a :class:`LimitedCommand`: what may be sent and which limits acted.
Nothing is ever sent that these did not pass: the streaming thread (:mod:`dom_tasks.real.streamer`) calls
:func:`limit_command` on the held command at every RTDE cycle, with that cycle's measured joints.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from dom_tasks.common.checks import is_positive, require
from dom_tasks.real.kinematics import CLAMP_TCP_OFFSET, tcp_position

PAPER_JOINT_SPEED = 0.03
"""rad/s: the paper's joint speed limit (the sim tasks' ``joint_speed_clip``)."""

UR3_JOINT_RANGE = ((-2 * np.pi,) * 6, (2 * np.pi,) * 6)
"""rad: the UR3's joint range (lower (6,), upper (6,)); the elbow's is +-pi on the arm itself, but ur_rtde and the
controller report it in +-2 pi: a lab narrows :attr:`ArmLimits.joint_lower` / ``joint_upper`` to its setup."""

READY_TCP_BOX = ((-0.52, -0.15, 0.03), (-0.22, 0.15, 0.22))
"""m: the default TCP workspace box in the arm's base frame (ur_rtde's): +-15 cm around dom's ready TCP
(-0.37, 0, 0.10) in x and y, 3-22 cm above the base plane in z."""


@dataclass(frozen=True)
class ArmLimits:
    """One arm's command limits; each invalid value raises a ValueError naming it and what is allowed.

    Attributes:
        joint_speed: rad/s, the largest speed of any joint (> 0; the paper's 0.03); faster components are clipped
            to it (counted in :attr:`LimitedCommand.clipped`).
        acceleration: rad/s^2, speedJ's joint acceleration (> 0), the ramp to each new command.
        max_acceleration: rad/s^2, the largest ``acceleration`` allowed (a configuration above it is refused).
        joint_lower, joint_upper: rad (6,) each, the joint range; a joint whose position one ``lookahead_s``
            ahead would leave it, moving outward, is stopped (its component set to 0).
        tcp_low, tcp_high: m (3,) each, the TCP workspace box in the arm's base frame; an arm whose TCP one
            ``lookahead_s`` ahead would be outside it, and farther out than now, is stopped (all six to 0).
        tcp_offset: m (3,), the TCP in the flange frame (dom's clamp).
        lookahead_s: s (> 0), how far ahead the range and box are checked: at least the time the arm needs to
            stop (``joint_speed / acceleration``) plus a control period.
    """

    joint_speed: float = PAPER_JOINT_SPEED
    acceleration: float = 0.5
    max_acceleration: float = 1.0
    joint_lower: tuple[float, ...] = UR3_JOINT_RANGE[0]
    joint_upper: tuple[float, ...] = UR3_JOINT_RANGE[1]
    tcp_low: tuple[float, ...] = READY_TCP_BOX[0]
    tcp_high: tuple[float, ...] = READY_TCP_BOX[1]
    tcp_offset: tuple[float, ...] = CLAMP_TCP_OFFSET
    lookahead_s: float = 0.2

    def __post_init__(self):
        for name in ("joint_speed", "acceleration", "max_acceleration", "lookahead_s"):
            value = getattr(self, name)
            require(name, value, is_positive(value), "a positive finite number", "ArmLimits")
        require("joint_speed", self.joint_speed, self.joint_speed <= np.pi, "<= pi rad/s (the UR3's slowest joint)",
                "ArmLimits")
        require("acceleration", self.acceleration, self.acceleration <= self.max_acceleration,
                f"<= max_acceleration = {self.max_acceleration} rad/s^2", "ArmLimits")
        for low, high, size in (("joint_lower", "joint_upper", 6), ("tcp_low", "tcp_high", 3)):
            lo, hi = np.asarray(getattr(self, low), float), np.asarray(getattr(self, high), float)
            require(f"{low}, {high}", (getattr(self, low), getattr(self, high)),
                    lo.shape == hi.shape == (size,) and np.isfinite(lo).all() and np.isfinite(hi).all()
                    and bool((lo < hi).all()), f"two finite ({size},) arrays with {low} < {high}", "ArmLimits")
        require("tcp_offset", self.tcp_offset, np.shape(self.tcp_offset) == (3,), "(3,) m", "ArmLimits")

    def joints_inside(self, q: np.ndarray) -> bool:
        """Whether joint positions ``q (6,)`` rad are inside the joint range."""
        return bool(((np.asarray(self.joint_lower) <= q) & (q <= np.asarray(self.joint_upper))).all())

    def tcp_outside(self, q: np.ndarray) -> float:
        """m: how far the TCP at ``q (6,)`` rad is outside the box (0 inside)."""
        tcp = tcp_position(q, self.tcp_offset)
        below, above = np.asarray(self.tcp_low) - tcp, tcp - np.asarray(self.tcp_high)
        return float(np.linalg.norm(np.maximum(np.maximum(below, above), 0.0)))


class LimitedCommand(NamedTuple):
    """A command after :func:`limit_command`.

    Attributes:
        qd: ``(6,)`` rad/s, what may be sent.
        clipped: joint components clipped to the speed limit.
        range_stopped: joint components stopped at the joint range.
        box_stopped: whether the whole arm was stopped at the TCP box.
    """

    qd: np.ndarray
    clipped: int
    range_stopped: int
    box_stopped: bool

    @property
    def limited(self) -> bool:
        """Whether any limit changed the command."""
        return bool(self.clipped or self.range_stopped or self.box_stopped)


def limit_command(qd: np.ndarray, q: np.ndarray, limits: ArmLimits) -> LimitedCommand:
    """The joint velocity ``qd (6,)`` rad/s made safe at the measured joints ``q (6,)`` rad: clipped to
    ``limits.joint_speed``, joints that would leave the range within ``limits.lookahead_s`` stopped, the arm
    stopped if its TCP would leave the box (or go farther out of it). ValueError for a non-finite or misshapen
    ``qd`` or ``q`` (nothing is sent then: the streamer stops the arms)."""
    qd, q = np.asarray(qd, dtype=np.float64), np.asarray(q, dtype=np.float64)
    if qd.shape != (6,) or q.shape != (6,) or not (np.isfinite(qd).all() and np.isfinite(q).all()):
        raise ValueError(f"an arm command needs finite qd (6,) rad/s and q (6,) rad; got qd {qd.tolist()}, "
                         f"q {q.tolist()}")
    clipped = int((np.abs(qd) > limits.joint_speed).sum())
    safe = np.clip(qd, -limits.joint_speed, limits.joint_speed)
    ahead = q + safe * limits.lookahead_s
    outward = ((ahead < np.asarray(limits.joint_lower)) & (safe < 0)) | ((ahead > np.asarray(limits.joint_upper))
                                                                        & (safe > 0))
    safe[outward] = 0.0
    box_stopped = False
    if np.any(safe):
        beyond = limits.tcp_outside(q + safe * limits.lookahead_s)
        if beyond > 0 and beyond >= limits.tcp_outside(q):
            safe[:] = 0.0
            box_stopped = True
    return LimitedCommand(safe, clipped, int(outward.sum()), box_stopped)
