"""Every linear solver reaches the relative residual it is asked for, whatever the scale of the system
(forces in the Newton system can be far below 1 N near equilibrium)."""

import numpy as np
import pytest
import warp as wp
import warp.sparse as wps

from dom_tasks.softbody.linear_solvers import LINEAR_SOLVERS, cholmod_available, make_linear_solver

wp.init()


def spd_system(blocks=12, scale=1e-4, seed=0):
    """A block-tridiagonal SPD BSR matrix of 3x3 blocks and a right-hand side of norm ``scale``."""
    rng = np.random.default_rng(seed)
    dense = np.zeros((3 * blocks, 3 * blocks))
    for i in range(blocks - 1):
        coupling = rng.normal(size=(3, 3))
        dense[3 * i:3 * i + 3, 3 * i + 3:3 * i + 6] = coupling
        dense[3 * i + 3:3 * i + 6, 3 * i:3 * i + 3] = coupling.T
    dense += np.eye(3 * blocks) * (np.abs(dense).sum(axis=1).max() + 1.0)  # diagonally dominant
    rows, cols = np.nonzero(np.abs(dense).reshape(blocks, 3, blocks, 3).sum(axis=(1, 3)))
    values = dense.reshape(blocks, 3, blocks, 3)[rows, :, cols, :]
    matrix = wps.bsr_from_triplets(blocks, blocks, wp.array(rows, dtype=int), wp.array(cols, dtype=int),
                                   wp.array(values, dtype=wp.mat33d))
    rhs = rng.normal(size=3 * blocks)
    return matrix, dense, rhs * scale / np.linalg.norm(rhs)


@pytest.mark.parametrize("name", LINEAR_SOLVERS)
@pytest.mark.parametrize("scale", [1e-6, 1.0, 1e3])
def test_solution_reaches_the_requested_relative_residual(name, scale):
    if name == "cholmod_reused" and not cholmod_available():
        pytest.skip("no scikit-sparse")
    matrix, dense, rhs = spd_system(scale=scale)
    solver = make_linear_solver(name, "cpu", max_iterations=500)
    if name == "warp_cg":
        solver.restarts = 1  # the first CG run alone must honour the relative tolerance
    solver.factorize(matrix)
    b = wp.array(rhs.reshape(-1, 3), dtype=wp.vec3d)
    x = wp.zeros_like(b)
    solver.solve(matrix, b, x, rtol=1e-6)
    achieved = np.linalg.norm(dense @ x.numpy().reshape(-1) - rhs) / np.linalg.norm(rhs)
    assert achieved <= 1e-6
