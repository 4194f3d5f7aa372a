"""A stand-in for two things the bridge talks to: a UR controller, and ur_rtde's interfaces to it.

**This is not ur_rtde and not a robot.** It has ur_rtde's class and method names and signatures (ur_rtde 1.6.5:
``RTDEControlInterface(hostname, frequency=-1.0, flags=1, ur_cap_port=50002, rt_priority=0)`` with ``speedJ(qd,
acceleration=0.5, time=0.0)``, ``speedStop(a=10.0)``, ``initPeriod()``, ``waitPeriod(t)``, ``getStepTime()``,
``setWatchdog(min_frequency=10.0)``, ``kickWatchdog()``, ``isConnected()``, ``isProgramRunning()``,
``stopScript()``, ``disconnect()``; ``RTDEReceiveInterface(hostname, frequency=-1.0, variables=[], verbose=False,
use_upper_range_registers=False, rt_priority=0)`` with ``getActualQ()``, ``getActualQd()``, ``getActualTCPPose()``,
``getTimestamp()``, ``isProtectiveStopped()``, ``isEmergencyStopped()``, ``isConnected()``, ``disconnect()``), so
the bridge's code runs unchanged against it, in the tests and in dry runs. Behind it, each arm
(:class:`StandInArm`) is a joint-space integrator: ``speedJ`` ramps the joint velocity to the command at its
acceleration, ``speedStop`` ramps it to zero, and the joints integrate it on the cell's clock. Every call is
recorded (:attr:`StandInArm.calls`), which is what the safety tests read: no command outside the limits may
ever appear there. URSim (Universal Robots' simulator) is the next step up, then a real arm (docs/real.md).
"""

from __future__ import annotations

import datetime
import threading
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from dom_tasks.real.clock import Clock, WallClock
from dom_tasks.real.kinematics import CLAMP_TCP_OFFSET, flange_pose

CB_STEP_TIME = 0.008
"""s: the RTDE period of a CB-series controller (125 Hz)."""
E_SERIES_STEP_TIME = 0.002
"""s: the RTDE period of an e-Series controller (500 Hz)."""


class StandInCall(NamedTuple):
    """One call the stand-in received: controller time ``t`` s, the method's ``name`` and its arguments."""

    t: float
    name: str
    args: tuple


@dataclass
class StandInArm:
    """The simulated controller of one arm: joints ``q (6,)`` rad and velocities ``qd (6,)`` rad/s, integrated on
    ``clock`` with ``step_time`` s steps (:data:`CB_STEP_TIME` or :data:`E_SERIES_STEP_TIME`).

    ``calls`` records every control call; ``stalled`` (set by a test) makes the controller's clock stop
    (``getTimestamp`` freezes, the joints stop integrating): a controller that stopped answering.
    """

    q: np.ndarray
    clock: Clock = field(default_factory=WallClock)
    step_time: float = CB_STEP_TIME
    tcp_offset: tuple[float, ...] = CLAMP_TCP_OFFSET
    qd: np.ndarray = field(default_factory=lambda: np.zeros(6))
    target_qd: np.ndarray = field(default_factory=lambda: np.zeros(6))
    acceleration: float = 0.5
    stalled: bool = False
    calls: list[StandInCall] = field(default_factory=list)

    def __post_init__(self):
        self.q = np.asarray(self.q, dtype=np.float64).copy()
        self._last = self.clock.now()
        self._controller_t = 0.0
        self._lock = threading.Lock()

    def advance(self) -> None:
        """Integrate the joints up to the clock's time (velocity ramped to ``target_qd`` at ``acceleration``)."""
        with self._lock:
            now = self.clock.now()
            dt = now - self._last
            if dt <= 0:
                return
            self._last = now
            if self.stalled:
                return
            self._controller_t += dt
            change = np.clip(self.target_qd - self.qd, -self.acceleration * dt, self.acceleration * dt)
            new_qd = self.qd + change
            self.q = self.q + 0.5 * (self.qd + new_qd) * dt
            self.qd = new_qd

    def record(self, name: str, *args: Any) -> None:
        self.calls.append(StandInCall(self.clock.now(), name, args))

    def controller_time(self) -> float:
        """s since the stand-in started (frozen while stalled)."""
        return self._controller_t

    def sent_speeds(self) -> np.ndarray:
        """``(K, 6)`` rad/s: the ``qd`` of every ``speedJ`` received, in order."""
        return np.array([call.args[0] for call in self.calls if call.name == "speedJ"]).reshape(-1, 6)


