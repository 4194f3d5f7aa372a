"""What a controller reports about its last step, for the runner's log: :class:`ControllerDiagnostics`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dom_tasks.common.checks import is_integer, require


@dataclass(frozen=True)
class ControllerDiagnostics:
    """What :meth:`~control_plugins.common.controller.Controller.diagnostics` reports about the last ``act``.

    The runner logs it every step (:func:`dom_experiments.loop.trial.run_trial`: the columns ``bound`` and
    ``violations``, and ``notices``). The defaults say "nothing to report": no bound, no violation, no notice.

    Attributes:
        bound: the prescribed bound ``phi(t)`` per feature coordinate ``(3n,)``, m, at the step: the controller
            keeps ``|e_i| < bound_i`` (PPC's ``phi_b``; its bounds are symmetric); None for a controller
            without bounds (logged as NaN). Finite and > 0; stored as a read-only float64 copy.
        bound_violations: how many feature coordinates were on or beyond their bound at the step
            (``|e_i| >= bound_i``): an int in ``[0, 3n]``, 0 without a bound.
        notice: a message about the step for the trial's log (e.g. PPC widening the bounds of a stage that
            starts outside them, on that stage's first step), or None; never empty.
    """

    bound: np.ndarray | None = None
    bound_violations: int = 0
    notice: str | None = None

    def __post_init__(self) -> None:
        if self.bound is not None:
            bound = np.array(self.bound, dtype=np.float64)
            if bound.ndim != 1 or bound.shape[0] == 0 or not (np.isfinite(bound) & (bound > 0)).all():
                raise ValueError(f"bound must be a finite (3n,) array of metres > 0, got {self.bound!r}")
            bound.setflags(write=False)
            object.__setattr__(self, "bound", bound)
        count = self.bound_violations
        most = 0 if self.bound is None else self.bound.shape[0]
        require("bound_violations", count, is_integer(count) and 0 <= count <= most,
                f"an int in [0, {most}] (the bound's coordinates)")
        object.__setattr__(self, "bound_violations", int(count))
        require("notice", self.notice, self.notice is None or (isinstance(self.notice, str) and self.notice != ""),
                "a non-empty str or None")
