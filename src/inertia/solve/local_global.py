"""Local/global iterations for the implicit problem (projective dynamics as a preconditioned fixed point).

For alpha > 0, u <- u - A^-1 R(u) with the constant matrix A = M + c W_v + c alpha W_x built from each
force's Hessian bound (springs: k = K/L and their damping coefficient per spring on the particle graph),
factorised once per step length and shared by the three coordinates (Liu et al. 2013). A bounds the
symmetric Jacobian from above, so every plain iteration lowers the method's incremental potential (up to
along-spring damping's dependence on the spring's direction, which the bound leaves out); L-BFGS directions
on top (Liu, Bouaziz and Kavan 2017) converge far faster. Unconverged, the step is more damped than the
converged method."""
from __future__ import annotations

import collections

import numpy as np
import scipy.sparse as sp

from ..errors import SceneError
from .problem import ImplicitProblem
from .settings import SolverError

#: factorised bounds kept (step halvings make a few step lengths); the oldest goes first
BOUNDS_KEPT = 8


class LocalGlobal:
    """local_global_iterations iterations per solve (module docstring), fewer once |R| <= newton_rtol times
    the residual's scale."""

    def __init__(self, residual, settings, stats):
        self.residual, self.settings, self.stats = residual, settings, stats
        self.system = residual.system
        self._bounds = {}  # (c, alpha) -> the factorised bound A: a cache, a function of the step length
        self._parts = self._bound_terms()  # gathered once: a force without a bound fails here, before the run
        self.last_residuals: list[float] = []

    def _bound_terms(self):
        """The forces' Hessian bounds on the free particles: (which, rows, cols, weights) in free numbering."""
        free = self.residual.free
        fidx = np.full(self.system.n, -1, dtype=np.int64)
        fidx[free] = np.arange(len(free))
        terms = []
        for f in self.system.forces:
            if f.treated_explicitly:  # constant in the solve: nothing to bound
                continue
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

    def bound_solver(self, c: float, alpha: float):
        """The factorised A = M + c W_v + c alpha W_x for this step length (kept per (c, alpha): a step that
        lands on a frame differs from dt by round-off and reuses dt's, since A only preconditions)."""
        for (c0, a0), solver in self._bounds.items():
            if abs(c - c0) <= 1e-6 * c0 and abs(alpha - a0) <= 1e-6 * max(a0, 1e-300):
                return solver
        from cholespy import CholeskySolverD, MatrixType
        free = self.residual.free
        nf = len(free)
        rows, cols, vals = [np.arange(nf)], [np.arange(nf)], [self.system.mass[free]]
        for which, r, q, w in self._parts:
            rows.append(r)
            cols.append(q)
            vals.append((c if which == "v" else c * alpha) * w)
        A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(nf, nf))
        A.sum_duplicates()
        A.sort_indices()
        chol = CholeskySolverD(nf, A.indptr.astype(np.int32), A.indices.astype(np.int32),
                               np.ascontiguousarray(A.data), MatrixType.CSR)
        self.stats.factorizations += 1
        if len(self._bounds) >= BOUNDS_KEPT:
            self._bounds.pop(next(iter(self._bounds)))
        self._bounds[(c, alpha)] = chol
        return chol

    def memory(self) -> dict:
        """The step lengths whose bounds are factorised, oldest first: which one a nearby length reuses
        depends on them."""
        keys = list(self._bounds)
        return {"bound_c": np.array([c for c, _ in keys]), "bound_alpha": np.array([a for _, a in keys])}

    def restore(self, memory: dict) -> None:
        for c, alpha in zip(memory.get("bound_c", ()), memory.get("bound_alpha", ())):
            self.bound_solver(float(c), float(alpha))

    def solve(self, p: ImplicitProblem, guess, output: bool = False) -> np.ndarray:
        """With local_global_history = 0 each iteration is the plain step u <- u - A^-1 R(u); with m > 0 the
        direction is L-BFGS's over the last m steps with A^-1 as its initial inverse Hessian, the same cost
        per iteration: a direction that overshoots the minimum along it (the slope d . R at its end above half
        the start's, so the potential may not fall) is cut back to the secant estimate of that minimum."""
        residual, s = self.residual, self.settings
        u = residual.start(p, guess)
        if len(residual.free) == 0:
            return u
        rows = residual.rows
        chol = self.bound_solver(p.c, p.alpha)
        R = residual(p, u)
        target = s.newton_rtol * residual.scale(p, u)
        history = collections.deque(maxlen=s.local_global_history)  # (s, y, 1 / y.s) of the last steps
        for _ in range(s.local_global_iterations):
            if float(np.linalg.norm(R)) <= target:
                break
            d = lbfgs_direction(R, history, chol)
            slope = float(np.vdot(d, R))
            if slope >= 0.0:  # not a descent direction: the plain step, and the history starts again
                history.clear()
                d = lbfgs_direction(R, history, chol)
                slope = float(np.vdot(d, R))
            trial = u.copy()
            trial[rows] += d
            R1 = residual(p, trial)
            self.stats.local_global_iterations += 1
            self.stats.count_linear_solve(output)
            if history.maxlen:
                end = float(np.vdot(d, R1))
                if end > -0.5 * slope and np.isfinite(end):
                    d = d * (slope / (slope - end))
                    trial = u.copy()
                    trial[rows] += d
                    R1 = residual(p, trial)
                step, change = d, R1 - R
                curvature = float(np.vdot(step, change))
                if curvature > 1e-12 * float(np.linalg.norm(step) * np.linalg.norm(change)):
                    history.append((step, change, 1.0 / curvature))
            u, R = trial, R1
            if not np.all(np.isfinite(R)):
                raise SolverError(f"local/global iterations diverged (non-finite residual) at t = {p.t:.6g} s; "
                                  f"reduce dt")
        self.last_residuals = [float(np.linalg.norm(R))]
        return u


def lbfgs_direction(R, history, chol):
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
