"""Linear solvers of Newton's systems J du = -R as strategies, chosen once per solver.

Each strategy's ``solve(J, b, rtol)`` returns u with J u = b (iterative ones to the relative residual rtol),
counting its own work (factorisations, iterations) into the step statistics; ``context()`` is entered around
each implicit solve (PARDISO runs OpenBLAS on one thread there)."""
from __future__ import annotations

import contextlib

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..settings import NotPositiveDefinite, SolverError
from ._kernels import jacobi_cg
from .pardiso import PardisoFactor, has_pardiso, serial_openblas


class LinearSolver:
    """A linear-solver strategy (module docstring)."""

    name = ""

    def __init__(self, settings, stats, assembler):
        self.settings, self.stats, self.assembler = settings, stats, assembler

    def solve(self, J: sp.bsr_matrix, b: np.ndarray, rtol: float) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def context(self):
        return contextlib.nullcontext()


def _cg_failed(name: str, iterations: int) -> SolverError:
    return SolverError(f"conjugate gradients ({name}) did not converge in {iterations} iterations; try "
                       f"linear_solver = \"lu\" or a smaller dt")


class Factored(LinearSolver):
    """A factorisation (SuperLU, or PARDISO for ``name = "pardiso"``), reused while it preconditions GMRES on
    later Jacobians within ``reuse_max_iterations`` iterations (the Jacobian changes slowly); past that the
    current J is factorised. The kept factorisation is a warm start: it changes the answer by round-off."""

    def __init__(self, settings, stats, assembler, name: str, mode: str):
        super().__init__(settings, stats, assembler)
        self.name, self.mode = name, mode
        self.factor = None  # the solve function of the last factorisation
        self.pardiso = None  # the PardisoFactor, made at the first factorisation
        limit = settings.reuse_max_iterations
        self.reuse_limit = (0 if name == "pardiso" else 8) if limit is None else limit

    def context(self):
        return serial_openblas()() if self.name == "pardiso" else contextlib.nullcontext()

    def solve(self, J, b, rtol):
        A = J.tocsr()
        if self.factor is not None and self.reuse_limit > 0:
            iterations = 0

            def count(_):
                nonlocal iterations
                iterations += 1

            M = spla.LinearOperator(A.shape, matvec=self.factor, dtype=float)
            u, info = spla.gmres(A, b, rtol=rtol, restart=self.reuse_limit, maxiter=1, M=M,
                                 callback=count, callback_type="pr_norm")
            self.stats.linear_iterations += iterations
            if info == 0:
                return u
        self.stats.factorizations += 1
        if self.name == "pardiso":
            if self.pardiso is None:
                self.pardiso = PardisoFactor(self.mode)
            self.factor = self.pardiso.factor(A)
        else:
            self.factor = superlu_factor(A)
        return self.factor(b)


def superlu_factor(A: sp.csr_matrix):
    """SuperLU of a structurally symmetric matrix: the minimum-degree ordering of A + A^T with pivots
    preferred on the diagonal (SymmetricMode), faster here than the default COLAMD."""
    lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                   options={"SymmetricMode": True})
    return lu.solve


class Cholesky(LinearSolver):
    """Sparse Cholesky (CHOLMOD through cholespy) of the symmetric positive definite J, factorised per solve."""

    name = "cholesky"

    def solve(self, J, b, rtol):
        from cholespy import CholeskySolverD, MatrixType
        A = J.tocsr()
        A.sort_indices()
        try:
            solver = CholeskySolverD(A.shape[0], A.indptr.astype(np.int32), A.indices.astype(np.int32),
                                     np.ascontiguousarray(A.data), MatrixType.CSR)
        except ValueError as exc:
            raise NotPositiveDefinite(str(exc)) from None
        out = np.zeros_like(b)
        solver.solve(np.ascontiguousarray(b), out)
        return out


class JacobiCG(LinearSolver):
    """Conjugate gradients with the Jacobi preconditioner, the whole iteration compiled."""

    name = "cg_jacobi"

    def solve(self, J, b, rtol):
        s = self.settings
        u, iterations, status = jacobi_cg(J.indptr, J.indices, J.data, b, max(rtol, s.cg_rtol), s.cg_max_iterations)
        self.stats.linear_iterations += iterations
        if status == 2:  # compressed springs: the caller applies the definiteness fix
            raise NotPositiveDefinite("conjugate gradients met non-positive curvature")
        if status != 0:
            raise _cg_failed(self.name, iterations)
        return u


class PreconditionedCG(LinearSolver):
    """SciPy's conjugate gradients with a Jacobi ("cg"), block-Jacobi or smoothed-aggregation AMG
    preconditioner."""

    def __init__(self, settings, stats, assembler, name: str):
        super().__init__(settings, stats, assembler)
        self.name = name

    def solve(self, J, b, rtol):
        A = J.tocsr()
        iterations = 0

        def count(_):
            nonlocal iterations
            iterations += 1

        u, info = spla.cg(A, b, rtol=max(rtol, self.settings.cg_rtol), maxiter=self.settings.cg_max_iterations,
                          M=self._preconditioner(J, A), callback=count)
        self.stats.linear_iterations += iterations
        if info != 0:
            raise _cg_failed(self.name, iterations)
        return u

    def _preconditioner(self, J, A):
        dim = self.assembler.dim
        if self.name == "cg":
            d = A.diagonal()
            return spla.LinearOperator(A.shape, matvec=lambda r: r / d)
        if self.name == "cg_block_jacobi":
            inv = np.linalg.inv(J.data[self.assembler.diag_pos])
            return spla.LinearOperator(A.shape, matvec=lambda r: np.einsum(
                "nab,nb->na", inv, r.reshape(-1, dim)).ravel())
        import pyamg  # cg_amg
        ml = pyamg.smoothed_aggregation_solver(A, B=np.kron(np.ones((A.shape[0] // dim, 1)), np.eye(dim)),
                                               max_coarse=500)
        return ml.aspreconditioner(cycle="V")


def resolve_linear_solver(name: str) -> str:
    """The linear solver "auto" means: PARDISO when installed, else SuperLU."""
    if name == "auto":
        return "pardiso" if has_pardiso() else "lu"
    return name


def make_linear_solver(name: str, mode: str, settings, stats, assembler) -> LinearSolver:
    """The strategy for a resolved linear-solver name (not "auto")."""
    if name in ("lu", "pardiso"):
        return Factored(settings, stats, assembler, name, mode)
    if name == "cholesky":
        return Cholesky(settings, stats, assembler)
    if name == "cg_jacobi":
        return JacobiCG(settings, stats, assembler)
    return PreconditionedCG(settings, stats, assembler, name)
