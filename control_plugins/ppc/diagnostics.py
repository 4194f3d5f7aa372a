"""What PPC reports about its last step: the runner's :class:`ControllerDiagnostics` and PPC's own state."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from control_plugins.common.diagnostics import ControllerDiagnostics


@dataclass(frozen=True, kw_only=True)
class PPCDiagnostics(ControllerDiagnostics):
    """:class:`ControllerDiagnostics` of a PPC step (``bound`` is ``phi_b(t)``, ``bound_violations`` counts the
    components with ``|xi| >= 1``, ``notice`` is set on the first step of a stage whose bounds were widened), and
    what PPC did in it (each ``(3n,)`` over the feature coordinates).

    Attributes:
        clipped: components whose ``|xi|`` exceeded ``1 - clip_eps`` and were clipped (>= ``bound_violations``).
        saturated: the command was scaled down to the joint speed limit.
        z: the transient variable of eq. 17 ``(3n,)``, 1/m, of the clipped error (what the command used).
        widened: components whose ``mu0`` was widened for this stage.
        adapting: eq. 21 learned at this step (it stops for the rest of a stage once an error is clipped).
        mu0: the stage's ``mu0`` ``(3n,)``, m (the configured one, or widened where the stage started outside).
    """

    clipped: int
    saturated: bool
    z: np.ndarray
    widened: int
    adapting: bool
    mu0: np.ndarray
