"""The streaming thread: the 10 Hz command held and sent with ``speedJ`` at the controller's RTDE rate, behind
the limits and a watchdog.

A UR controller cancels a velocity command that is not refreshed, and users saw jitter when ``speedJ`` came
slower than ~250 Hz; dom's controllers command at 10 Hz. So :class:`SpeedStreamer` holds the latest command
(:meth:`SpeedStreamer.command`) and sends it to both arms every RTDE period (8 ms on a CB-series controller,
2 ms on an e-Series: ur_rtde's ``getStepTime()``), in ur_rtde's own loop pattern ``t = initPeriod(); speedJ(qd,
acceleration, dt); waitPeriod(t)``, each cycle through :func:`~dom_tasks.real.limits.limit_command` at that
cycle's measured joints. It calls ``speedStop`` on every arm, and refuses further commands
(:class:`StreamStopped`), when

- no command came within ``watchdog_periods`` control periods (the 10 Hz loop stalled);
- anything raised in a cycle (a reading, a limit, a send) or in :meth:`command` (a bad command);
- :meth:`stop` is called: the end of a trial, Ctrl-C (the env calls it on ``KeyboardInterrupt``), closing.

It also arms ur_rtde's own watchdog on the controller (``setWatchdog``, kicked every cycle), which stops the
robot's script if this process dies. Every cycle's commands and readings go to a
:class:`~dom_tasks.real.bridge_log.BridgeLog`.
"""

from __future__ import annotations

import threading
import traceback
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dom_tasks.common.checks import is_positive, require
from dom_tasks.real.bridge_log import BridgeLog
from dom_tasks.real.clock import Clock, WallClock
from dom_tasks.real.limits import ArmLimits, limit_command


class StreamStopped(RuntimeError):
    """The stream stopped the arms (``speedStop``) and takes no more commands; the message says why."""


@dataclass(frozen=True)
class StreamOptions:
    """How commands are streamed; each invalid value raises a ValueError naming it.

    Attributes:
        control_period_s: s, the period of dom's control loop (the paper's 10 Hz: 0.1).
        watchdog_periods: control periods without a command after which the arms are stopped (> 0; 2).
        stop_deceleration: rad/s^2, ``speedStop``'s deceleration (> 0).
        rtde_watchdog_hz: ur_rtde's controller-side watchdog frequency, Hz (``setWatchdog``; 0 leaves it off).
    """

    control_period_s: float = 0.1
    watchdog_periods: float = 2.0
    stop_deceleration: float = 1.0
    rtde_watchdog_hz: float = 10.0

    def __post_init__(self):
        for name in ("control_period_s", "watchdog_periods", "stop_deceleration"):
            require(name, getattr(self, name), is_positive(getattr(self, name)), "a positive finite number",
                    "StreamOptions")
        require("rtde_watchdog_hz", self.rtde_watchdog_hz, self.rtde_watchdog_hz >= 0, ">= 0 Hz", "StreamOptions")

    @property
    def watchdog_s(self) -> float:
        """s without a command before the watchdog stops the arms."""
        return self.watchdog_periods * self.control_period_s


