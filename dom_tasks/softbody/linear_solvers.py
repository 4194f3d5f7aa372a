"""Linear solvers for the Newton system K dx = rhs (K: symmetric positive definite BSR, 3x3 blocks).

All go through libraries: ``warp_cg`` is ``warp.optim.linear.cg`` with a block-Jacobi preconditioner (any
device); ``scipy_cg`` is SciPy's CG with the same preconditioner and ``scipy_direct`` SciPy's sparse LU
(SuperLU), both on zero-copy numpy views of the CPU arrays. ``scipy_reused_lu`` keeps one SuperLU
factorisation of a Hessian for many Newton steps and control steps (a modified Newton method: the Newton
loop asks for a new factorisation only when convergence slows, see
:attr:`~dom_tasks.softbody.settings.SolverSettings.refresh_contraction`), which spares both the Hessian
assembly and the factorisation on most steps. ``tools/bench_softbody.py`` measures them on the same
systems; :data:`DEFAULT_CPU_SOLVER` is the fastest there.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import warp as wp
import warp.optim.linear as wol
import warp.sparse as wps

LINEAR_SOLVERS = ("warp_cg", "scipy_cg", "scipy_direct", "scipy_reused_lu")
DEFAULT_CPU_SOLVER = "scipy_reused_lu"
DEFAULT_CUDA_SOLVER = "warp_cg"


class LinearSolver(Protocol):
    reuses_factorization: bool  # True: solve() uses the matrix of the last factorize(), not its argument

    def factorize(self, matrix: wps.BsrMatrix) -> None:
        """Prepare for solves with ``matrix`` (only solvers that reuse a factorisation keep anything)."""

    def solve(self, matrix: wps.BsrMatrix, rhs: wp.array, x: wp.array, rtol: float) -> int:
        """Overwrite ``x`` (also the initial guess) with the solution to relative residual ``rtol``;
        return the iteration count (0 for a direct solve)."""


class FreshMatrixSolver:
    """A solver that reads the matrix passed to each solve: nothing to factorise ahead."""

    reuses_factorization = False

    def factorize(self, matrix) -> None:
        pass


class WarpCG(FreshMatrixSolver):
    """``warp.optim.linear.cg`` with a block-Jacobi preconditioner. Warp stops on the preconditioned
    residual, which can be far below the true one; so the true relative residual is checked after each run
    and CG continues with a tolerance tightened by the observed gap (at most a few restarts). Warp takes an
    unset absolute tolerance equal to the relative one (in newtons here): it is passed as 0 (Warp's floor)
    so that only the relative tolerance decides; else small right-hand sides returned without a step."""

    def __init__(self, max_iterations: int, restarts: int = 4):
        self.max_iterations = max_iterations
        self.restarts = restarts

    def solve(self, matrix, rhs, x, rtol):
        precond = wol.preconditioner(matrix, "block_jacobi_direct")
        rhs_norm = max(float(wp.utils.array_inner(rhs, rhs)) ** 0.5, 1e-300)
        residual = wp.empty_like(rhs)
        tol, total = rtol, 0
        for _ in range(self.restarts):
            iterations, _, _ = wol.cg(matrix, rhs, x, tol=tol, atol=0.0, maxiter=self.max_iterations, M=precond,
                                      check_every=10)
            total += int(iterations)
            wp.copy(residual, rhs)
            wps.bsr_mv(matrix, x, residual, alpha=-1.0, beta=1.0)
            achieved = float(wp.utils.array_inner(residual, residual)) ** 0.5 / rhs_norm
            if achieved <= rtol:
                break
            tol = max(tol * 0.5 * rtol / achieved, 1e-14)
        return total


def warm_up_warp_cg(device) -> None:
    """One :class:`WarpCG` solve of a small system on ``device``: compiles (on a cold kernel cache) and loads
    the kernels of Warp's CG, preconditioner and sparse product for 3x3 float64 blocks."""
    blocks = 2
    matrix = wps.bsr_from_triplets(blocks, blocks, wp.array(np.arange(blocks, dtype=np.int32), device=device),
                                   wp.array(np.arange(blocks, dtype=np.int32), device=device),
                                   wp.array(np.tile(2.0 * np.eye(3), (blocks, 1, 1)), dtype=wp.mat33d, device=device))
    rhs = wp.array(np.ones((blocks, 3)), dtype=wp.vec3d, device=device)
    WarpCG(max_iterations=10).solve(matrix, rhs, wp.zeros_like(rhs), 1e-8)


def scipy_view(matrix: wps.BsrMatrix) -> sp.bsr_matrix:
    """Zero-copy SciPy view of a CPU ``warp.sparse`` BSR matrix of 3x3 blocks."""
    nnz = matrix.nnz
    data = matrix.values.numpy()[:nnz].reshape(nnz, 3, 3)
    return sp.bsr_matrix((data, matrix.columns.numpy()[:nnz], matrix.offsets.numpy()[: matrix.nrow + 1]),
                         shape=matrix.shape, copy=False)


def write(x: wp.array, values: np.ndarray) -> None:
    """Copy flat ``values`` (3n,) into the vec3 array ``x`` (n,). (Writing through ``x.numpy()`` is not
    enough: with numpy >= 2.5 that can be a copy.)"""
    x.assign(values.reshape(x.shape[0], 3))


def block_jacobi(a: sp.bsr_matrix) -> sp.bsr_matrix:
    """Block-diagonal inverse of the 3x3 diagonal blocks of ``a``, as a BSR matrix."""
    n = a.shape[0] // 3
    rows = np.repeat(np.arange(n), np.diff(a.indptr))
    diag = a.data[rows == a.indices]
    return sp.bsr_matrix((np.linalg.inv(diag), np.arange(n), np.arange(n + 1)), shape=a.shape)


class ScipyCG(FreshMatrixSolver):
    """``scipy.sparse.linalg.cg`` with a block-Jacobi preconditioner."""

    def __init__(self, max_iterations: int):
        self.max_iterations = max_iterations

    def solve(self, matrix, rhs, x, rtol):
        a = scipy_view(matrix)
        b = rhs.numpy().reshape(-1)
        count = [0]

        def tick(_):
            count[0] += 1

        solution, _ = spla.cg(a, b, x0=x.numpy().reshape(-1), rtol=rtol, maxiter=self.max_iterations,
                              M=block_jacobi(a), callback=tick)
        write(x, solution)
        return count[0]


class ScipyDirect(FreshMatrixSolver):
    """SciPy's sparse LU (SuperLU) factorisation and solve."""

    def solve(self, matrix, rhs, x, rtol):
        write(x, spla.spsolve(scipy_view(matrix).tocsc(), rhs.numpy().reshape(-1)))
        return 0


class ScipyReusedLU:
    """SuperLU factorisation of the matrix last given to :meth:`factorize` (symmetric mode: minimum-degree
    ordering of A^T + A, diagonal pivots, as suits the symmetric positive definite Hessian), used for every
    solve until the next :meth:`factorize`. ``factorizations`` counts them."""

    reuses_factorization = True

    def __init__(self):
        self._lu = None
        self.factorizations = 0

    def factorize(self, matrix) -> None:
        self._lu = spla.splu(scipy_view(matrix).tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                             options={"SymmetricMode": True})
        self.factorizations += 1

    def solve(self, matrix, rhs, x, rtol):
        if self._lu is None:
            raise RuntimeError("factorize() a matrix before solving with it")
        write(x, self._lu.solve(rhs.numpy().reshape(-1)))
        return 0


def make_linear_solver(name: str, device, max_iterations: int) -> LinearSolver:
    """Solver ``name`` (one of :data:`LINEAR_SOLVERS`, or ``"auto"``: the default of the device)."""
    is_cuda = wp.get_device(device).is_cuda
    if name == "auto":
        name = DEFAULT_CUDA_SOLVER if is_cuda else DEFAULT_CPU_SOLVER
    if name not in LINEAR_SOLVERS:
        raise ValueError(f"unknown linear solver {name!r}; choose one of {LINEAR_SOLVERS} or 'auto'")
    if is_cuda and name != "warp_cg":
        raise ValueError(f"linear solver {name!r} runs on the CPU only; use 'warp_cg' on {device}")
    if name == "warp_cg":
        return WarpCG(max_iterations)
    if name == "scipy_reused_lu":
        return ScipyReusedLU()
    return ScipyCG(max_iterations) if name == "scipy_cg" else ScipyDirect()
