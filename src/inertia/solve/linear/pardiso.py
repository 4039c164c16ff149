"""MKL PARDISO through pypardiso (optional: ``pip install inertia[pardiso]``), and the process settings it
needs, applied when PARDISO is first used (never at ``import inertia``)."""
from __future__ import annotations

import functools
import os

import numpy as np
import scipy.sparse as sp


def _prepare_mkl() -> None:
    """Before MKL loads: conditional numerical reproducibility, so that threaded factorisations sum in a fixed
    order and runs repeat bit for bit (a user's MKL_CBWR wins); and name libmkl_rt for pypardiso, which
    otherwise globs the whole environment for it at its import and for every solver."""
    os.environ.setdefault("MKL_CBWR", "AUTO,STRICT")
    if os.environ.get("PYPARDISO_MKL_RT"):
        return
    from importlib.metadata import PackageNotFoundError, files
    try:
        found = [f for f in files("mkl") or () if f.name.startswith("libmkl_rt.so") or f.name == "mkl_rt.2.dll"]
    except PackageNotFoundError:
        return
    if found:
        os.environ["PYPARDISO_MKL_RT"] = str(min(found, key=lambda f: len(f.name)).locate())


@functools.cache
def has_pardiso() -> bool:
    """pypardiso is installed (checked once per process; importing it loads MKL)."""
    _prepare_mkl()
    try:
        import pypardiso  # noqa: F401
    except ImportError:
        return False
    return True


@functools.cache
def serial_openblas():
    """A context factory that runs OpenBLAS on one thread: its spinning threads would take a core from
    PARDISO's factorisation between vector products. The libraries are looked up once per process."""
    from threadpoolctl import ThreadpoolController
    pools = ThreadpoolController().select(internal_api="openblas")
    return lambda: pools.limit(limits=1)


class PardisoFactor:
    """PARDISO with the symbolic analysis done once per sparsity pattern, per matrix only the numeric factorisation.

    The analysis is phase 11 (METIS ordering, the factor's pattern), the factorisation phase 22. The exact
    Jacobian takes the general factorisation (matrix type 11), a symmetric one LDL^T (-2, upper triangle), the
    definite one Cholesky (2). A matrix that Cholesky finds not positive definite after all (forces other than
    springs, such as mutual gravity, are not made definite) switches the factor to -2 for good.

    Args:
        mode: The Jacobian: ``"exact"``, ``"symmetric"`` or ``"definite"`` (a key of ``TYPES``).
    """

    TYPES = {"exact": 11, "symmetric": -2, "definite": 2}

    def __init__(self, mode: str):
        _prepare_mkl()
        self.mtype = self.TYPES[mode]
        self._new_solver()
        self.A = None
        self.analysed = None
        self.analyses = 0

    def _new_solver(self):
        import pypardiso
        self.solver = pypardiso.PyPardisoSolver()
        self.solver.set_matrix_type(self.mtype)
        self.pattern = None

    def factor(self, A: sp.csr_matrix):
        """Factorise A (the caller's fresh CSR, kept for the solves, not copied); returns the solve function."""
        if self.mtype != 11:
            A = sp.triu(A, format="csr")
        A.sort_indices()
        b = np.zeros(A.shape[0])
        if self.pattern is None or not (np.array_equal(self.pattern[0], A.indptr)
                                        and np.array_equal(self.pattern[1], A.indices)):
            self.analyse(A)
        self.solver.set_phase(22)
        try:
            self.solver._call_pardiso(A, b)
        except Exception as exc:  # pypardiso.PyPardisoError, value -4: a zero or negative pivot
            if self.mtype != 2 or getattr(exc, "value", None) != -4:
                raise
            self.solver.free_memory(everything=True)
            self.mtype = -2
            self._new_solver()
            return self.factor(A)
        self.A = A
        return self.solve

    def analyse(self, A: sp.csr_matrix) -> None:
        """The symbolic analysis of A's pattern (phase 11). Its matchings and scalings read A's values, so
        later factorisations depend on the matrix analysed: it is kept (``analysed``, read-only) for checkpoints."""
        self.solver._check_A(A)  # sets the CSR flag; no empty rows
        self.solver.set_phase(11)
        self.solver._call_pardiso(A, np.zeros(A.shape[0]))
        self.solver.iparm[7] = 0  # no iterative refinement in the solves: Newton needs no 1e-11 residual
        self.pattern = (A.indptr.copy(), A.indices.copy())
        self.analysed = A.copy()
        from ...checkpoint import freeze
        for a in (self.analysed.data, self.analysed.indices, self.analysed.indptr):
            freeze(a)  # read-only with the private copies it views: a checkpoint stores it once
        self.analyses += 1

    def solve(self, r: np.ndarray) -> np.ndarray:
        """Solve with the last factorisation (phase 33).

        Args:
            r: The right-hand side, flat.

        Returns:
            The solution, flat.
        """
        self.solver.set_phase(33)
        return self.solver._call_pardiso(self.A, np.ascontiguousarray(r, dtype=float))
