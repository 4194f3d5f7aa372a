"""Backtracking line search along a Newton direction, per env, for the quasi-static solver."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import warp as wp

from dom_tasks.softbody.potential import Potential
from dom_tasks.softbody.settings import SolverSettings


class LineSearchResult(NamedTuple):
    """Outcome of a line search, (num_envs,) each.

    Attributes:
        accepted: bool, the env took an admissible step (or was frozen).
        energy: float64 total potential of the new state, J.
        min_volume_ratio: float64 smallest tet V / V0 of the new state.
    """

    accepted: np.ndarray
    energy: np.ndarray
    min_volume_ratio: np.ndarray


def line_search(potential: Potential, settings: SolverSettings, x: wp.array, direction: wp.array, trial: wp.array,
                energy: np.ndarray, current_ratio: np.ndarray, moving: np.ndarray,
                frozen: np.ndarray) -> LineSearchResult:
    """Move ``x`` (num_envs * N,) vec3d metres, in place, along ``direction`` (same shape), per env.

    Starts from the state of total potential ``energy`` (E,) J and smallest tet volume ratio ``current_ratio``
    (E,). Envs still ``moving`` their grasps (E,) accept the longest step that keeps every tet above half the
    current smallest volume ratio (and ``settings.min_volume_ratio``); the others also need the Armijo
    decrease of the total potential, whose slope comes from ``potential.gradient`` (the gradient at ``x``).
    ``frozen`` (E,) envs do not move: their energy is not evaluated again, and they keep ``energy`` and
    ``current_ratio``. ``trial`` (like ``x``) is work space.
    """
    model = potential.model
    slope = potential.slope(direction)
    alpha = np.where(frozen, 0.0, 1.0)
    ok = np.zeros(model.num_envs, dtype=bool)
    trial_energy = energy
    tolerance = 1e-12 * np.abs(energy) + model.energy_tolerance
    # no step may more than halve the smallest tet volume ratio (nor go below the settings' floor)
    floor = np.maximum(0.5 * current_ratio, settings.min_volume_ratio)
    for _ in range(settings.max_line_search_halvings):
        trial_energy, min_ratio = potential.energy_along(x, direction, alpha, trial, ~frozen)
        decrease = trial_energy <= energy + 1e-4 * alpha * slope + tolerance
        ok = np.isfinite(trial_energy) & (min_ratio > floor)
        ok &= moving | decrease
        ok |= alpha == 0.0
        if ok.all():
            break
        alpha = np.where(ok, alpha, 0.5 * alpha)
    if not ok.all():
        alpha = np.where(ok, alpha, 0.0)
        trial_energy, min_ratio = potential.energy_along(x, direction, alpha, trial, ~frozen)
    wp.copy(x, trial)
    trial_energy = np.where(frozen, energy, trial_energy)
    min_ratio = np.where(frozen, current_ratio, min_ratio)
    # The projected Hessian over-estimates curvature in compression (buckling), which makes full Newton
    # steps too short: where the energy along the direction is clearly convex with its minimum beyond the
    # step, try the minimiser of the quadratic through E(0), E'(0) and E(alpha).
    curvature = 2.0 * (trial_energy - energy - alpha * slope) / np.maximum(alpha, 1e-30) ** 2
    extend = ~moving & ~frozen & ok & (alpha == 1.0) & (curvature > 0)
    extend &= energy - trial_energy > 1e3 * model.energy_tolerance
    better = np.clip(-slope / np.where(curvature > 0, curvature, 1.0), 1.0, 8.0)
    if np.any(extend & (better > 1.5)):
        longer = np.where(extend & (better > 1.5), better, alpha)
        longer_energy, longer_ratio = potential.energy_along(x, direction, longer, trial, ~frozen)
        take = (longer_energy < trial_energy) & (longer_ratio > settings.min_volume_ratio) & ~frozen
        if np.any(take):
            potential.ops.select_envs(trial, take, x)
            trial_energy = np.where(take, longer_energy, trial_energy)
            min_ratio = np.where(take, longer_ratio, min_ratio)
    return LineSearchResult(ok | frozen, trial_energy, min_ratio)
