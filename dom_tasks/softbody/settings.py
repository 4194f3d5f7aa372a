"""Settings of the quasi-static Newton solver :class:`~dom_tasks.softbody.solver.QuasiStaticSolver`."""

from __future__ import annotations

from dataclasses import dataclass

from dom_tasks.common.checks import is_integer, is_positive, is_real, require


@dataclass(frozen=True)
class SolverSettings:
    """Newton solver settings.

    Attributes:
        residual_tol: stop when |free-node force residual| / (|elastic forces| + |gravity forces|) is below
            this (per env, 2-norms over nodes).
        max_iterations: Newton iterations per sub-step before the solve is reported failed.
        linear_solver: "auto" (``warp_cg`` on CUDA, the fastest measured on the CPU that is installed:
            ``cholmod_reused``, else ``scipy_reused_lu``), "warp_cg", "scipy_cg", "scipy_direct",
            "scipy_reused_lu" or "cholmod_reused" (see :mod:`dom_tasks.softbody.linear_solvers`).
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
        max_substeps: bound of the retries. A solve whose envs do not all converge is tried again, for those
            envs, from the state before it with twice the sub-steps (capped at this), until they converge,
            the count reached this bound, or the time budget ran out. The first try uses the sub-steps the
            limits above ask for, even more than this; so a solve that converges the first time is the same
            as without retries.
        time_budget: wall seconds a solve may take (all tries together), checked before every Newton step:
            once it is spent, the try ends, its envs count as not converged ("time budget of ... s
            exceeded") and no retry follows; so a solve ends within about one Newton step of the budget.
            Time is measured, so a solve that comes near the budget may converge on one machine and not on
            another. The default is far above a control step's solve (tens of ms on the CPU) and above the
            slowest single-env solves that converge today (about 1.6 s for an env's jump to a stage target
            at reset, 2-3 s for a grasp turned 180 degrees in one solve); it ends a failing solve at 5 s
            where one try could take 3-10 s. Batches of envs on the CPU cost more per solve (about 2.4 s for
            2 envs of the square-hole sponge with the table): raise it for them, or pass None (no budget).
        signed_rotations: how a target quaternion's sign is read. False (SAPIEN's convention, q and -q are
            one orientation): each solve turns each grasp the short way, at most 180 degrees, whatever the
            sign, so that a target meant as a turn of 270 degrees ends as a turn of -90 and one of 360 as
            none (a pose cannot say more). True: the sign is part of the command, the turn from the current
            quaternion q0 to the target q1 being 2 arccos(q0 . q1) in [0, 360] degrees, and a solve that
            would turn a grasp by more than 180 degrees is refused (ValueError naming the grasp, the angle
            and the limit); the caller then sends the turn as several solves of at most 180 degrees. Needs
            callers whose quaternions keep their sign from pose to pose (see
            :func:`~dom_tasks.softbody.poses.align_quaternions`): the sponge envs' do not yet (their stage
            targets come from pinocchio, their TCP poses from PhysX, with opposite signs for the same
            orientation near q = (0, +-1, 0, 0)), which is why it is off by default.
        fail_after, fail_count: fault injection for tests of the layers above, off (None) by default: the
            solver's solves number ``fail_after + 1`` to ``fail_after + fail_count`` (counted from 1 over the
            solver's life, see :attr:`QuasiStaticSolver.solve_count
            <dom_tasks.softbody.solver.QuasiStaticSolver.solve_count>`; ``fail_count`` None: every solve
            from there) fail at once: they check their input, change nothing (state, warm start,
            factorisation) and report every env not converged with a message that starts with "injected
            failure". :meth:`QuasiStaticSolver.inject_failure
            <dom_tasks.softbody.solver.QuasiStaticSolver.inject_failure>` sets them relative to now.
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
    max_substeps: int = 64
    time_budget: float | None = 5.0
    signed_rotations: bool = False
    fail_after: int | None = None
    fail_count: int | None = 1

    def __post_init__(self):
        for name in ("residual_tol", "refresh_contraction"):
            value = getattr(self, name)
            require(name, value, is_real(value) and 0 < value < 1, "in (0, 1)")
        for name in ("max_iterations", "max_linear_iterations", "max_substeps"):
            value = getattr(self, name)
            require(name, value, is_integer(value) and value >= 1, "an integer of at least 1")
        if not 0 < self.linear_rtol_min <= self.linear_rtol_max < 1 or not 0 < self.predictor_rtol < 1:
            raise ValueError("need 0 < linear_rtol_min <= linear_rtol_max < 1 and 0 < predictor_rtol < 1")
        for name in ("max_substep_motion", "max_substep_rotation"):
            value = getattr(self, name)
            require(name, value, is_real(value) and value > 0, "positive")
        require("min_volume_ratio", self.min_volume_ratio, is_real(self.min_volume_ratio)
                and 0 <= self.min_volume_ratio < 1, "in [0, 1)")
        stiffness = self.contact_stiffness
        require("contact_stiffness", stiffness, stiffness is None or (is_real(stiffness) and stiffness > 0), "positive")
        require("time_budget", self.time_budget, self.time_budget is None or is_positive(self.time_budget),
                "None or a positive finite number of seconds")
        require("fail_after", self.fail_after, self.fail_after is None
                or (is_integer(self.fail_after) and self.fail_after >= 0), "None or an integer >= 0")
        require("fail_count", self.fail_count, self.fail_count is None
                or (is_integer(self.fail_count) and self.fail_count >= 1), "None or an integer >= 1")

    def injects_failure(self, solve_number: int) -> bool:
        """Whether the fault injection makes solve number ``solve_number`` (from 1) fail."""
        if self.fail_after is None or solve_number <= self.fail_after:
            return False
        return self.fail_count is None or solve_number <= self.fail_after + self.fail_count
