"""The one Newton + sparse linear solve module shared by every implicit and mixed integrator.

Every implicit velocity update of the methods in reference/integrators.md has the form

    find u:   R(u) = M (u - u_b) - c F(x_b + alpha u, u, t) = 0,        x = x_b + alpha u

(u the new velocity; c and alpha the method's weights: backward Euler c = alpha = h; trapezoidal c = h/2,
alpha = h/4 ...). Newton's Jacobian is dR/du = M - c dF/dv - c alpha dF/dx, assembled on the free
particles only (pinned ones are eliminated: their u is u_b) from each force's analytic blocks into a
sparsity pattern built once. When alpha = 0 and every force is linear in v, R is affine in u and one linear
solve gives the exact answer: no Newton iteration (the mixed methods' fast path).

``nonlinear_solver = "local_global"`` replaces Newton (alpha > 0) by local/global iterations (projective
dynamics, Liu et al. 2013, as a preconditioned fixed point): u <- u - A^-1 R(u), with the constant matrix
A = M + c W_v + c alpha W_x built from each force's Hessian bound (springs: k = K/L and D/L per spring on
the particle graph), factorised once per step length and shared by the three coordinates. A bounds the
symmetric Jacobian from above, so every plain iteration lowers the method's incremental potential (up to
along-spring damping's dependence on the spring's direction, which the bound leaves out); L-BFGS directions
on top converge far faster. Unconverged, the step is more damped than the converged method.
"""
from __future__ import annotations

import collections
import functools
import math
import os
from dataclasses import dataclass, field, fields

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit

from .errors import InertiaError, SceneError

# MKL's threaded factorisation (PARDISO) sums in a varying order: runs then differ by round-off, which a
# chaotic cloth grows into different motions. Conditional numerical reproducibility makes a run repeat bit
# for bit (15-40% slower factorisations at n = 64). Set before MKL is first used; a user's MKL_CBWR wins.
os.environ.setdefault("MKL_CBWR", "AUTO,STRICT")

LINEAR_SOLVERS = ("auto", "lu", "pardiso", "cholesky", "cg", "cg_jacobi", "cg_block_jacobi", "cg_amg")
JACOBIANS = ("auto", "exact", "symmetric", "definite")
NONLINEAR_SOLVERS = ("newton", "local_global")


#: Newton gives up (a local minimum of |R| or a buckling path: a shorter step is cheaper than waiting it
#: out) when, past 2 STALL_WINDOW iterations, its residual fell by less than STALL_RATIO over the last
#: STALL_WINDOW while still STALL_FLOOR times above the acceptance test (slow progress just above it is
#: round-off)
STALL_WINDOW, STALL_RATIO, STALL_FLOOR = 4, 0.5, 100.0


#: the line search keeps the full Newton step when the incremental potential's slope along it has fallen to
#: this fraction of its start (the Wolfe curvature condition): bisecting for a slope of exactly zero turned
#: round-off into a step of 1 - 2^-13 where the full step is the exact answer (affine R), which a solve with
#: a fixed iteration count keeps
CURVATURE = 0.1


class SolverError(InertiaError):
    """Newton or the linear solver failed; the message says where and what to change."""


class NotPositiveDefinite(ArithmeticError):
    """Cholesky met a non-positive pivot."""


def _scene(schema: dict, default):
    """A SolveSettings field that a scene's [run] table may set, with its JSON Schema."""
    return field(default=default, metadata={"schema": schema})


_COUNT = {"type": "integer", "minimum": 1}


