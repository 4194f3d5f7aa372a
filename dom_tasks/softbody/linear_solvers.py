"""Linear solvers for the Newton system K dx = rhs (K: symmetric positive definite BSR, 3x3 blocks).

All go through libraries: ``warp_cg`` is ``warp.optim.linear.cg`` with a block-Jacobi preconditioner (any
device); ``scipy_cg`` is SciPy's CG with the same preconditioner and ``scipy_direct`` SciPy's sparse LU
(SuperLU), both on zero-copy numpy views of the CPU arrays. ``scipy_reused_lu`` keeps one SuperLU
factorisation of a Hessian for many Newton steps and control steps (a modified Newton method: the Newton
loop asks for a new factorisation only when convergence slows, see
:attr:`~dom_tasks.softbody.settings.SolverSettings.refresh_contraction`), which spares both the Hessian
assembly and the factorisation on most steps; ``cholmod_reused`` does the same with CHOLMOD's supernodal
Cholesky factorisation (``scikit-sparse``, an optional extra: ``pip install dom[cholmod]`` with Debian's
``libsuitesparse-dev``), its symbolic analysis done once per sparsity pattern. ``tools/bench_softbody.py``
measures them on the same systems; :func:`default_cpu_solver` is the fastest there that is installed.

Measured on the slit sponge's Hessian (4,185 unknowns; one core of the 2-core CPU, ``tools/bench_softbody.py
--parts``): SuperLU factorises in 50 ms and solves in 1.2 ms, CHOLMOD in 29 ms and 0.5 ms, with Debian's serial
OpenBLAS under it (the setup installs it: with the reference BLAS CHOLMOD's supernodes gain nothing).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import warp as wp
import warp.optim.linear as wol
import warp.sparse as wps

LINEAR_SOLVERS = ("warp_cg", "scipy_cg", "scipy_direct", "scipy_reused_lu", "cholmod_reused")
DEFAULT_CUDA_SOLVER = "warp_cg"


def cholmod_available() -> bool:
    """Whether ``scikit-sparse``'s CHOLMOD can be imported (the ``cholmod`` extra)."""
    try:
        import sksparse.cholmod  # noqa: F401
    except ImportError:
        return False
    return True


def default_cpu_solver() -> str:
    """The CPU solver of ``linear_solver="auto"``: ``cholmod_reused`` where scikit-sparse is installed, else
    ``scipy_reused_lu`` (the same method, a factorisation about twice as slow)."""
    return "cholmod_reused" if cholmod_available() else "scipy_reused_lu"


class LinearSolver(Protocol):
    reuses_factorization: bool  # True: solve() uses the matrix of the last factorize(), not its argument

    def factorize(self, matrix: wps.BsrMatrix, envs: np.ndarray | None = None) -> None:
        """Prepare for solves with ``matrix``'s blocks of the ``envs`` (num_envs,) bool, None: all (only solvers
        that reuse a factorisation keep anything)."""

    def solve(self, matrix: wps.BsrMatrix, rhs: wp.array, x: wp.array, rtol: float,
              envs: np.ndarray | None = None) -> int:
        """Overwrite ``x`` (also the initial guess) with the solution to relative residual ``rtol``;
        return the iteration count (0 for a direct solve). ``envs`` (num_envs,) bool: the envs whose rows are
        wanted (None: all); a solver that factorises each env's block solves only those, leaving the others'
        rows of ``x`` as they are; the others solve the whole system."""


class FreshMatrixSolver:
    """A solver that reads the matrix passed to each solve: nothing to factorise ahead."""

    reuses_factorization = False

    def factorize(self, matrix, envs=None) -> None:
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

    def solve(self, matrix, rhs, x, rtol, envs=None):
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

    def solve(self, matrix, rhs, x, rtol, envs=None):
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

    def solve(self, matrix, rhs, x, rtol, envs=None):
        write(x, spla.spsolve(scipy_view(matrix).tocsc(), rhs.numpy().reshape(-1)))
        return 0


