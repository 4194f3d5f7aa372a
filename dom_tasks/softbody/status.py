"""The report of one :meth:`~dom_tasks.softbody.solver.QuasiStaticSolver.solve` call."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SolveStatus:
    """Outcome of a solve, per env where an array.

    Attributes:
        converged: (num_envs,) bool; an env that did not converge kept its previous state exactly (node
            positions and grasp poses).
        residual: (num_envs,) float64 final relative force residual (NaN only if the solve produced NaN).
        min_volume_ratio: (num_envs,) float64 smallest tet V / V0 of the state kept.
        iterations: Newton iterations, summed over sub-steps.
        linear_iterations: CG iterations, summed over Newton steps (0 for a direct solver).
        substeps: number of sub-steps the grasp motion was split into (in the last try; 0 for an injected
            failure).
        wall_time: seconds spent in the solve.
        message: empty when all converged, else why not (per try, when there were several; "time budget
            of ... s exceeded" when :attr:`SolverSettings.time_budget` ended it, "injected failure ..." for
            :attr:`SolverSettings.fail_after`).
        tries: how many times the solve was tried (the first try and the retries with more sub-steps of
            the envs that had failed; 0 for an injected failure).
        factorizations: env blocks of the Hessian assembled and factorised afresh (a linear solver that keeps a
            factorisation, refreshed when an env's convergence slows; 0 for the others).
    """

    converged: np.ndarray
    residual: np.ndarray
    min_volume_ratio: np.ndarray
    iterations: int
    linear_iterations: int
    substeps: int
    wall_time: float
    message: str = ""
    tries: int = 1
    factorizations: int = 0

    @property
    def all_converged(self) -> bool:
        return bool(np.all(self.converged))