@dataclass
class SolveSettings:
    """How the implicit and mixed methods solve; the fields made with _scene are the scene's [run] keys."""

    linear_solver: str = _scene({"enum": list(LINEAR_SOLVERS)}, "auto")
    jacobian: str = _scene({"enum": list(JACOBIANS)}, "auto")
    newton_rtol: float = _scene({"type": "number", "exclusiveMinimum": 0}, 1e-8)
    newton_max_iterations: int = _scene(_COUNT, 25)
    #: None: Newton iterates until the relative residual is below newton_rtol. k: at most k iterations per
    #: step, the last one accepted without that test (k = 1: the linearly implicit method). A non-finite
    #: residual or a stall still fails the step.
    newton_fixed_iterations: int | None = _scene(_COUNT, None)
    #: "newton", or "local_global": local_global_iterations iterations u <- u - A^-1 R(u) with the constant
    #: bound A (module docstring), fewer once the relative residual is below newton_rtol
    nonlinear_solver: str = _scene({"enum": list(NONLINEAR_SOLVERS)}, "newton")
    local_global_iterations: int = _scene(_COUNT, 10)
    #: steps L-BFGS remembers in local/global iterations; 0: the plain (projective dynamics) step
    local_global_history: int = _scene({"type": "integer", "minimum": 0}, 5)
    cg_rtol: float = 1e-12
    cg_max_iterations: int = 2000
    #: a stored factorisation preconditions GMRES on later Jacobians while GMRES needs at most this many
    #: iterations; past it the current Jacobian is factorised afresh. None: 8 with SuperLU, 0 (off) with
    #: PARDISO, whose refactorisation (symbolic analysis kept) is cheaper than the GMRES tries
    reuse_max_iterations: int | None = None
    #: "potential": bisect for the minimum of the incremental potential along the Newton direction;
    #: "residual": Armijo backtracking on |R|
    line_search: str = "potential"

    def __post_init__(self):
        self.check()

    def check(self):
        if self.linear_solver not in LINEAR_SOLVERS:
            raise SceneError(f"unknown linear solver {self.linear_solver!r}; choose one of "
                             f"{', '.join(LINEAR_SOLVERS)}", key="run.linear_solver")
        for key, least in (("newton_fixed_iterations", 1), ("local_global_iterations", 1),
                           ("local_global_history", 0)):
            k = getattr(self, key)
            if k is None and key == "newton_fixed_iterations":  # unset: Newton converges to newton_rtol
                continue
            if isinstance(k, bool) or not isinstance(k, int) or k < least:
                what = "a positive integer" if least == 1 else f"an integer >= {least}"
                raise SceneError(f"{key} must be {what}, got {k!r}", key=f"run.{key}")
        if self.nonlinear_solver not in NONLINEAR_SOLVERS:
            raise SceneError(f"unknown nonlinear solver {self.nonlinear_solver!r}; choose one of "
                             f"{', '.join(NONLINEAR_SOLVERS)}", key="run.nonlinear_solver")
        if self.line_search not in ("potential", "residual"):
            raise SceneError("line_search must be \"potential\" or \"residual\"", key="run.line_search")
        if self.jacobian not in JACOBIANS:
            raise SceneError(f"jacobian must be one of {', '.join(JACOBIANS)}", key="run.jacobian")
        if self.jacobian == "exact" and self.linear_solver not in ("auto", "lu", "pardiso"):
            raise SceneError("the exact Jacobian is not symmetric: use linear_solver = \"lu\" or \"pardiso\"",
                             key="run.jacobian")


#: the solver settings a scene's [run] table (and Simulation's ``solve``) may set
SOLVE_KEYS = tuple(f.name for f in fields(SolveSettings) if "schema" in f.metadata)
SOLVE_SCHEMA = {f.name: f.metadata["schema"] for f in fields(SolveSettings) if "schema" in f.metadata}


class Assembler:
    """Builds dR/du = M - c dF/dv - c alpha dF/dx on the free particles as a block-sparse (BSR) matrix whose
    pattern (the union of every force's block positions and the diagonal) is computed once."""

    def __init__(self, system):
        self.system = system
        n, dim = system.n, system.dim
        self.dim = dim
        self.free = np.flatnonzero(system.free)
        self.nf = len(self.free)
        fidx = np.full(n, -1, dtype=np.int64)
        fidx[self.free] = np.arange(self.nf)
        x, v = system.x0, system.v0
        keys, per_force = [np.arange(self.nf) * (self.nf + 1)], []
        for f in system.forces:
            try:
                rows, cols, _, _ = f.jacobian_blocks(x, v, 0.0)
            except NotImplementedError:
                raise SceneError(f"force {type(f).__name__} gives no analytic Jacobian (jacobian_blocks), which "
                                 f"implicit and mixed integrators need; use an explicit integrator or add it",
                                 key=system.key_of(f)) from None
            r, c = fidx[np.asarray(rows, dtype=np.int64)], fidx[np.asarray(cols, dtype=np.int64)]
            ok = (r >= 0) & (c >= 0)
            key = np.where(ok, r * self.nf + c, -1)
            per_force.append(key)
            keys.append(key[ok])
        unique = np.unique(np.concatenate(keys))
        self.indices = (unique % self.nf).astype(np.int32)
        row_of = unique // self.nf
        self.indptr = np.zeros(self.nf + 1, dtype=np.int32)
        np.cumsum(np.bincount(row_of, minlength=self.nf), out=self.indptr[1:])
        self.pos = [np.where(k >= 0, np.searchsorted(unique, k), -1).astype(np.int64) for k in per_force]
        self.diag_pos = np.searchsorted(unique, np.arange(self.nf) * (self.nf + 1))
        self.mass_blocks = system.mass[self.free][:, None, None] * np.eye(dim)[None]
        self.nnzb = len(unique)

    def jacobian(self, x, v, t, c, alpha, mode) -> sp.bsr_matrix:
        data = np.zeros((self.nnzb, self.dim, self.dim))
        data[self.diag_pos] += self.mass_blocks
        for f, pos in zip(self.system.forces, self.pos):
            f.scatter_jacobian(data, pos, x, v, t, -c * alpha, -c, "velocity" if alpha == 0.0 else mode)
        return sp.bsr_matrix((data, self.indices, self.indptr), shape=(self.nf * self.dim,) * 2)