class StandInCell:
    """The stand-in's arms by host name, and ur_rtde's two interface classes bound to them.

    ``StandInCell({"192.168.1.10": arm_a, ...}).interfaces()`` gives what :class:`~dom_tasks.real.arms.DualArm`
    takes instead of ``rtde_control.RTDEControlInterface`` and ``rtde_receive.RTDEReceiveInterface``.
    """

    def __init__(self, arms: dict[str, StandInArm]):
        self.arms = dict(arms)

    def arm(self, hostname: str) -> StandInArm:
        if hostname not in self.arms:
            raise RuntimeError(f"stand-in: no controller at {hostname!r} (the cell has {sorted(self.arms)})")
        return self.arms[hostname]

    def interfaces(self) -> RtdeInterfaces:
        cell = self

        class RTDEControlInterface(StandInControl):
            def __init__(self, hostname: str, frequency: float = -1.0, flags: int = 1, ur_cap_port: int = 50002,
                         rt_priority: int = 0):
                super().__init__(cell.arm(hostname), frequency)

        class RTDEReceiveInterface(StandInReceive):
            def __init__(self, hostname: str, frequency: float = -1.0, variables: list[str] | None = None,
                         verbose: bool = False, use_upper_range_registers: bool = False, rt_priority: int = 0):
                super().__init__(cell.arm(hostname))

        return RtdeInterfaces(RTDEControlInterface, RTDEReceiveInterface)


class RtdeInterfaces(NamedTuple):
    """ur_rtde's two interface classes (or the stand-in's): ``control(hostname, frequency)``,
    ``receive(hostname, frequency)``."""

    control: Any
    receive: Any


class StandInControl:
    """``rtde_control.RTDEControlInterface``'s methods that the bridge uses, on a :class:`StandInArm`."""

    def __init__(self, arm: StandInArm, frequency: float = -1.0):
        self._arm = arm
        self._period = arm.step_time if frequency <= 0 else 1.0 / frequency
        self._connected = True
        self._watchdog: float | None = None

    def speedJ(self, qd: list[float], acceleration: float = 0.5, time: float = 0.0) -> bool:  # noqa: N802
        arm = self._arm
        arm.advance()
        arm.record("speedJ", tuple(float(v) for v in qd), float(acceleration), float(time))
        arm.target_qd, arm.acceleration = np.asarray(qd, dtype=np.float64), float(acceleration)
        return True

    def speedStop(self, a: float = 10.0) -> bool:  # noqa: N802
        arm = self._arm
        arm.advance()
        arm.record("speedStop", float(a))
        arm.target_qd, arm.acceleration = np.zeros(6), float(a)
        return True

    def initPeriod(self) -> datetime.timedelta:  # noqa: N802
        return datetime.timedelta(seconds=self._arm.clock.now())

    def waitPeriod(self, t_cycle_start: datetime.timedelta) -> None:  # noqa: N802
        self._arm.clock.sleep_until(t_cycle_start.total_seconds() + self._period)

    def getStepTime(self) -> float:  # noqa: N802
        return self._arm.step_time

    def setWatchdog(self, min_frequency: float = 10.0) -> bool:  # noqa: N802
        self._arm.record("setWatchdog", float(min_frequency))
        self._watchdog = float(min_frequency)
        return True

    def kickWatchdog(self) -> bool:  # noqa: N802
        return True

    def isConnected(self) -> bool:  # noqa: N802
        return self._connected

    def isProgramRunning(self) -> bool:  # noqa: N802
        return self._connected

    def stopScript(self) -> None:  # noqa: N802
        self._arm.record("stopScript")

    def disconnect(self) -> None:
        self._connected = False


class StandInReceive:
    """``rtde_receive.RTDEReceiveInterface``'s methods that the bridge uses, on a :class:`StandInArm`."""

    def __init__(self, arm: StandInArm):
        self._arm = arm
        self._connected = True

    def getActualQ(self) -> list[float]:  # noqa: N802
        self._arm.advance()
        return self._arm.q.tolist()

    def getActualQd(self) -> list[float]:  # noqa: N802
        self._arm.advance()
        return self._arm.qd.tolist()

    def getActualTCPPose(self) -> list[float]:  # noqa: N802
        """(x, y, z, rx, ry, rz): the TCP position, m, and its rotation vector, rad, in the base frame."""
        from scipy.spatial.transform import Rotation

        self._arm.advance()
        pose = flange_pose(self._arm.q)
        position = pose[:3, 3] + pose[:3, :3] @ np.asarray(self._arm.tcp_offset)
        return [*position.tolist(), *Rotation.from_matrix(pose[:3, :3]).as_rotvec().tolist()]

    def getTimestamp(self) -> float:  # noqa: N802
        self._arm.advance()
        return self._arm.controller_time()

    def isProtectiveStopped(self) -> bool:  # noqa: N802
        return False

    def isEmergencyStopped(self) -> bool:  # noqa: N802
        return False

    def isConnected(self) -> bool:  # noqa: N802
        return self._connected

    def disconnect(self) -> None:
        self._connected = False
