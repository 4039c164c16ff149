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
    """A linear-solver strategy (module docstring).

    Args:
        settings: The solve's ``SolveSettings``.
        stats: The step statistics its work is counted into.
        assembler: The ``Assembler`` of the Jacobians it solves with (its ``dim`` and diagonal positions).
    """

    name = ""

    def __init__(self, settings, stats, assembler):
        self.settings, self.stats, self.assembler = settings, stats, assembler

    def solve(self, J: sp.bsr_matrix, b: np.ndarray, rtol: float) -> np.ndarray:  # pragma: no cover
        """Solve J u = b, counting the work into ``stats``.

        Args:
            J: The Jacobian (kg), block-sparse.
            b: The right-hand side (kg m/s), flat (free * dim).
            rtol: The relative residual an iterative solve stops at.

        Returns:
            u (m/s) with J u = b, flat.
        """
        raise NotImplementedError

    def context(self):
        """The context entered around each implicit solve (default: none)."""
        return contextlib.nullcontext()

    def memory(self) -> dict:
        """What this strategy carries from one solve to the next (scalars and arrays), for a checkpoint."""
        return {}

    def restore(self, memory: dict) -> None:
        """Take up ``memory``'s state again."""


def _cg_failed(name: str, iterations: int) -> SolverError:
    return SolverError(f"conjugate gradients ({name}) did not converge in {iterations} iterations; try "
                       f"linear_solver = \"lu\" or a smaller dt")


class Factored(LinearSolver):
    """A factorisation (SuperLU, or PARDISO for ``name = "pardiso"``), reused as a GMRES preconditioner.

    It preconditions GMRES on later Jacobians within ``reuse_max_iterations`` iterations (the Jacobian changes
    slowly); past that the current J is factorised. The kept factorisation is a warm start: it changes the answer
    by round-off. ``settings``, ``stats`` and ``assembler`` as for ``LinearSolver``.

    Args:
        name: ``"lu"`` (SuperLU) or ``"pardiso"``.
        mode: The Jacobian: ``"exact"``, ``"symmetric"`` or ``"definite"`` (PARDISO's matrix type).
    """

    def __init__(self, settings, stats, assembler, name: str, mode: str):
        super().__init__(settings, stats, assembler)
        self.name, self.mode = name, mode
        self.factor = None  # the solve function of the last factorisation
        self.factored = None  # the CSR matrix it factorised (a warm start: kept in checkpoints)
        self.pardiso = None  # the PardisoFactor, made at the first factorisation
        limit = settings.reuse_max_iterations
        self.reuse_limit = (0 if name == "pardiso" else 8) if limit is None else limit

    def context(self):
        """PARDISO's context: OpenBLAS on one thread (none for SuperLU)."""
        return serial_openblas()() if self.name == "pardiso" else contextlib.nullcontext()

    def solve(self, J, b, rtol):
        """``J`` u = ``b`` by GMRES to ``rtol`` on the kept factorisation, else a new one (see LinearSolver.solve)."""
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
        self._factorise(A)
        return self.factor(b)

    def _factorise(self, A: sp.csr_matrix) -> None:
        if self.name == "pardiso":
            if self.pardiso is None:
                self.pardiso = PardisoFactor(self.mode)
            self.factor = self.pardiso.factor(A)
        else:
            self.factor = superlu_factor(A)
        self.factored = A if self.reuse_limit > 0 else None

    def memory(self) -> dict:
        """The kept matrices (PARDISO's analysed one, the factorised one) as flat CSR arrays."""
        out = {}
        if self.pardiso is not None:
            out["pardiso_mtype"] = self.pardiso.mtype
            if self.pardiso.analysed is not None:  # the matrix PARDISO's analysis read: analysed again on restore
                out.update(_csr("analysed", self.pardiso.analysed))
        if self.factored is not None:  # the factorisation GMRES reuses: refactorised on restore
            out.update(_csr("factored", self.factored))
        return out

    def restore(self, memory: dict) -> None:
        """Analyse and factorise ``memory``'s matrices again."""
        if "pardiso_mtype" in memory:
            self.pardiso = PardisoFactor(self.mode)
            if self.pardiso.mtype != memory["pardiso_mtype"]:
                self.pardiso.mtype = int(memory["pardiso_mtype"])
                self.pardiso._new_solver()
            if "analysed_data" in memory:
                self.pardiso.analyse(_from_csr("analysed", memory))
        if "factored_data" in memory:
            self._factorise(_from_csr("factored", memory))


def _csr(name: str, A: sp.csr_matrix) -> dict:
    """A's arrays (copies of writable ones; a read-only one is the same object each time, which a checkpoint
    recognises as unchanged) and its order."""
    own = {part: a if not a.flags.writeable else a.copy()
           for part, a in (("data", A.data), ("indices", A.indices), ("indptr", A.indptr))}
    return {**{f"{name}_{part}": a for part, a in own.items()}, f"{name}_n": A.shape[0]}


def _from_csr(name: str, memory: dict) -> sp.csr_matrix:
    n = int(memory[f"{name}_n"])
    return sp.csr_matrix((memory[f"{name}_data"], memory[f"{name}_indices"], memory[f"{name}_indptr"]), shape=(n, n))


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
        """``J`` u = ``b`` by a new sparse Cholesky, ``rtol`` unused (see LinearSolver.solve)."""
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
        """``J`` u = ``b`` by compiled Jacobi CG to ``rtol`` (see LinearSolver.solve)."""
        s = self.settings
        u, iterations, status = jacobi_cg(J.indptr, J.indices, J.data, b, max(rtol, s.cg_rtol), s.cg_max_iterations)
        self.stats.linear_iterations += iterations
        if status == 2:  # compressed springs: the caller applies the definiteness fix
            raise NotPositiveDefinite("conjugate gradients met non-positive curvature")
        if status != 0:
            raise _cg_failed(self.name, iterations)
        return u


class PreconditionedCG(LinearSolver):
    """SciPy's conjugate gradients with a Jacobi ("cg"), block-Jacobi or smoothed-aggregation AMG preconditioner.

    ``settings``, ``stats`` and ``assembler`` as for ``LinearSolver``.

    Args:
        name: ``"cg"``, ``"cg_block_jacobi"`` or ``"cg_amg"``.
    """

    def __init__(self, settings, stats, assembler, name: str):
        super().__init__(settings, stats, assembler)
        self.name = name

    def solve(self, J, b, rtol):
        """``J`` u = ``b`` by preconditioned CG to ``rtol`` (see LinearSolver.solve)."""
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
    """The linear solver ``name`` means: ``"auto"`` is PARDISO when installed, else SuperLU (``"lu"``).

    Args:
        name: A linear-solver name from the settings.

    Returns:
        The resolved name (``name`` itself unless ``"auto"``).
    """
    if name == "auto":
        return "pardiso" if has_pardiso() else "lu"
    return name


def make_linear_solver(name: str, mode: str, settings, stats, assembler) -> LinearSolver:
    """The strategy for a resolved linear-solver name (not ``"auto"``).

    ``settings``, ``stats`` and ``assembler`` as for ``LinearSolver``.

    Args:
        name: The resolved name (``resolve_linear_solver``).
        mode: The Jacobian: ``"exact"``, ``"symmetric"`` or ``"definite"``.

    Returns:
        The ``LinearSolver``.
    """
    if name in ("lu", "pardiso"):
        return Factored(settings, stats, assembler, name, mode)
    if name == "cholesky":
        return Cholesky(settings, stats, assembler)
    if name == "cg_jacobi":
        return JacobiCG(settings, stats, assembler)
    return PreconditionedCG(settings, stats, assembler, name)