@njit(cache=True)
def _bsr_matvec(indptr, indices, data, x, y):
    """y = A x for a BSR matrix of 3x3 (or 2x2) blocks, unrolled over the block."""
    if data.shape[1] == 3:
        for i in range(indptr.shape[0] - 1):
            y0 = y1 = y2 = 0.0
            for k in range(indptr[i], indptr[i + 1]):
                j = 3 * indices[k]
                x0, x1, x2 = x[j], x[j + 1], x[j + 2]
                y0 += data[k, 0, 0] * x0 + data[k, 0, 1] * x1 + data[k, 0, 2] * x2
                y1 += data[k, 1, 0] * x0 + data[k, 1, 1] * x1 + data[k, 1, 2] * x2
                y2 += data[k, 2, 0] * x0 + data[k, 2, 1] * x1 + data[k, 2, 2] * x2
            y[3 * i], y[3 * i + 1], y[3 * i + 2] = y0, y1, y2
    else:
        for i in range(indptr.shape[0] - 1):
            y0 = y1 = 0.0
            for k in range(indptr[i], indptr[i + 1]):
                j = 2 * indices[k]
                x0, x1 = x[j], x[j + 1]
                y0 += data[k, 0, 0] * x0 + data[k, 0, 1] * x1
                y1 += data[k, 1, 0] * x0 + data[k, 1, 1] * x1
            y[2 * i], y[2 * i + 1] = y0, y1


@njit(cache=True)
def _jacobi_cg(indptr, indices, data, b, rtol, maxiter):
    """Conjugate gradients on the BSR matrix (indptr, indices, data) with the Jacobi (diagonal)
    preconditioner, from x = 0, until |r| <= rtol |b|. Returns (x, iterations, status): 0 converged, 1 not
    within maxiter, 2 the matrix is not positive definite (a direction of non-positive curvature)."""
    n = b.shape[0]
    dim = data.shape[1]
    dinv = np.ones(n)
    for i in range(indptr.shape[0] - 1):
        for k in range(indptr[i], indptr[i + 1]):
            if indices[k] == i:
                for a in range(dim):
                    dinv[i * dim + a] = 1.0 / data[k, a, a]
    x = np.zeros(n)
    r = b.copy()
    z = r * dinv
    p = z.copy()
    q = np.empty(n)
    rz = r @ z
    target = rtol * np.sqrt(b @ b)
    if np.sqrt(r @ r) <= target:
        return x, 0, 0
    for it in range(1, maxiter + 1):
        _bsr_matvec(indptr, indices, data, p, q)
        pq = p @ q
        if pq <= 0.0:
            return x, it, 2
        alpha = rz / pq
        rr = 0.0
        rz_new = 0.0
        for m in range(n):
            x[m] += alpha * p[m]
            r[m] -= alpha * q[m]
            z[m] = r[m] * dinv[m]
            rr += r[m] * r[m]
            rz_new += r[m] * z[m]
        if np.sqrt(rr) <= target:
            return x, it, 0
        beta = rz_new / rz
        for m in range(n):
            p[m] = z[m] + beta * p[m]
        rz = rz_new
    return x, maxiter, 1


