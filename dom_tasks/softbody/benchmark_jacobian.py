"""The cost of the equilibrium's Jacobian per call: what ``tools/bench_softbody.py --jacobian`` prints.

:func:`measure_jacobian` times :meth:`EquilibriumJacobian.node_jacobian
<dom_tasks.softbody.jacobian.EquilibriumJacobian.node_jacobian>` on a preset sponge at the end of the bench
motion (one env, CPU, default pitch), and its parts: the equilibrium check (one gradient), the exact Hessian's
assembly, and the rest (the free block's extraction, its factorisation and the 12 back-substitutions). It also
gives the relative (Frobenius) gap between the Jacobians of the projected and the exact Hessian there.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from dom_tasks.softbody.benchmark import grasp_targets
from dom_tasks.softbody.benchmark_parts import median_ms, settled_sim
from dom_tasks.softbody.jacobian import EquilibriumJacobian


class JacobianTimes(NamedTuple):
    """ms per call (median of the repeats) of the Jacobian and its parts on one sponge.

    Attributes:
        preset, num_nodes, num_tets: the sponge.
        total, gradient, assembly, factor_and_solve: ms per call of ``node_jacobian``, of its equilibrium check,
            of the Hessian's assembly, and the rest (total less the two).
        projected_gap: |J_projected - J_exact| / |J_exact| (Frobenius), unitless.
    """

    preset: str
    num_nodes: int
    num_tets: int
    total: float
    gradient: float
    assembly: float
    factor_and_solve: float
    projected_gap: float


def measure_jacobian(preset: str = "slit", steps: int = 20, repeats: int = 10) -> JacobianTimes:
    """Time the Jacobian of ``preset``'s sponge after ``steps`` steps of the bench motion (see the module
    docstring)."""
    sim = settled_sim(preset)
    for target in grasp_targets(1, steps):
        sim.solve(target)
    model, state = sim.model, sim.state
    jacobian = EquilibriumJacobian(model)
    envs = np.ones(1, dtype=bool)
    total = median_ms(lambda: jacobian.node_jacobian(state), repeats)
    gradient = median_ms(lambda: jacobian.potential.evaluate_gradient(state.node_positions), repeats)
    assembly = median_ms(lambda: jacobian.assemble(state.node_positions, envs), repeats)
    exact = jacobian.node_jacobian(state)
    projected = EquilibriumJacobian(model, projected=True).node_jacobian(state)
    gap = float(np.linalg.norm(projected - exact) / np.linalg.norm(exact))
    return JacobianTimes(preset, model.num_nodes, model.num_tets, total, gradient, assembly,
                         total - gradient - assembly, gap)
