"""Every command and reading of the arms, with timestamps: what a run on hardware leaves to look back at.

:class:`BridgeLog` is appended to by the streaming thread (each RTDE cycle: what the controller asked, what was
sent after the limits, what was measured) and by the bridge (events: start checks, stops and why); :meth:`save`
writes it as one ``.npz`` (atomically).
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np

from dom_tasks.common.atomic_files import write_atomically


class BridgeLog:
    """Rows of three tables, each with host time ``t`` s (the bridge's clock).

    - ``commands``: per arm and RTDE cycle, ``asked (6,)`` rad/s (the held 10 Hz command), ``sent (6,)`` rad/s
      (after :func:`~dom_tasks.real.limits.limit_command`), ``clipped``, ``range_stopped``, ``box_stopped``;
    - ``readings``: per arm and cycle, the measured ``q (6,)`` rad and the controller's timestamp, s;
    - ``events``: what happened (``"start check passed: ..."``, ``"speedStop: watchdog ..."``), as text.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self.commands: list[tuple] = []
        self.readings: list[tuple] = []
        self.events: list[tuple[float, str]] = []

    def command(self, t: float, arm: int, asked: np.ndarray, sent: np.ndarray, clipped: int, range_stopped: int,
                box_stopped: bool) -> None:
        with self._lock:
            self.commands.append((t, arm, np.asarray(asked, float), np.asarray(sent, float), clipped, range_stopped,
                                  box_stopped))

    def reading(self, t: float, arm: int, q: np.ndarray, controller_t: float) -> None:
        with self._lock:
            self.readings.append((t, arm, np.asarray(q, float), float(controller_t)))

    def event(self, t: float, text: str) -> None:
        with self._lock:
            self.events.append((t, text))

    def arrays(self) -> dict[str, np.ndarray]:
        """The tables as arrays: ``command_t (C,)``, ``command_arm (C,)``, ``command_asked (C, 6)``,
        ``command_sent (C, 6)``, ``command_clipped``, ``command_range_stopped``, ``command_box_stopped (C,)``;
        ``reading_t``, ``reading_arm (R,)``, ``reading_q (R, 6)``, ``reading_controller_t (R,)``; ``event_t (E,)``,
        ``event_text (E,)``."""
        with self._lock:
            commands, readings, events = list(self.commands), list(self.readings), list(self.events)

        def column(rows, index, shape=(), dtype=float):
            return np.array([row[index] for row in rows], dtype=dtype).reshape(len(rows), *shape)

        return {"command_t": column(commands, 0), "command_arm": column(commands, 1, dtype=np.int64),
                "command_asked": column(commands, 2, (6,)), "command_sent": column(commands, 3, (6,)),
                "command_clipped": column(commands, 4, dtype=np.int64),
                "command_range_stopped": column(commands, 5, dtype=np.int64),
                "command_box_stopped": column(commands, 6, dtype=bool),
                "reading_t": column(readings, 0), "reading_arm": column(readings, 1, dtype=np.int64),
                "reading_q": column(readings, 2, (6,)), "reading_controller_t": column(readings, 3),
                "event_t": column(events, 0), "event_text": np.array([e[1] for e in events], dtype=str)}

    def save(self, path: str | Path) -> Path:
        """Write :meth:`arrays` to ``path`` (``.npz``), atomically; returns the path."""
        arrays = self.arrays()
        return write_atomically(path, lambda file: np.savez(file, **arrays))