class ImplicitSolver:
    """Newton on R(u) = 0 with the linear solver chosen by size (or by ``linear_solver``), or local/global
    iterations (``nonlinear_solver = "local_global"``)."""

    def __init__(self, system, stats, settings: SolveSettings | None = None):
        self.system = system
        self.stats = stats
        self.settings = settings or SolveSettings()
        self.settings.check()
        self.assembler = Assembler(system)
        choice = self.settings.linear_solver
        if choice == "auto":
            choice = "pardiso" if _has_pardiso() else "lu"
        self.method = choice
        mode = self.settings.jacobian
        if mode == "auto":  # the factorisations take the exact Jacobian: true Newton, quadratic. A step that
            # stops after a fixed count takes the definite one: its Newton step always descends the incremental
            # potential (hang-1s n=32 at 1/60 with one iteration: max strain 0.032 definite, 48 exact)
            mode = "definite" if self.settings.newton_fixed_iterations is not None else \
                "exact" if choice in ("lu", "pardiso") else "symmetric"
        self.mode = mode
        self._free = self.assembler.free
        # the free particles' rows: a slice when every particle is free (no copies in the iterations)
        self._rows = slice(None) if len(self._free) == system.n else self._free
        self._mass_column = system.mass[:, None]
        self._factor = None  # (solve function) of an earlier Jacobian, reused as a preconditioner
        # the linear-in-v path: M - c dF/dv of the damping laws is symmetric positive definite and well
        # conditioned (c |C| / m is some tens at most), so with "auto" Jacobi CG beats a factorisation
        self.affine_method = "cg_jacobi" if self.settings.linear_solver == "auto" else choice
        self.for_output = False  # solves made only to report a state (not to advance it) are counted apart
        self.output_solves = 0
        self._serial_openblas = _serial_openblas()
        self._bounds = {}  # (c, alpha) -> the factorised bound A of local/global iterations
        # the forces' bounds, gathered once (a force without one fails here, before the run)
        self._bound_parts = self._bound_terms() if self.settings.nonlinear_solver == "local_global" else None

    # ---- linear algebra ---------------------------------------------------------------------------------
    def _linear_solve(self, J: sp.bsr_matrix, b: np.ndarray, rtol: float = 1e-12, method=None) -> np.ndarray:
        """J u = b; iterative solves stop at the relative residual ``rtol`` (inexact Newton passes a loose
        one while far from the solution). Counted as linear_solves, or output_solves while ``for_output``."""
        method = method or self.method
        if self.for_output:
            self.output_solves += 1
        else:
            self.stats.linear_solves += 1
        if method in ("lu", "pardiso"):
            return self._factored_solve(J, b, rtol)
        if method == "cholesky":
            return _cholesky_solve(J, b)
        if method == "cg_jacobi":  # compiled: the whole iteration in one call
            u, iterations, status = _jacobi_cg(J.indptr, J.indices, J.data, b, max(rtol, self.settings.cg_rtol),
                                               self.settings.cg_max_iterations)
            self.stats.linear_iterations += iterations
            if status == 2:  # compressed springs: the caller applies the definiteness fix
                raise NotPositiveDefinite("conjugate gradients met non-positive curvature")
            if status != 0:
                raise SolverError(f"conjugate gradients ({method}) did not converge in {iterations} "
                                  f"iterations; try linear_solver = \"lu\" or a smaller dt")
            return u
        A = J.tocsr()
        M = self._preconditioner(J, A, method)
        iterations = 0

        def count(_):
            nonlocal iterations
            iterations += 1

        u, info = spla.cg(A, b, rtol=max(rtol, self.settings.cg_rtol), maxiter=self.settings.cg_max_iterations,
                          M=M, callback=count)
        self.stats.linear_iterations += iterations
        if info != 0:
            raise SolverError(f"conjugate gradients ({method}) did not converge in {iterations} "
                              f"iterations; try linear_solver = \"lu\" or a smaller dt")
        return u

    def _factored_solve(self, J: sp.bsr_matrix, b: np.ndarray, rtol: float) -> np.ndarray:
        """Solve with a factorisation, reusing an earlier one: it preconditions GMRES on the current J,
        which then converges in a few iterations while the Jacobian changes slowly; past
        ``reuse_max_iterations`` the current J is factorised."""
        A = J.tocsr()
        limit = self.settings.reuse_max_iterations
        if limit is None:
            limit = 0 if self.method == "pardiso" else 8
        if self._factor is not None and limit > 0:
            iterations = 0

            def count(_):
                nonlocal iterations
                iterations += 1

            M = spla.LinearOperator(A.shape, matvec=self._factor, dtype=float)
            u, info = spla.gmres(A, b, rtol=rtol, restart=limit, maxiter=1, M=M,
                                 callback=count, callback_type="pr_norm")
            self.stats.linear_iterations += iterations
            if info == 0:
                return u
        self.stats.factorizations += 1
        if self.method == "pardiso":
            if getattr(self, "_pardiso", None) is None:
                self._pardiso = PardisoFactor(self.mode)
            self._factor = self._pardiso.factor(A)
        else:
            self._factor = superlu_factor(A)
        return self._factor(b)

    def _preconditioner(self, J, A, method):
        if method in ("cg", "cg_jacobi"):
            d = A.diagonal()
            return spla.LinearOperator(A.shape, matvec=lambda r: r / d)
        if method == "cg_block_jacobi":
            dim = self.system.dim
            blocks = J.data[self.assembler.diag_pos]
            inv = np.linalg.inv(blocks)
            return spla.LinearOperator(A.shape, matvec=lambda r: np.einsum(
                "nab,nb->na", inv, r.reshape(-1, dim)).ravel())
        import pyamg  # cg_amg
        ml = pyamg.smoothed_aggregation_solver(A, B=np.kron(np.ones((A.shape[0] // self.system.dim, 1)),
                                                              np.eye(self.system.dim)), max_coarse=500)
        return ml.aspreconditioner(cycle="V")

    # ---- the residual, and the choice of method ---------------------------------------------------------
    def residual(self, u, ub, c, xb, alpha, t):
        """R(u) = M (u - u_b) - c F(x_b + alpha u, u, t) on the free particles."""
        x = xb + alpha * u if alpha != 0.0 else xb
        R = self.system.force(x, u, t)
        R *= -c
        R += self._mass_column * (u - ub)
        return R[self._rows]

    def solve(self, ub, c, xb, alpha, t, guess=None) -> np.ndarray:
        """The u with R(u) = 0 (see the module docstring), starting Newton from ``guess`` (default u_b)."""
        with self._serial_openblas():
            if self.settings.nonlinear_solver == "local_global" and not self._affine(alpha):
                return self._local_global(ub, c, xb, alpha, t, guess)
            return self._newton(ub, c, xb, alpha, t, guess)

    def _affine(self, alpha) -> bool:
        """R is affine in u (the mixed methods' solves): Newton's one linear solve is the exact answer."""
        return alpha == 0.0 and self.system.linear_in_v

    # ---- local/global iterations ------------------------------------------------------------------------
    def _bound_terms(self):
        """The forces' Hessian bounds on the free particles: (rows, cols, wx, wv) in free numbering."""
        fidx = np.full(self.system.n, -1, dtype=np.int64)
        fidx[self._free] = np.arange(len(self._free))
        terms = []
        for f in self.system.forces:
            try:
                rows, cols, wx, wv = f.hessian_bound()
            except NotImplementedError:
                raise SceneError(f"force {type(f).__name__} has no constant Hessian bound (hessian_bound), which "
                                 f"nonlinear_solver = \"local_global\" needs; use \"newton\"",
                                 key=self.system.key_of(f)) from None
            r, q = fidx[np.asarray(rows, dtype=np.int64)], fidx[np.asarray(cols, dtype=np.int64)]
            keep = (r >= 0) & (q >= 0)  # a pinned partner's coupling is known: only the diagonal stays
            for w, which in ((wx, "x"), (wv, "v")):
                if w is not None:
                    terms.append((which, r[keep], q[keep], np.broadcast_to(np.asarray(w, float), r.shape)[keep]))
        return terms

    def _bound_solver(self, c, alpha):
        """The factorised A = M + c W_v + c alpha W_x for this step length (kept per (c, alpha): a step that
        lands on a frame differs from dt by round-off and reuses dt's: A only preconditions)."""
        for (c0, a0), solver in self._bounds.items():
            if abs(c - c0) <= 1e-6 * c0 and abs(alpha - a0) <= 1e-6 * max(a0, 1e-300):
                return solver
        from cholespy import CholeskySolverD, MatrixType
        nf = len(self._free)
        rows, cols, vals = [np.arange(nf)], [np.arange(nf)], [self.system.mass[self._free]]
        for which, r, q, w in self._bound_parts:
            rows.append(r)
            cols.append(q)
            vals.append((c if which == "v" else c * alpha) * w)
        A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(nf, nf))
        A.sum_duplicates()
        A.sort_indices()
        chol = CholeskySolverD(nf, A.indptr.astype(np.int32), A.indices.astype(np.int32),
                               np.ascontiguousarray(A.data), MatrixType.CSR)
        self.stats.factorizations += 1
        if len(self._bounds) >= 8:  # step halvings make a few lengths; keep the newest
            self._bounds.pop(next(iter(self._bounds)))
        self._bounds[(c, alpha)] = chol
        return chol

    def _local_global(self, ub, c, xb, alpha, t, guess):
        """local_global_iterations iterations from ``guess``, fewer once |R| <= newton_rtol times the
        residual's scale. With local_global_history = 0 each is the plain step u <- u - A^-1 R(u); with m > 0
        the direction is L-BFGS's over the last m steps with A^-1 as its initial inverse Hessian (Liu,
        Bouaziz and Kavan 2017), the same cost per iteration: a direction that overshoots the minimum along
        it (the slope d . R at its end above half the start's, so the potential may not fall) is cut back to
        the secant estimate of that minimum."""
        system, s = self.system, self.settings
        u = (ub if guess is None else guess).copy()
        u[~system.free] = ub[~system.free]
        if self.assembler.nf == 0:
            return u
        chol = self._bound_solver(c, alpha)
        R = self.residual(u, ub, c, xb, alpha, t)
        target = s.newton_rtol * self._scale(u, ub, c, xb, alpha, t)
        history = collections.deque(maxlen=s.local_global_history)  # (s, y, 1 / y.s) of the last steps
        for _ in range(s.local_global_iterations):
            if float(np.linalg.norm(R)) <= target:
                break
            d = _lbfgs_direction(R, history, chol)
            slope = float(np.vdot(d, R))
            if slope >= 0.0:  # not a descent direction: the plain step, and the history starts again
                history.clear()
                d = _lbfgs_direction(R, history, chol)
                slope = float(np.vdot(d, R))
            trial = u.copy()
            trial[self._rows] += d
            R1 = self.residual(trial, ub, c, xb, alpha, t)
            self.stats.local_global_iterations += 1
            self.stats.linear_solves += 1
            if history.maxlen:
                end = float(np.vdot(d, R1))
                if end > -0.5 * slope and np.isfinite(end):
                    d = d * (slope / (slope - end))
                    trial = u.copy()
                    trial[self._rows] += d
                    R1 = self.residual(trial, ub, c, xb, alpha, t)
                step, change = d, R1 - R
                curvature = float(np.vdot(step, change))
                if curvature > 1e-12 * float(np.linalg.norm(step) * np.linalg.norm(change)):
                    history.append((step, change, 1.0 / curvature))
            u, R = trial, R1
            if not np.all(np.isfinite(R)):
                raise SolverError(f"local/global iterations diverged (non-finite residual) at t = {t:.6g} s; "
                                  f"reduce dt")
        self.last_residuals = [float(np.linalg.norm(R))]
        return u

    # ---- Newton ------------------------------------------------------------------------------------------
    def _newton(self, ub, c, xb, alpha, t, guess):
        system, s = self.system, self.settings
        u = (ub if guess is None else guess).copy()
        u[~system.free] = ub[~system.free]
        if self.assembler.nf == 0:
            return u
        dim = system.dim
        affine = self._affine(alpha)
        R = self.residual(u, ub, c, xb, alpha, t)
        scale = self._scale(u, ub, c, xb, alpha, t)
        norms = [float(np.linalg.norm(R))]
        # round-off floor of R = M (u - u_b) - c F: a few ulps of the momenta it subtracts
        floor = 64.0 * np.finfo(float).eps * float(np.linalg.norm(system.mass[self._free, None]
                                                                  * (np.abs(u) + np.abs(ub))[self._free]))
        fixed = s.newton_fixed_iterations
        limit = s.newton_max_iterations if fixed is None else fixed
        for k in range(limit + 1):
            if norms[-1] <= s.newton_rtol * scale + floor or k == fixed:  # a fixed count stops here, no error
                break
            if k == limit:
                raise SolverError(
                    f"Newton did not converge in {k} iterations at t = {t:.6g} s (relative residual "
                    f"{norms[-1] / scale:.3g}, wanted {s.newton_rtol:g}); reduce dt or raise newton_max_iterations")
            x = xb + alpha * u if alpha != 0.0 else xb
            J = self.assembler.jacobian(x, u, t, c, alpha, self.mode)
            du = np.zeros_like(u)
            # inexact Newton (Eisenstat-Walker-like forcing): a loose linear tolerance far from the solution,
            # tight near it; the affine fast path solves exactly to Newton's own acceptance test
            target = s.newton_rtol * scale + floor
            rtol = min(0.5, max(1e-14, 0.5 * target / norms[-1])) if affine else \
                min(1e-2, max(1e-10, 0.1 * norms[-1] / scale))
            try:
                method = self.affine_method if affine else None
                try:
                    du[self._free] = self._linear_solve(J, -R.ravel(), rtol, method).reshape(-1, dim)
                except SolverError:
                    if method in (None, self.method):
                        raise
                    self.affine_method = self.method  # CG failed: factorise from now on (the try stays counted)
                    du[self._free] = self._linear_solve(J, -R.ravel(), rtol).reshape(-1, dim)
            except NotPositiveDefinite:
                # compressed springs made J indefinite: the definiteness fix, for this iteration
                self.stats.definite_fallbacks += 1
                J = self.assembler.jacobian(x, u, t, c, alpha, "definite")
                du[self._free] = self._linear_solve(J, -R.ravel(), rtol).reshape(-1, dim)
            if affine:  # R is affine in u and J exact: one solve is the answer
                u += du
                break
            self.stats.newton_iterations += 1
            u, R = self._line_search(u, du, R, norms[-1], ub, c, xb, alpha, t)
            norms.append(float(np.linalg.norm(R)))
            if not math.isfinite(norms[-1]):
                raise SolverError(f"Newton diverged (non-finite residual) at t = {t:.6g} s; reduce dt")
            if len(norms) > 2 * STALL_WINDOW and norms[-1] > STALL_RATIO * norms[-1 - STALL_WINDOW] \
                    and norms[-1] > STALL_FLOOR * (s.newton_rtol * scale + floor):
                raise SolverError(f"Newton stalled at t = {t:.6g} s (relative residual {norms[-1] / scale:.3g} "
                                  f"after {k + 1} iterations, wanted {s.newton_rtol:g}); reduce dt")
            self.last_residuals = norms  # kept per iteration: a failure's history stays inspectable
        self.last_residuals = norms
        return u

    def _scale(self, u, ub, c, xb, alpha, t) -> float:
        """What the residual is measured against: c sum_f |F_f| (each force on its own, so the scale does not
        vanish when forces balance at equilibrium) plus |M (u - u_b)|."""
        x = xb + alpha * u if alpha != 0.0 else xb
        total = float(np.linalg.norm(self.system.mass[self._free, None] * (u - ub)[self._free]))
        out = np.zeros_like(u)
        for f in self.system.forces:
            out[...] = 0.0
            f.add_forces(x, u, t, out)
            total += c * float(np.linalg.norm(out[self._free]))
        return max(total, 1e-300)

    def _line_search(self, u, du, R, norm, ub, c, xb, alpha, t, halvings=12):
        """Step length along the Newton direction d.

        Exact Jacobian: d is a descent direction of |R|^2 (grad . d = -2 |R|^2), so backtrack (Armijo) on
        |R| from the full step. Symmetric or definite Jacobian: R is, up to the x-dependence of damping,
        the gradient of the incremental potential Phi of the method and d (an SPD system's solution) a
        descent direction of Phi, so take the step where g(s) = d . R(u + s d) changes sign, the 1-D minimum
        of Phi. Near the solution both take the full step and Newton stays quadratic. The exact Newton
        direction need not descend Phi (d . R >= 0: the damping's x-dependence, large after an impact made
        the velocities jump); then no step along it lowers Phi, and the search backtracks on |R| instead."""
        d = du[self._free]
        slope = float(np.vdot(d, R))  # of Phi along d at the start
        trial = u + du
        R1 = self.residual(trial, ub, c, xb, alpha, t)
        if self.mode == "exact" and (self.settings.line_search == "residual" or slope >= 0.0):
            step = 1.0
            for _ in range(halvings):
                if float(np.linalg.norm(R1)) <= (1.0 - 1e-4 * step) * norm:
                    return trial, R1
                step *= 0.5
                trial = u + step * du
                R1 = self.residual(trial, ub, c, xb, alpha, t)
            return trial, R1
        if float(np.vdot(d, R1)) <= -CURVATURE * slope:
            return trial, R1
        lo, hi = 0.0, 1.0
        for _ in range(halvings):
            mid = 0.5 * (lo + hi)
            if float(np.vdot(d, self.residual(u + mid * du, ub, c, xb, alpha, t))) <= 0.0:
                lo = mid
            else:
                hi = mid
        step = lo if lo > 0.0 else 0.5 * hi
        return u + step * du, self.residual(u + step * du, ub, c, xb, alpha, t)


def _lbfgs_direction(R, history, chol):
    """-H R by L-BFGS's two-loop recursion over ``history`` (s, y, 1/(y.s)), H0 = A^-1 (``chol``)."""
    q = -R
    alphas = []
    for s_, y_, rho in reversed(history):
        a = rho * float(np.vdot(s_, q))
        alphas.append(a)
        q = q - a * y_
    z = np.empty_like(R)
    chol.solve(np.ascontiguousarray(q), z)
    for (s_, y_, rho), a in zip(history, reversed(alphas)):
        z += (a - rho * float(np.vdot(y_, z))) * s_
    return z


class PardisoFactor:
    """MKL PARDISO (pypardiso) with the symbolic analysis (phase 11: METIS ordering, the factor's pattern)
    done once per sparsity pattern, and per matrix only the numeric factorisation (phase 22): the Jacobian's
    pattern never changes, and the analysis costs as much as a factorisation. The exact Jacobian takes the
    general factorisation (matrix type 11), a symmetric one the symmetric indefinite LDL^T (-2, upper
    triangle), the definite one Cholesky (2: bench/factor.py, n=64, 62 ms against 88 with -2). A matrix
    that Cholesky finds not positive definite after all (forces other than springs, such as mutual gravity,
    are not made definite) switches the factor to -2 for good."""

    TYPES = {"exact": 11, "symmetric": -2, "definite": 2}

    def __init__(self, mode: str):
        _point_pypardiso_at_mkl()
        self.mtype = self.TYPES[mode]
        self._new_solver()
        self.A = None
        self.analyses = 0

    def _new_solver(self):
        import pypardiso
        self.solver = pypardiso.PyPardisoSolver()
        self.solver.set_matrix_type(self.mtype)
        self.pattern = None

    def factor(self, A: sp.csr_matrix):
        if self.mtype != 11:  # A is the caller's fresh CSR of this Jacobian: kept for the solves, not copied
            A = sp.triu(A, format="csr")
        A.sort_indices()
        b = np.zeros(A.shape[0])
        if self.pattern is None or not (np.array_equal(self.pattern[0], A.indptr)
                                        and np.array_equal(self.pattern[1], A.indices)):
            self.solver._check_A(A)  # sets the CSR flag; no empty rows
            self.solver.set_phase(11)
            self.solver._call_pardiso(A, b)
            # no iterative refinement in the solves (MKL's default is two): each step is a solve and a
            # product, n=64 hang Jacobian 29 ms -> 11 ms per solve, relative residual 3e-11 -> 5e-11
            self.solver.iparm[7] = 0
            self.pattern = (A.indptr.copy(), A.indices.copy())
            self.analyses += 1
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

    def solve(self, r: np.ndarray) -> np.ndarray:
        self.solver.set_phase(33)
        return self.solver._call_pardiso(self.A, np.ascontiguousarray(r, dtype=float))


def _point_pypardiso_at_mkl() -> None:
    """Set MKL up before pypardiso loads it. pypardiso looks for libmkl_rt by globbing the whole
    environment (about 2 s here, at its import and for every solver) unless PYPARDISO_MKL_RT names it:
    name it from the mkl wheel's file list, at once."""
    if os.environ.get("PYPARDISO_MKL_RT"):
        return
    from importlib.metadata import PackageNotFoundError, files
    try:
        found = [f for f in files("mkl") or () if f.name.startswith("libmkl_rt.so") or f.name == "mkl_rt.2.dll"]
    except PackageNotFoundError:
        return
    if found:
        os.environ["PYPARDISO_MKL_RT"] = str(min(found, key=lambda f: len(f.name)).locate())


def superlu_factor(A: sp.csr_matrix):
    """SuperLU of a structurally symmetric matrix: the minimum-degree ordering of A + A^T with pivots
    preferred on the diagonal (SymmetricMode), about 3 times faster than the default COLAMD here."""
    lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                   options={"SymmetricMode": True})
    return lu.solve


@functools.cache
def _serial_openblas():
    """A context factory that runs OpenBLAS on one thread. Its threads spin after each vector product and, on
    a 2-core machine, take a core from PARDISO's factorisation in between (bench/factor.py: the n=64 hang
    Jacobian 138 ms with OpenBLAS threaded, 75 ms on one thread). The libraries are looked up once per
    process; entering and leaving costs about 35 us."""
    from threadpoolctl import ThreadpoolController
    pools = ThreadpoolController().select(internal_api="openblas")
    return lambda: pools.limit(limits=1)


def _has_pardiso() -> bool:
    _point_pypardiso_at_mkl()  # before the import: importing pypardiso makes a solver, which searches
    try:
        import pypardiso  # noqa: F401  (optional: pip install inertia[pardiso])
    except ImportError:
        return False
    return True


def _cholesky_solve(J: sp.bsr_matrix, b: np.ndarray) -> np.ndarray:
    """Sparse Cholesky (CHOLMOD through cholespy) of the symmetric positive definite J."""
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
