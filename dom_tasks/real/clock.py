"""The clocks the bridge runs on: the wall clock on hardware, a virtual one in lock-step dry runs and tests.

A clock has ``now() -> float`` (s, monotonic) and ``sleep_until(t)``. :class:`WallClock` sleeps;
:class:`VirtualClock` only moves its time forward, so a stand-in controller (:mod:`dom_tasks.real.standin`) and
the streaming loop (:mod:`dom_tasks.real.streamer`) run as many RTDE cycles as simulated time needs, as fast as
the machine allows.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol


class Clock(Protocol):
    """What the bridge needs of a clock."""

    def now(self) -> float:
        """s, monotonic."""

    def sleep_until(self, t: float) -> None:
        """Return at time ``t`` s (at once if it has passed)."""


class WallClock:
    """``time.monotonic`` and ``time.sleep``."""

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        delay = t - time.monotonic()
        if delay > 0:
            time.sleep(delay)


class VirtualClock:
    """Simulated time, s, from ``start``: ``sleep_until`` moves it forward (never back), at once."""

    def __init__(self, start: float = 0.0):
        self._now = float(start)
        self._lock = threading.Lock()

    def now(self) -> float:
        return self._now

    def sleep_until(self, t: float) -> None:
        with self._lock:
            self._now = max(self._now, float(t))