class SpeedStreamer:
    """Streams one held ``(12,)`` rad/s command (left arm's six first) to two arms.

    Args:
        controls, receives: per arm, an ``RTDEControlInterface`` and an ``RTDEReceiveInterface`` (ur_rtde's or
            the stand-in's, :mod:`dom_tasks.real.standin`); arm 0's paces the loop (``initPeriod`` /
            ``waitPeriod``).
        limits: per arm, its :class:`~dom_tasks.real.limits.ArmLimits`.
        options: :class:`StreamOptions`.
        log: where every cycle's commands and readings go.
        clock: the bridge's clock (the wall clock, or a virtual one in lock-step: :meth:`run_for`).
    """

    def __init__(self, controls: Sequence, receives: Sequence, limits: Sequence[ArmLimits],
                 options: StreamOptions = StreamOptions(), log: BridgeLog | None = None, clock: Clock | None = None):
        if not len(controls) == len(receives) == len(limits) == 2:
            raise ValueError(f"two arms need two control, receive and limits each; got {len(controls)}, "
                             f"{len(receives)}, {len(limits)}")
        self.controls, self.receives, self.limits = list(controls), list(receives), list(limits)
        self.options = options
        self.log = BridgeLog() if log is None else log
        self.clock = WallClock() if clock is None else clock
        self.step_time = float(self.controls[0].getStepTime())
        self._lock = threading.Lock()
        self._held = np.zeros(12)
        self._commanded_at = self.clock.now()
        self._stop_reason: str | None = None
        self._thread: threading.Thread | None = None
        self.cycles = 0
        if options.rtde_watchdog_hz > 0:
            for control in self.controls:
                control.setWatchdog(options.rtde_watchdog_hz)

    @property
    def stop_reason(self) -> str | None:
        """Why the arms were stopped, None while streaming."""
        return self._stop_reason

    def command(self, qd: np.ndarray) -> None:
        """Hold ``qd (12,)`` rad/s until the next command (it is sent every cycle, through the limits).
        :class:`StreamStopped` once stopped; a non-finite or misshapen ``qd`` stops the arms and raises
        ValueError."""
        if self._stop_reason is not None:
            raise StreamStopped(f"the arms were stopped ({self._stop_reason}); no more commands")
        qd = np.asarray(qd, dtype=np.float64)
        if qd.shape != (12,) or not np.isfinite(qd).all():
            self.stop(f"a bad command: {qd.tolist()}")
            raise ValueError(f"a command must be finite (12,) rad/s (left arm first), got {qd.tolist()}")
        with self._lock:
            self._held, self._commanded_at = qd.copy(), self.clock.now()

    def cycle(self) -> bool:
        """One RTDE cycle: the watchdog, then per arm a reading, the limits and ``speedJ``; returns whether it
        sent (False once stopped). Any exception stops the arms (and is recorded, not raised)."""
        if self._stop_reason is not None:
            return False
        now = self.clock.now()
        with self._lock:
            held, since = self._held.copy(), now - self._commanded_at
        if since > self.options.watchdog_s:
            self.stop(f"watchdog: no command for {since:.3f} s (more than {self.options.watchdog_periods:g} control "
                      f"periods of {self.options.control_period_s:g} s)")
            return False
        try:
            for arm, (control, receive, limits) in enumerate(zip(self.controls, self.receives, self.limits,
                                                                 strict=True)):
                q = np.asarray(receive.getActualQ(), dtype=np.float64)
                self.log.reading(now, arm, q, receive.getTimestamp())
                limited = limit_command(held[6 * arm: 6 * arm + 6], q, limits)
                if self._stop_reason is not None:  # stopped from another thread meanwhile: send nothing
                    return False
                control.speedJ(limited.qd.tolist(), limits.acceleration, self.step_time)
                if self.options.rtde_watchdog_hz > 0:
                    control.kickWatchdog()
                self.log.command(now, arm, held[6 * arm: 6 * arm + 6], limited.qd, limited.clipped,
                                 limited.range_stopped, limited.box_stopped)
        except Exception as err:  # any failure stops the arms
            self.stop(f"exception in the streaming cycle: {type(err).__name__}: {err}\n{traceback.format_exc()}")
            return False
        self.cycles += 1
        return True

    def run_for(self, seconds: float) -> int:
        """Run cycles in this thread for ``seconds`` of the clock (lock-step, for a virtual clock), in ur_rtde's
        pattern; returns the cycles run."""
        end, ran = self.clock.now() + seconds - 1e-9, 0
        while self.clock.now() < end and self._stop_reason is None:
            start = self.controls[0].initPeriod()
            ran += self.cycle()
            self.controls[0].waitPeriod(start)
        return ran

    def start(self) -> None:
        """Start the streaming thread (a daemon): cycles until stopped."""
        if self._thread is not None:
            raise RuntimeError("the stream is already started")
        with self._lock:
            self._commanded_at = self.clock.now()
        self._thread = threading.Thread(target=self._loop, name="dom-speedj-stream", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while self._stop_reason is None:
            start = self.controls[0].initPeriod()
            self.cycle()
            self.controls[0].waitPeriod(start)

    def stop(self, reason: str) -> None:
        """``speedStop`` on every arm (each tried, whatever the others do), once; later calls do nothing.
        Commands are refused from now on."""
        with self._lock:
            if self._stop_reason is not None:
                return
            self._stop_reason = reason
        for control in self.controls:
            try:
                control.speedStop(self.options.stop_deceleration)
            except Exception as err:  # the other arm is still stopped
                self.log.event(self.clock.now(), f"speedStop failed: {type(err).__name__}: {err}")
        self.log.event(self.clock.now(), f"speedStop: {reason}")

    def close(self, reason: str = "end of trial") -> None:
        """:meth:`stop` with ``reason`` and wait for the thread."""
        self.stop(reason)
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
