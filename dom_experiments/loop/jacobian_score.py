"""How near a controller's Jacobian estimate is to the exact one: what a trial logs every few steps.

The exact Jacobian is the FEM's ``d p / d q`` of the features' material at the step
(``SpongeTaskEnv.feature_jacobian``); the estimate is the controller's
(:meth:`~control_plugins.common.controller.Controller.jacobian_estimate`: PPC's and ``pinv_p``'s RBFNN, GMLC's
window-adapted one). Three numbers, each with a reading a roboticist can act on:

* ``relative_error``: ``|J_hat - J|_F / |J|_F`` (0: exact; 1: as far off as the Jacobian is large);
* ``principal_angle_deg``: the largest principal angle of the exact column space from the estimate's, degrees:
  over the feature motions the arms can make, the largest angle to the motions the estimate thinks they can (90:
  one missed entirely; ``arcsin |(I - P_hat) U|_2``, ``U`` an orthonormal basis of ``J``'s columns, ``P_hat`` the
  projection onto ``J_hat``'s);
* ``sign_agreement``: the fraction of rows (feature components) whose estimated row points within 90 degrees of
  the exact one (``J_hat_i . J_i > 0``): where it is below 1, a command moves those components the wrong way.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import orth


class JacobianScore(NamedTuple):
    """An estimate against the exact Jacobian (see the module docstring)."""

    relative_error: float
    principal_angle_deg: float
    sign_agreement: float


def score_jacobian(estimate: np.ndarray, exact: np.ndarray) -> JacobianScore:
    """Score ``estimate`` against ``exact``, both ``(3n, 12)`` m/rad; ValueError if their shapes differ or the
    exact one is zero."""
    estimate, exact = np.asarray(estimate, dtype=np.float64), np.asarray(exact, dtype=np.float64)
    if estimate.shape != exact.shape or estimate.ndim != 2:
        raise ValueError(f"the estimate {estimate.shape} and the exact Jacobian {exact.shape} must be the same "
                         "(3n, 12) matrix")
    size = np.linalg.norm(exact)
    if size == 0:
        raise ValueError("the exact Jacobian is zero: nothing to score against")
    motions = orth(exact)
    spanned = orth(estimate) if np.linalg.norm(estimate) > 0 else np.zeros((len(exact), 0))
    missed = motions - spanned @ (spanned.T @ motions)
    angle = np.arcsin(min(1.0, float(np.linalg.norm(missed, 2))))
    rows = np.einsum("ij,ij->i", estimate, exact) > 0
    return JacobianScore(float(np.linalg.norm(estimate - exact) / size), float(np.degrees(angle)), float(rows.mean()))
