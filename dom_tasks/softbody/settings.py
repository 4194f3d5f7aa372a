"""Settings of the quasi-static Newton solver :class:`~dom_tasks.softbody.solver.QuasiStaticSolver`."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SolverSettings:
    """Newton solver settings.

    Attributes:
        residual_tol: stop when |free-node force residual| / (|elastic forces| + |gravity forces|) is below
            this (per env, 2-norms over nodes).
        max_iterations: Newton iterations per sub-step before the solve is reported failed.
        linear_solver: "auto" (``warp_cg`` on CUDA, the fastest measured on the CPU: ``scipy_reused_lu``),
            "warp_cg", "scipy_cg", "scipy_direct" or "scipy_reused_lu" (see
            :mod:`dom_tasks.softbody.linear_solvers`).
        linear_rtol_min, linear_rtol_max: bounds of the CG relative tolerance; each Newton step asks for
            half the residual reduction still needed, clipped to these.
        predictor_rtol: CG relative tolerance of the Newton step that moves the grasps.
        max_linear_iterations: CG iteration cap per Newton step.
        refresh_contraction: with a linear solver that reuses a factorisation, the Hessian is assembled and
            factorised anew when a Newton step with the old one (grasps at rest) cut the residual by less
            than this factor, or its line search found no admissible step.
        max_substep_motion: sub-step the grasp motion so that no grasped node moves more than this
            fraction of the shortest mesh edge per sub-step.
        max_substep_rotation: ... and no grasp frame turns more than this (radians) per sub-step.
        min_volume_ratio: a line-search trial with any tet's V / V0 at or below this is rejected.
        max_line_search_halvings: backtracking halvings before a Newton step is given up.
        contact_stiffness: penalty stiffness per surface node, N/m; None: 20 E h (E Young's modulus,
            h the mean edge length). A property of the model: :class:`~dom_tasks.softbody.sim.SoftBodySim`
            passes it to :class:`~dom_tasks.softbody.model.SoftBodyModel`; the solver does not read it.
    """

    residual_tol: float = 1e-5
    max_iterations: int = 40
    linear_solver: str = "auto"
    linear_rtol_min: float = 1e-5
    linear_rtol_max: float = 1e-1
    predictor_rtol: float = 1e-5
    max_linear_iterations: int = 2000
    refresh_contraction: float = 0.5
    max_substep_motion: float = 0.5
    max_substep_rotation: float = 0.3
    min_volume_ratio: float = 1e-6
    max_line_search_halvings: int = 30
    contact_stiffness: float | None = None

    def __post_init__(self):
        if not 0 < self.residual_tol < 1:
            raise ValueError(f"residual_tol must lie in (0, 1), got {self.residual_tol}")
        if self.max_iterations < 1 or self.max_linear_iterations < 1:
            raise ValueError("iteration limits must be at least 1")
        if not 0 < self.linear_rtol_min <= self.linear_rtol_max < 1 or not 0 < self.predictor_rtol < 1:
            raise ValueError("need 0 < linear_rtol_min <= linear_rtol_max < 1 and 0 < predictor_rtol < 1")
        if not 0 < self.refresh_contraction < 1:
            raise ValueError(f"refresh_contraction must lie in (0, 1), got {self.refresh_contraction}")
        if self.max_substep_motion <= 0 or self.max_substep_rotation <= 0:
            raise ValueError("sub-step limits must be positive")
        if not 0 <= self.min_volume_ratio < 1:
            raise ValueError(f"min_volume_ratio must lie in [0, 1), got {self.min_volume_ratio}")
        if self.contact_stiffness is not None and not self.contact_stiffness > 0:
            raise ValueError(f"contact_stiffness must be positive, got {self.contact_stiffness}")
