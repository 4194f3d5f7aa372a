"""FEM failures as the experiment layer sees them.

The env ends the episode on a solve that does not converge (its retries spent): the step is refused as a
whole, ``info["fem_converged"]`` is False and ``info["fem_message"]`` says why (docs/tasks.md). A trial cannot
go on from there, so the trial loop and the calibration raise :class:`FemFailure`; the runner records the
trial's outcome as ``"failed"`` (never a success), with ``fem_failures`` and the message in its metrics, and the
summaries count it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np


class FemFailure(RuntimeError):
    """A FEM solve failed: the episode is over.

    Attributes:
        message: the solver's message and where it happened (``"calibration motion 12: ..."``).
        log: the trial's per-step arrays up to the failure (:class:`~dom_experiments.loop.trial.TrialLog`), or
            None if it failed before the closed loop began (during calibration).
        time_s: time since the episode start of the failed step, s (None during calibration).
    """

    def __init__(self, message: str, log: dict[str, np.ndarray] | None = None, time_s: float | None = None):
        super().__init__(message)
        self.message, self.log, self.time_s = message, log, time_s


def fem_failure(info: Mapping[str, Any]) -> str | None:
    """The solver's message if the step that produced ``info`` failed its FEM solve, else None."""
    if bool(np.asarray(info["fem_converged"]).reshape(-1)[0]):
        return None
    message = info.get("fem_message", "")
    if not isinstance(message, str):
        message = str(np.asarray(message).reshape(-1)[0])
    return message or "the FEM solve did not converge"
