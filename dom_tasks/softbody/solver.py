"""The quasi-static solver: elastic equilibrium of a model's state with its grasps at the control's poses.

:class:`QuasiStaticSolver` minimises the total potential (see :mod:`dom_tasks.softbody.potential`) over the
free nodes with Newton's method, all envs at once; grasped nodes are kinematic and follow their frames
rigidly. Per-step work is Warp kernels plus one sparse linear solve per Newton step.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields, replace
from typing import NamedTuple

import numpy as np
import warp as wp

from dom_tasks.softbody import contact
from dom_tasks.softbody import elastic_kernels as ek
from dom_tasks.softbody import node_kernels as nk
from dom_tasks.softbody.control import SoftBodyControl
from dom_tasks.softbody.launcher import HostArray
from dom_tasks.softbody.line_search import line_search
from dom_tasks.softbody.linear_solvers import WarpCG, make_linear_solver, warm_up_warp_cg
from dom_tasks.softbody.model import SoftBodyModel
from dom_tasks.softbody.poses import check_turns, interpolate_poses, validate_poses
from dom_tasks.softbody.potential import EnergyAt, Potential
from dom_tasks.softbody.settings import SolverSettings
from dom_tasks.softbody.state import SoftBodyState
from dom_tasks.softbody.status import SolveStatus
from dom_tasks.softbody.substeps import count_substeps
from dom_tasks.softbody.warm_start import WarmStart

_STEP_DONE = 1e-9  # m: a grasped node this close to its target has arrived


class QuasiStaticSolver:
    """Newton solver of the quasi-static equilibrium of ``model``'s states.

    Between solves it keeps the linear solver's factorisation (when that solver reuses one, see
    :attr:`SolverSettings.refresh_contraction`) and a :class:`~dom_tasks.softbody.warm_start.WarmStart` from
    the last solve (:meth:`memory` / :meth:`restore_memory` save and restore both). Both assume that a solve
    starts from the state the last one left: after changing a state any other way (``set_positions``,
    ``assign``, ``reset``, another state), call :meth:`forget` (or :meth:`restore_memory`), so that what
    follows depends only on that state. Adding a grasp to the model makes the next solve forget by itself.

    Attributes:
        model, settings: as given. ``settings`` is read at every solve and may be replaced between solves
            (``dataclasses.replace``: another time budget, :meth:`inject_failure`), except its
            ``linear_solver`` and ``max_linear_iterations``, read once here.
        potential: the :class:`~dom_tasks.softbody.potential.Potential` it evaluates (its buffers hold the
            gradient of the last evaluation).
        buffers: the :class:`NewtonBuffers` work arrays.
        warm_start: what the last solve left for the next one's initial guess.
        solve_count: solves so far (those refused with a ValueError excepted), what
            :attr:`SolverSettings.fail_after <dom_tasks.softbody.settings.SolverSettings.fail_after>` counts.
    """

    def __init__(self, model: SoftBodyModel, settings: SolverSettings | None = None):
        self.model = model
        self.settings = settings or SolverSettings()
        self.potential = Potential(model)
        self.buffers = NewtonBuffers.zeros(model.num_envs * model.num_nodes, model.device)
        self.warm_start = WarmStart(model, self.potential.ops)
        self._max_step = HostArray(model.num_envs, wp.float64, model.device)
        self._poses: HostArray | None = None  # (num_envs * num_grasps, 7) sub-step targets, made per grasp count
        self._linear = make_linear_solver(self.settings.linear_solver, model.device,
                                          self.settings.max_linear_iterations, model.num_envs)
        self._factorized_at = wp.zeros_like(self.buffers.backup)  # where the kept factorisation's Hessian is from
        self.solve_count = 0
        self.forget()
        load_kernels(model.device, self._linear)  # now (seconds on a cold kernel cache), not in a timed solve

    @property
    def factorizations(self) -> int:
        """Env factorisations of the Hessian so far (0 with a linear solver that keeps none)."""
        return getattr(self._linear, "factorizations", 0)

    def forget(self) -> None:
        """Make the next solve factorise a fresh Hessian (if the linear solver keeps one) and start from the
        state as it is, without the warm start."""
        self._stale = np.ones(self.model.num_envs, dtype=bool)  # per env: the next step factorises afresh
        self._num_grasps = self.model.num_grasps  # the grasped nodes' rows of the factorisation
        self.warm_start.clear()

    def memory(self) -> dict[str, np.ndarray]:
        """What this solver carries from one solve to the next, as copies, each (num_envs, D): ``fresh`` 1.0
        where the next solve factorises a fresh Hessian for the env (each env has its own factorisation),
        ``factorized_at`` the positions (flat (N * 3,), m) whose Hessian the env's kept factorisation is of
        (zero where fresh), and the warm start (:meth:`WarmStart.memory
        <dom_tasks.softbody.warm_start.WarmStart.memory>`). With :meth:`restore_memory`, a solve after a
        restored state repeats the one that followed the state saved, bit for bit."""
        fresh = self._stale | (self._num_grasps != self.model.num_grasps)
        envs = self.model.num_envs
        factorized_at = np.where(fresh[:, None], 0.0, self._factorized_at.numpy().reshape(envs, -1))  # a copy
        return dict(fresh=fresh[:, None].astype(np.float64), factorized_at=factorized_at, **self.warm_start.memory())

    def restore_memory(self, memory: dict[str, np.ndarray]) -> None:
        """Carry ``memory`` (from :meth:`memory`, of a solver of the same model) into the next solve: the
        factorisation of the Hessian at ``factorized_at`` (assembled and factorised again here) and the warm
        start."""
        self.forget()
        self.warm_start.restore_memory(memory)
        kept = np.asarray(memory["fresh"]).reshape(-1) == 0.0
        if not kept.any() or not self._linear.reuses_factorization:
            return
        x = np.asarray(memory["factorized_at"], dtype=np.float64).reshape(-1, 3)
        self._factorized_at.assign(wp.array(x, dtype=wp.vec3d, device=self.model.device))
        self.buffers.step.zero_()
        self.potential.evaluate_hessian(self._factorized_at, self.buffers.step, kept)
        self._linear.factorize(self.model.pattern.matrix, kept)
        self._stale = ~kept

    def inject_failure(self, after: int = 0, count: int | None = 1) -> None:
        """Fault injection for tests of the layers above: the next ``after`` solves run as usual, then
        ``count`` solves (None: all) fail without changing anything (see :attr:`SolverSettings.fail_after
        <dom_tasks.softbody.settings.SolverSettings.fail_after>`, which this sets relative to
        :attr:`solve_count`)."""
        self.settings = replace(self.settings, fail_after=self.solve_count + after, fail_count=count)

    def solve(self, state: SoftBodyState, control: SoftBodyControl) -> SolveStatus:
        """Move the grasp frames of ``state`` to ``control.grasp_poses`` and solve for equilibrium, in place.

        Large motions are split into sub-steps (pose interpolation). Envs that do not converge are tried
        again from the state before the solve with twice the sub-steps, up to
        :attr:`SolverSettings.max_substeps`, within :attr:`SolverSettings.time_budget` (checked before every
        Newton step). Envs that still do not converge keep their previous positions and poses exactly (no
        partial update), so that the caller can refuse the step; the status says which, why, how many tries
        and sub-steps and how long. Never leaves NaN in the state. ValueError on bad targets (shape, NaN,
        a zero quaternion, with :attr:`SolverSettings.signed_rotations` a turn of more than 180 degrees).
        """
        start_time = time.perf_counter()
        model, settings, b = self.model, self.settings, self.buffers
        if state.model is not model:
            raise ValueError("the state belongs to another model than the solver's")
        target = validate_poses(control.grasp_poses, (model.num_envs, model.num_grasps))
        x, start = state.node_positions, state.grasp_poses
        if settings.signed_rotations:
            check_turns(start, target)
        self.solve_count += 1
        factorizations = self.factorizations
        if settings.injects_failure(self.solve_count):
            return self._injected_failure(state, start_time)
        if self._num_grasps != model.num_grasps:
            self.forget()
        deadline = math.inf if settings.time_budget is None else start_time + settings.time_budget
        before, after = model.grasps.node_positions(start), model.grasps.node_positions(target)  # (E, K, 3)
        substeps = count_substeps(model, settings, start, target, before, after)
        wp.copy(b.backup, x)
        motion = after - before
        guess = self.warm_start.apply(self.potential, x, motion, b.trial) if substeps == 1 else None
        tries = [self._try(x, start, target, substeps, np.ones(model.num_envs, dtype=bool), deadline, guess)]
        converged, residual = tries[0].converged, tries[0].residual
        while not converged.all() and not tries[-1].timed_out and substeps < settings.max_substeps:
            # again from the state before the solve, for the envs that failed, with twice the sub-steps
            substeps = min(2 * substeps, settings.max_substeps)
            retry = ~converged
            self.potential.ops.select_envs(b.backup, retry, x)
            self._stale |= retry  # not the matrix of where the failed try ended
            tries.append(self._try(x, np.where(converged[:, None, None], target, start), target, substeps, retry,
                                   deadline))
            converged = converged | tries[-1].converged
            residual = np.where(retry, tries[-1].residual, residual)
        if not converged.all():
            self.potential.ops.select_envs(b.backup, ~converged, x)
            self._stale |= ~converged
        state.grasp_poses = np.where(converged[:, None, None], target, start)
        if converged.all() and len(tries) == 1:
            min_ratio = tries[0].min_volume_ratio  # of x as it is: the Newton iterations end where they evaluated
        else:
            _, min_ratio = self.potential.energy(x)
        self.warm_start.remember(x, b.backup, np.where(converged[:, None, None], motion, 0.0), min_ratio)
        if converged.all():
            message = ""
        elif len(tries) == 1:
            message = tries[0].message
        else:
            message = "; ".join(f"try {i + 1} ({t.substeps} sub-steps): {t.message}" for i, t in enumerate(tries))
        return SolveStatus(converged=converged, residual=residual, min_volume_ratio=min_ratio.copy(),
                           iterations=sum(t.iterations for t in tries),
                           linear_iterations=sum(t.linear_iterations for t in tries), substeps=substeps,
                           wall_time=time.perf_counter() - start_time, message=message, tries=len(tries),
                           factorizations=self.factorizations - factorizations)

    def _try(self, x: wp.array, start: np.ndarray, target: np.ndarray, substeps: int, envs: np.ndarray,
             deadline: float, initial: EnergyAt | None = None) -> TryResult:
        """One try of a solve: the grasps of the ``envs`` (E,) bool moved from ``start`` to ``target`` (E, G, 7)
        in ``substeps`` sub-steps, Newton iterations on ``x`` (in place) after each; an env stops at the first
        sub-step it fails (its ``x`` is then left there: the caller restores it). ``initial``: the energy at
        ``x`` where known (the first sub-step's iterations then do not evaluate it again)."""
        model, settings = self.model, self.settings
        active = envs.copy()
        residual = np.zeros(model.num_envs)
        iterations = linear_iterations = 0
        messages, timed_out = [], False
        for s in range(1, substeps + 1):
            tol = settings.residual_tol if s == substeps else min(1e-2, 100 * settings.residual_tol)
            poses = self._substep_poses(interpolate_poses(start, target, s / substeps))
            result = self._newton(x, poses, tol, active, deadline, initial if s == 1 else None)
            residual = result.residual
            iterations += result.iterations
            linear_iterations += result.linear_iterations
            if result.message:
                messages.append(f"sub-step {s}/{substeps}: {result.message}")
            active &= result.converged
            timed_out = result.timed_out
            if not active.any():
                break
        return TryResult(active, residual, iterations, linear_iterations, substeps, "; ".join(messages), timed_out,
                         result.min_volume_ratio)

    def _injected_failure(self, state: SoftBodyState, start_time: float) -> SolveStatus:
        """The status of a solve that :attr:`SolverSettings.fail_after` makes fail: nothing changed."""
        model = self.model
        _, min_ratio = self.potential.energy(state.node_positions)
        message = (f"injected failure (SolverSettings.fail_after={self.settings.fail_after}, "
                   f"fail_count={self.settings.fail_count}): solve {self.solve_count} of this solver")
        return SolveStatus(converged=np.zeros(model.num_envs, dtype=bool), residual=np.full(model.num_envs, np.nan),
                           min_volume_ratio=min_ratio, iterations=0, linear_iterations=0, substeps=0,
                           wall_time=time.perf_counter() - start_time, message=message, tries=0)

    def _newton(self, x: wp.array, poses: wp.array, tol: float, active: np.ndarray, deadline: float,
                initial: EnergyAt | None = None) -> NewtonResult:
        """Newton iterations on ``x`` (in place) towards the equilibrium with the grasps at ``poses``
        (E * G, 7), for the ``active`` (E,) envs, until ``time.perf_counter()`` passes ``deadline`` (checked
        before every step: the envs not done then fail).

        With a linear solver that reuses its factorisation, steps are modified Newton steps with the old
        matrix (the converged state is the same: only the residual decides). Per env: the first such step in
        this call that cuts the env's residual by less than ``settings.refresh_contraction``, or whose line
        search fails, makes the next step assemble and factorise the env's current Hessian; after a second
        one, every step does (to the end of this call), as full Newton does. Each env's block is factorised on
        its own, so one env's slow convergence costs the others nothing."""
        model, settings, b, potential = self.model, self.settings, self.buffers, self.potential
        n, grasps, launch = model.num_nodes, model.grasps, potential.launch
        if initial is None:
            terms, min_ratio = potential.energy(x)
            energy = terms.total
        else:
            energy, min_ratio = initial
        failed, done = ~active, np.zeros(model.num_envs, dtype=bool)
        residual = np.full(model.num_envs, np.nan)
        linear_iterations = 0
        message, timed_out = "", False
        # per env: the last step's residual, whether that step reused a matrix, and the refreshes asked for
        previous, old_matrix_step = residual, np.zeros(model.num_envs, dtype=bool)
        full_newton = np.full(model.num_envs, not self._linear.reuses_factorization)
        slow_steps = np.zeros(model.num_envs, dtype=int)
        # A solver of each env's block on its own solves only the envs still iterating, and their gradients
        # alone are evaluated (the others' residuals kept): a batch costs the sum of its envs' iterations,
        # not its slowest env's count times the batch. (A solver of the whole system reads every row.)
        per_env = self._linear.reuses_factorization
        for iteration in range(settings.max_iterations + 1):
            b.step.zero_()
            max_step = self._max_step.write(0.0)
            if grasps.node.shape[0]:
                launch(nk.grasp_step_kernel, model.num_envs * grasps.node.shape[0],
                       [x, poses, grasps.node, grasps.owner, grasps.local_warp, n, model.num_grasps, b.step, max_step])
            moving = self._max_step.read() > _STEP_DONE
            settled = done  # converged at the last residual, and frozen since
            done = np.zeros(model.num_envs, dtype=bool)
            if not np.all(moving & ~failed) or iteration == settings.max_iterations:
                # (while all grasps still move, no residual is needed: their step comes first)
                evaluated = ~(settled | failed) if per_env else np.ones(model.num_envs, dtype=bool)
                potential.evaluate_gradient(x, envs=evaluated)
                residual = np.where(evaluated, potential.residuals(), residual)
                if np.any(~np.isfinite(residual) & ~failed):
                    message = "non-finite force residual"
                failed |= ~np.isfinite(residual)
                done = ~failed & ~moving & (residual <= tol)
                if np.all(done | failed):
                    break
                if iteration == settings.max_iterations:
                    message = f"not converged in {settings.max_iterations} Newton iterations"
                    break
                slow = old_matrix_step & (residual > settings.refresh_contraction * previous) & ~done & ~failed
                slow_steps += slow
                self._stale |= slow
                full_newton |= slow & (slow_steps > 1)
            if time.perf_counter() > deadline:
                message, timed_out = f"time budget of {settings.time_budget:g} s exceeded", True
                failed |= ~done
                break
            fresh = full_newton | self._stale
            if self._linear.reuses_factorization:  # (a fresh-matrix solver reads every env's block: all fresh)
                fresh &= ~done & ~failed
            if fresh.any():
                potential.evaluate_hessian(x, b.step, fresh)
                self._linear.factorize(model.pattern.matrix, fresh)
                self._stale &= ~fresh
                if self._linear.reuses_factorization:
                    potential.ops.select_envs(x, fresh, self._factorized_at)
            else:
                potential.lift.zero_()
            self._newton_rhs(self._step_gradient(x, moving & ~fresh & ~failed))
            if np.any(moving & ~failed):
                rtol = settings.predictor_rtol
            else:
                scale = max(float(np.max(residual[~failed & ~done])), 1e-30)
                rtol = float(np.clip(0.5 * tol / scale, settings.linear_rtol_min, settings.linear_rtol_max))
            b.dx.zero_()
            linear_iterations += self._linear.solve(model.pattern.matrix, b.rhs, b.dx, rtol, ~done & ~failed)
            step_ok, energy, min_ratio = line_search(potential, settings, x, b.dx, b.trial, energy, min_ratio,
                                                     moving, done | failed)
            stuck = ~step_ok & ~done & ~failed
            retry = stuck & ~fresh  # try again with the current Hessian
            slow_steps += retry
            self._stale |= retry
            full_newton |= retry & (slow_steps > 1)
            if np.any(stuck & fresh):
                message = "line search failed (no admissible step)"
                failed |= stuck & fresh
            previous, old_matrix_step = residual, ~fresh & ~moving
        return NewtonResult(done & ~failed, residual, iteration, linear_iterations, message, timed_out, min_ratio)

    def _step_gradient(self, x: wp.array, moved: np.ndarray) -> wp.array:
        """The gradient of a Newton step's right-hand side: the gradient at ``x``, except in the ``moved``
        (num_envs,) envs, which step with a reused factorisation whose matrix has no columns of the grasped
        nodes to give the lift -K d of their step d: there the gradient with the grasped nodes already moved
        by d (the same to first order in d; their lift is zero)."""
        b, potential = self.buffers, self.potential
        if not moved.any():
            return potential.gradient
        potential.ops.line_step(x, b.step, 1.0, b.trial)
        potential.evaluate_gradient(b.trial, gradient=b.moved_gradient, envs=moved)
        if not moved.all():
            potential.ops.select_envs(potential.gradient, ~moved, b.moved_gradient)
        return b.moved_gradient

    def _newton_rhs(self, gradient: wp.array) -> None:
        """``rhs``: ``lift - gradient`` on the free rows, the grasped nodes' ``step`` on theirs."""
        b, m = self.buffers, self.model
        self.potential.launch(nk.newton_rhs_kernel, b.rhs.shape[0],
                              [gradient, self.potential.lift, b.step, m.grasps.fixed, m.num_nodes, b.rhs])

    def _substep_poses(self, poses: np.ndarray) -> wp.array:
        """The (num_envs * num_grasps, 7) float64 Warp buffer of a sub-step's grasp ``poses`` (E, G, 7)."""
        shape = (poses.shape[0] * poses.shape[1], 7)
        if self._poses is None or self._poses.array.shape != shape:
            self._poses = HostArray(shape, wp.float64, self.model.device)
        return self._poses.write(poses.reshape(shape))


def load_kernels(device, linear_solver) -> None:
    """Compile (on a cold kernel cache: seconds) and load the solver's Warp modules for ``device``, and, for
    a :class:`~dom_tasks.softbody.linear_solvers.WarpCG` ``linear_solver``, the kernels of Warp's own that
    it needs, so that a solve's time budget does not pay for that. Once per process and device."""
    device = str(wp.get_device(device))
    if device not in _LOADED:
        for module in (nk, ek, contact):
            wp.load_module(module, device=device)
        _LOADED.add(device)
    if isinstance(linear_solver, WarpCG) and f"{device} warp_cg" not in _LOADED:
        warm_up_warp_cg(device)
        _LOADED.add(f"{device} warp_cg")


_LOADED: set[str] = set()


class NewtonResult(NamedTuple):
    """Outcome of the Newton iterations of one sub-step.

    Attributes:
        converged: (num_envs,) bool, the env reached the residual tolerance with its grasps at the poses.
        residual: (num_envs,) float64 last relative force residual (NaN where none was evaluated).
        iterations: Newton iterations.
        linear_iterations: CG iterations, summed over the Newton steps (0 for a direct solver).
        message: empty, or why some env failed.
        timed_out: the time budget ended the iterations.
        min_volume_ratio: (num_envs,) float64 smallest tet V / V0 of ``x`` as the iterations left it.
    """

    converged: np.ndarray
    residual: np.ndarray
    iterations: int
    linear_iterations: int
    message: str
    timed_out: bool
    min_volume_ratio: np.ndarray


class TryResult(NamedTuple):
    """Outcome of one try of a solve (all its sub-steps), as :class:`NewtonResult`, plus its ``substeps``;
    ``converged`` only for the envs it ran."""

    converged: np.ndarray
    residual: np.ndarray
    iterations: int
    linear_iterations: int
    substeps: int
    message: str
    timed_out: bool
    min_volume_ratio: np.ndarray


@dataclass
class NewtonBuffers:
    """The Newton iterations' work arrays, (num_envs * N,) vec3d Warp arrays each.

    Attributes:
        step: the grasped nodes' prescribed step to their targets, m (zero on free nodes).
        rhs: right-hand side of the Newton system (N on free rows, m on grasped rows).
        dx: the Newton direction, m.
        trial: line-search trial positions, m.
        backup: the positions at the start of the solve (restored where an env fails), m.
        moved_gradient: the potential's gradient with the grasped nodes moved by ``step``, N.
    """

    step: wp.array
    rhs: wp.array
    dx: wp.array
    trial: wp.array
    backup: wp.array
    moved_gradient: wp.array

    @classmethod
    def zeros(cls, size: int, device) -> NewtonBuffers:
        return cls(*(wp.zeros(size, dtype=wp.vec3d, device=device) for _ in fields(cls)))