class ReusedFactorization:
    """A factorisation of each env's block of the matrix last given to :meth:`factorize` for it, used for every
    solve until the next (a modified Newton method). The Hessian is block diagonal by env (each env's rows and
    columns are one contiguous block), so each env is factorised on its own and only where the Newton
    iterations ask for it: one env whose convergence slowed does not refactorise the others.
    ``factorizations`` counts the env factorisations."""

    reuses_factorization = True

    def __init__(self, num_envs: int = 1):
        self.num_envs = num_envs
        self._factors: list = [None] * num_envs
        self.factorizations = 0

    def factorize(self, matrix, envs: np.ndarray | None = None) -> None:
        """Factorise the blocks of the ``envs`` (num_envs,) bool (None: all) of ``matrix``."""
        for env in range(self.num_envs) if envs is None else np.flatnonzero(envs):
            self._factors[env] = self._factorize_block(env_block(matrix, env, self.num_envs), self._factors[env])
            self.factorizations += 1

    def solve(self, matrix, rhs, x, rtol, envs=None):
        wanted = range(self.num_envs) if envs is None else np.flatnonzero(envs)
        if any(self._factors[env] is None for env in wanted):
            raise RuntimeError("factorize() a matrix before solving with it")
        b = rhs.numpy().reshape(self.num_envs, -1)
        solution = x.numpy().reshape(self.num_envs, -1).copy()
        for env in wanted:
            solution[env] = self._solve_block(self._factors[env], b[env])
        write(x, solution)
        return 0

    def _factorize_block(self, block: sp.csr_matrix, previous):
        raise NotImplementedError

    def _solve_block(self, factor, rhs: np.ndarray) -> np.ndarray:
        raise NotImplementedError


def env_block(matrix: wps.BsrMatrix, env: int, num_envs: int) -> sp.csr_matrix:
    """Env ``env``'s diagonal block of a CPU BSR matrix of ``num_envs`` equal blocks, as CSR (a copy)."""
    rows = matrix.nrow // num_envs
    offsets = matrix.offsets.numpy()[env * rows:(env + 1) * rows + 1]
    first, last = int(offsets[0]), int(offsets[-1])
    data = matrix.values.numpy()[first:last].reshape(-1, 3, 3)
    columns = matrix.columns.numpy()[first:last] - env * rows
    return sp.bsr_matrix((data, columns, offsets - first), shape=(3 * rows, 3 * rows)).tocsr()


class ScipyReusedLU(ReusedFactorization):
    """SuperLU factorisations (symmetric mode: minimum-degree ordering of A^T + A, diagonal pivots, as suits
    the symmetric positive definite Hessian), as :class:`ReusedFactorization`."""

    def _factorize_block(self, block, previous):
        return spla.splu(block.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                         options={"SymmetricMode": True})

    def _solve_block(self, factor, rhs):
        return factor.solve(rhs)


class CholmodReused(ReusedFactorization):
    """CHOLMOD's supernodal Cholesky factorisations, as :class:`ReusedFactorization`. The symbolic analysis
    (fill-reducing ordering, supernodes) is of the sparsity pattern, the same for every env, and done again
    only when that changes; each factorisation is numeric only. The blocks are symmetric, so their CSR arrays
    are read as CSC, with no conversion."""

    def __init__(self, num_envs: int = 1):
        try:
            from sksparse.cholmod import analyze
        except ImportError as error:
            raise ImportError("linear solver 'cholmod_reused' needs scikit-sparse: pip install 'dom[cholmod]' "
                              "(with Debian's libsuitesparse-dev; tools/setup.sh installs both as root), or "
                              "use 'scipy_reused_lu'") from error
        super().__init__(num_envs)
        self._analyze = analyze
        self._analysis = None
        self._pattern: tuple | None = None

    def _factorize_block(self, block, previous):
        symmetric = sp.csc_matrix((block.data, block.indices, block.indptr), shape=block.shape)
        pattern = (block.shape, block.indptr.tobytes(), block.indices.tobytes())
        if pattern != self._pattern:
            self._analysis, self._pattern = self._analyze(symmetric, mode="supernodal"), pattern
            previous = None
        factor = previous if previous is not None else self._analysis.copy()
        factor.cholesky_inplace(symmetric)
        return factor

    def _solve_block(self, factor, rhs):
        return factor(rhs)


def make_linear_solver(name: str, device, max_iterations: int, num_envs: int = 1) -> LinearSolver:
    """Solver ``name`` (one of :data:`LINEAR_SOLVERS`, or ``"auto"``: the default of the device) of systems of
    ``num_envs`` env blocks."""
    is_cuda = wp.get_device(device).is_cuda
    if name == "auto":
        name = DEFAULT_CUDA_SOLVER if is_cuda else default_cpu_solver()
    if name not in LINEAR_SOLVERS:
        raise ValueError(f"unknown linear solver {name!r}; choose one of {LINEAR_SOLVERS} or 'auto'")
    if is_cuda and name != "warp_cg":
        raise ValueError(f"linear solver {name!r} runs on the CPU only; use 'warp_cg' on {device}")
    if name == "warp_cg":
        return WarpCG(max_iterations)
    if name == "scipy_reused_lu":
        return ScipyReusedLU(num_envs)
    if name == "cholmod_reused":
        return CholmodReused(num_envs)
    return ScipyCG(max_iterations) if name == "scipy_cg" else ScipyDirect()
