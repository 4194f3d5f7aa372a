"""Two UR3s through ur_rtde: one ``RTDEControlInterface`` / ``RTDEReceiveInterface`` pair per arm, a start check
that refuses to move arms that are not where the trial expects them, and the command stream.

:class:`DualArm` connects (addresses from :class:`ArmsOptions`), checks (:meth:`DualArm.check_start`), then streams
(:class:`~dom_tasks.real.streamer.SpeedStreamer`) either in its own thread (hardware, URSim) or in lock-step with a
virtual clock (:meth:`DualArm.run_period`, the dry run). The interfaces are ur_rtde's
(:func:`rtde_interfaces`) or the stand-in's (:meth:`dom_tasks.real.standin.StandInCell.interfaces`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from dom_tasks.common.checks import is_positive, require
from dom_tasks.real.bridge_log import BridgeLog
from dom_tasks.real.clock import Clock, WallClock
from dom_tasks.real.extra import import_real
from dom_tasks.real.limits import ArmLimits
from dom_tasks.real.standin import RtdeInterfaces
from dom_tasks.real.streamer import SpeedStreamer, StreamOptions


class StartRefused(RuntimeError):
    """The arms were not started: the message names the check that failed and by how much."""


@dataclass(frozen=True)
class ArmsOptions:
    """The two arms; each invalid value raises a ValueError naming it.

    Attributes:
        hosts: the two controllers' addresses (left arm first).
        limits: each arm's command limits (:class:`~dom_tasks.real.limits.ArmLimits`), the same for both.
        stream: :class:`~dom_tasks.real.streamer.StreamOptions`.
        start_tolerance: rad, the largest gap of any measured joint to the expected start (> 0).
        clock_check_s: s, how long the controllers' clocks are watched before starting (> 0).
        clock_tolerance: the largest relative gap between a controller's clock rate and the host's, and between
            the two controllers' (> 0).
    """

    hosts: tuple[str, ...] = ("192.168.1.101", "192.168.1.102")
    limits: ArmLimits = field(default_factory=ArmLimits)
    stream: StreamOptions = field(default_factory=StreamOptions)
    start_tolerance: float = 0.02
    clock_check_s: float = 0.2
    clock_tolerance: float = 0.05

    def __post_init__(self):
        require("hosts", self.hosts, len(self.hosts) == 2 and len(set(self.hosts)) == 2
                and all(isinstance(h, str) and h for h in self.hosts), "two different host names", "ArmsOptions")
        for name in ("start_tolerance", "clock_check_s", "clock_tolerance"):
            require(name, getattr(self, name), is_positive(getattr(self, name)), "a positive finite number",
                    "ArmsOptions")


class StartCheck(NamedTuple):
    """What :meth:`DualArm.check_start` measured.

    Attributes:
        joint_gap: rad, the largest gap of a measured joint to the expected start.
        step_times: s, each controller's RTDE period (``getStepTime``).
        clock_rates: each controller's clock rate against the host's (1 when they agree).
    """

    joint_gap: float
    step_times: tuple[float, float]
    clock_rates: tuple[float, float]


def rtde_interfaces() -> RtdeInterfaces:
    """ur_rtde's ``RTDEControlInterface`` and ``RTDEReceiveInterface`` (the extra:
    :class:`~dom_tasks.real.extra.MissingRealExtra` naming it when missing)."""
    return RtdeInterfaces(import_real("rtde_control").RTDEControlInterface,
                          import_real("rtde_receive").RTDEReceiveInterface)


class DualArm:
    """Two arms, connected: ``q()`` reads them, the stream commands them.

    Args:
        interfaces: ur_rtde's (:func:`rtde_interfaces`) or a stand-in's.
        options: :class:`ArmsOptions`.
        clock: the bridge's clock (a virtual one only with the stand-in).
        log: where commands, readings and events go.
    """

    def __init__(self, interfaces: RtdeInterfaces, options: ArmsOptions = ArmsOptions(), clock: Clock | None = None,
                 log: BridgeLog | None = None):
        self.options = options
        self.clock = WallClock() if clock is None else clock
        self.log = BridgeLog() if log is None else log
        self.controls = [interfaces.control(host) for host in options.hosts]
        self.receives = [interfaces.receive(host) for host in options.hosts]
        self.stream: SpeedStreamer | None = None

    def q(self) -> np.ndarray:
        """``(12,)`` rad: the measured joints, left arm first (logged)."""
        now = self.clock.now()
        readings = []
        for arm, receive in enumerate(self.receives):
            q = np.asarray(receive.getActualQ(), dtype=np.float64)
            self.log.reading(now, arm, q, receive.getTimestamp())
            readings.append(q)
        return np.concatenate(readings)

    def check_start(self, expected_q: np.ndarray) -> StartCheck:
        """Refuse (:class:`StartRefused`) unless the two controllers have the same RTDE period, their clocks run
        at the host's rate (and so at each other's) within ``clock_tolerance`` over ``clock_check_s``, and every
        measured joint is within ``start_tolerance`` of ``expected_q (12,)`` rad. Logged either way."""
        expected_q = np.asarray(expected_q, dtype=np.float64)
        require("expected_q", expected_q.shape, expected_q.shape == (12,), "(12,) rad")
        steps = tuple(float(c.getStepTime()) for c in self.controls)
        if not np.isclose(steps[0], steps[1], rtol=1e-6):
            self._refuse(f"the two controllers' RTDE rates disagree: {1 / steps[0]:.0f} Hz and {1 / steps[1]:.0f} Hz "
                         "(both arms must be CB-series, 125 Hz, or both e-Series, 500 Hz)")
        host0, stamps0 = self.clock.now(), [r.getTimestamp() for r in self.receives]
        self.clock.sleep_until(host0 + self.options.clock_check_s)
        host1, stamps1 = self.clock.now(), [r.getTimestamp() for r in self.receives]
        rates = tuple((b - a) / (host1 - host0) for a, b in zip(stamps0, stamps1, strict=True))
        tolerance = self.options.clock_tolerance
        if any(abs(rate - 1) > tolerance for rate in rates) or abs(rates[0] - rates[1]) > tolerance:
            self._refuse(f"the controllers' clocks disagree with the host's or each other's over "
                         f"{host1 - host0:.2f} s: rates {rates[0]:.3f} and {rates[1]:.3f} (allowed 1 +- {tolerance}; "
                         "0 is a controller that stopped answering)")
        gap = np.abs(self.q() - expected_q)
        if gap.max() > self.options.start_tolerance:
            joint = int(gap.argmax())
            self._refuse(f"the arms are off the expected start: {('left', 'right')[joint // 6]} arm joint "
                         f"{joint % 6} is {gap[joint]:.4f} rad away (allowed {self.options.start_tolerance} rad); "
                         "move them to the start (teach pendant) and start again")
        check = StartCheck(float(gap.max()), steps, rates)
        self.log.event(self.clock.now(), f"start check passed: {check}")
        return check

    def _refuse(self, reason: str) -> None:
        self.log.event(self.clock.now(), f"start refused: {reason}")
        raise StartRefused(reason)

    def open_stream(self, threaded: bool) -> SpeedStreamer:
        """The command stream (a new one: the last one is closed first); started in its own thread when
        ``threaded``, else driven by :meth:`run_period`."""
        if self.stream is not None:
            self.stream.close("a new stream")
        self.stream = SpeedStreamer(self.controls, self.receives, [self.options.limits] * 2, self.options.stream,
                                    self.log, self.clock)
        if threaded:
            self.stream.start()
        return self.stream

    def run_period(self) -> int:
        """Lock-step: one control period of RTDE cycles in this thread; returns the cycles run."""
        if self.stream is None:
            raise RuntimeError("open_stream() first")
        return self.stream.run_for(self.options.stream.control_period_s)

    def stop(self, reason: str) -> None:
        """``speedStop`` both arms now (the stream's, or directly when none is open)."""
        if self.stream is not None:
            self.stream.close(reason)
            return
        for control in self.controls:
            control.speedStop(self.options.stream.stop_deceleration)
        self.log.event(self.clock.now(), f"speedStop: {reason}")

    def close(self) -> None:
        """Stop the arms, end the scripts and disconnect."""
        self.stop("closing")
        for control, receive in zip(self.controls, self.receives, strict=True):
            control.stopScript()
            control.disconnect()
            receive.disconnect()
