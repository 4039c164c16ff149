"""Local/global iterations for the implicit problem (projective dynamics as a preconditioned fixed point).

For alpha > 0, u <- u - A^-1 R(u) with the constant matrix A = M + c W_v + c alpha W_x built from each
force's Hessian bound (springs: k = K/L and their damping coefficient per spring on the particle graph),
factorised once per step length and shared by the three coordinates (Liu et al. 2013). A bounds the
symmetric Jacobian from above, so every plain iteration lowers the method's incremental potential (up to
along-spring damping's dependence on the spring's direction, which the bound leaves out); L-BFGS directions
on top (Liu, Bouaziz and Kavan 2017) converge far faster. Unconverged, the step is more damped than the
converged method.

A only bounds each spring isotropically, so it is far too stiff across the springs (a taut cloth bent over
a sphere moves across its springs): those errors barely move. ``local_global_smoothing = s`` adds, after
each global step, s block-Jacobi sweeps u <- u - w D^-1 R(u) with D the diagonal 3 x 3 blocks of the
definite Jacobian at the solve's first global iterate (each particle's own stiffness, direction by
direction), a sweep kept only where it lowers |R| (unconstrained). The fixed point is still R(u) = 0.

With ``contact_in_solve`` (inertia.solve.hold) the solve is bound-constrained, n_i . u_i >= b_i per
candidate particle, and each iteration is a projected search: the L-BFGS direction d on the free directions
(the held particles' normal components removed from R, from d and from the history's pairs, a pair whose
projected curvature is not positive dropped), trial(a) = P(u + a d) with P putting every candidate past its
bound onto it, accepted on sufficient decrease of the incremental potential Phi (grad Phi = R), whose change
along the chord u -> trial is estimated by the trapezoid rule of R (exact on a quadratic Phi, and the test
the unconstrained secant cut makes: the slope at the end at most half the start's); otherwise a shortens to
the secant estimate of the minimum. The residual stays the one R. A sweep is projected like d, put on the
bounds by P and kept on the same sufficient decrease (not on |R| falling), the candidates P moved held."""
from __future__ import annotations

import collections

import numpy as np
import scipy.sparse as sp

from ..errors import SceneError
from ..forces.springs import Springs, spring_jacobian_blocks
from .problem import ImplicitProblem
from .settings import SolverError

#: factorised bounds kept (step halvings make a few step lengths); the oldest goes first
BOUNDS_KEPT = 8
#: the block-Jacobi sweeps' weight w: the diagonal blocks overestimate the step where neighbours pull alike
SMOOTHING_WEIGHT = 0.3
#: the constrained solve's sufficient decrease: Phi's estimated change at most this times its first-order
#: change (0.25 is the unconstrained secant cut's test), and the trial step lengths of one search
DECREASE, SEARCH_TRIALS = 0.25, 6
#: the friction term's stiffness relative to the bound's diagonal above which the solve's bound includes it
FRICTION_IN_BOUND = 0.1


class LocalGlobal:
    """``local_global_iterations`` iterations per solve (module docstring), fewer once |R| <= newton_rtol times the
    residual's scale.

    Args:
        residual: The problem's ``Residual``.
        settings: The solve's ``SolveSettings``.
        stats: The step statistics counted into.
    """

    def __init__(self, residual, settings, stats, hold):
        self.residual, self.settings, self.stats = residual, settings, stats
        self.hold = hold  # the ContactHold (inertia.solve.hold; the identity without contact_in_solve)
        self.system = residual.system
        self._bounds = {}  # (c, alpha) -> the factorised bound A: a cache, a function of the step length
        self._parts = self._bound_terms()  # gathered once: a force without a bound fails here, before the run
        #: |R| at the start of the last solve and after each of its updates, and what each update was
        #: ("start", "global", "sweep")
        self.last_residuals: list[float] = []
        self.last_kinds: list[str] = []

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

    def _bound(self, c: float, alpha: float):
        """(the factorised A = M + c W_v + c alpha W_x, its diagonal, A) for this step length (kept per
        (c, alpha): a step that lands on a frame differs from dt by round-off and reuses dt's, since A only
        preconditions)."""
        for (c0, a0), kept in self._bounds.items():
            if abs(c - c0) <= 1e-6 * c0 and abs(alpha - a0) <= 1e-6 * max(a0, 1e-300):
                return kept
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
        if len(self._bounds) >= BOUNDS_KEPT:
            self._bounds.pop(next(iter(self._bounds)))
        kept = self._bounds[(c, alpha)] = (self._factorise(A), A.diagonal(), A)
        return kept

    def _factorise(self, A):
        from cholespy import CholeskySolverD, MatrixType
        self.stats.factorizations += 1
        return CholeskySolverD(A.shape[0], A.indptr.astype(np.int32), A.indices.astype(np.int32),
                               np.ascontiguousarray(A.data), MatrixType.CSR)

    def _solver_for(self, p: ImplicitProblem):
        """The factorised bound of ``p``'s step length, with the friction term's largest stiffness
        (``SolveFriction.stiffness``) added on the diagonal where that is above FRICTION_IN_BOUND times A's own
        diagonal on some row (factorised for this solve only): A does not bound the friction, and a much
        stiffer friction than A makes the iterations overshoot."""
        chol, diagonal, A = self._bound(p.c, p.alpha)
        friction = self.residual.friction
        if friction is None or not friction.rows.size:
            return chol
        stiff = np.bincount(friction.rows, friction.stiffness(p.c), minlength=A.shape[0])
        if np.all(stiff <= FRICTION_IN_BOUND * diagonal):
            return chol
        bounded = (A + sp.diags(stiff, format="csr")).tocsr()
        bounded.sort_indices()  # the factorisation takes CSR with sorted column indices
        return self._factorise(bounded)

    def memory(self) -> dict:
        """The step lengths whose bounds are factorised, oldest first: which one a nearby length reuses
        depends on them."""
        keys = list(self._bounds)
        return {"bound_c": np.array([c for c, _ in keys]), "bound_alpha": np.array([a for _, a in keys])}

    def restore(self, memory: dict) -> None:
        """Factorise again the bounds of ``memory``'s step lengths, in their order."""
        for c, alpha in zip(memory.get("bound_c", ()), memory.get("bound_alpha", ())):
            self._bound(float(c), float(alpha))

    def solve(self, p: ImplicitProblem, guess, output: bool = False) -> np.ndarray:
        """The u with R(u) = 0, by local/global iterations.

        With local_global_history = 0 each iteration is the plain step u <- u - A^-1 R(u); with m > 0 the
        direction is L-BFGS's over the last m steps with A^-1 as its initial inverse Hessian, the same cost
        per iteration: a direction that overshoots the minimum along it (the slope d . R at its end above half
        the start's, so the potential may not fall) is cut back to the secant estimate of that minimum.
        ``p``, ``guess``, ``output`` and the result are as for ``Newton.solve``.
        """
        residual, s = self.residual, self.settings
        u = residual.start(p, guess)
        if len(residual.free) == 0:
            return u
        hold = self.hold
        hold.start(u, p, active=not output)
        chol = self._solver_for(p)
        R = residual(p, u)
        hold.press(u, R)
        G = hold.project(R)  # the residual on the free directions
        target = s.newton_rtol * residual.scale(p, u)
        if hold.active:  # the raw pairs, projected onto the held set's free directions (ProjectedPairs)
            step, history = self._projected_step, ProjectedPairs(s.local_global_history, hold)
        else:  # the L-BFGS pairs (s, y, 1 / y.s) of the last steps
            step, history = self._global_step, collections.deque(maxlen=s.local_global_history)
        smoother = None  # D^-1, made when the first global step has not converged
        norms, kinds = [float(np.linalg.norm(G))], ["start"]
        for _ in range(s.local_global_iterations):
            if hold.release(R):  # the history is kept: its directions are projected
                G = hold.project(R)
                norms[-1] = float(np.linalg.norm(G))
            if norms[-1] <= target:
                break
            result = step(p, u, R, G, history, chol, output)
            if result is None:  # no decrease even along the plain direction: u is as good as it gets
                break
            u, R, G = result
            norms.append(float(np.linalg.norm(G)))
            kinds.append("global")
            if not np.all(np.isfinite(R)):
                raise SolverError(f"local/global iterations diverged (non-finite residual) at t = {p.t:.6g} s; "
                                  f"reduce dt")
            for _ in range(s.local_global_smoothing):
                if norms[-1] <= target:
                    break
                if smoother is None:
                    smoother = inverse_diagonal_blocks(self.system, p, u, residual.free)
                sweep = SMOOTHING_WEIGHT * np.einsum("nij,nj->ni", smoother, G)
                result = self._projected_sweep(p, u, G, sweep) if hold.active else self._sweep(p, u, sweep, norms[-1])
                if result is None:
                    break
                u, R, G = result
                norms.append(float(np.linalg.norm(G)))
                kinds.append("sweep")
        self.last_residuals, self.last_kinds = norms, kinds
        return hold.finish(u, R)

    def _global_step(self, p, u, R, G, history, chol, output):
        """One unconstrained iteration (``solve``'s docstring): (u, R, G) after it; ``history`` holds
        (s, y, 1 / y.s)."""
        d = lbfgs_direction(G, history, chol)
        slope = float(np.vdot(d, G))
        if slope >= 0.0:  # not a descent direction: the plain step, and the history starts again
            history.clear()
            d = lbfgs_direction(G, history, chol)
            slope = float(np.vdot(d, G))
        trial = self._trial(u, d)
        R1 = self.residual(p, trial)
        G1 = self.hold.project(R1)
        self.stats.local_global_iterations += 1
        self.stats.count_linear_solve(output)
        if history.maxlen:
            end = float(np.vdot(d, G1))
            if end > -0.5 * slope and np.isfinite(end):
                d = d * (slope / (slope - end))
                trial = self._trial(u, d)
                R1 = self.residual(p, trial)
                G1 = self.hold.project(R1)
            step, change = d, G1 - G
            curvature = float(np.vdot(step, change))
            if curvature > 1e-12 * float(np.linalg.norm(step) * np.linalg.norm(change)):
                history.append((step, change, 1.0 / curvature))
        return trial, R1, G1

    def _trial(self, u, d):
        """u + d on the free rows."""
        trial = u.copy()
        trial[self.residual.rows] += d
        return trial

    def _sweep(self, p, u, sweep, norm):
        """One unconstrained block-Jacobi sweep u - ``sweep`` on the free rows: (u, R, G) after it, or None
        where it does not lower |R| below ``norm`` (NaN included)."""
        trial = u.copy()
        trial[self.residual.rows] -= sweep
        R1 = self.residual(p, trial)
        if not float(np.linalg.norm(R1)) < norm:
            return None
        return trial, R1, R1

    def _projected_sweep(self, p, u, G, sweep):
        """One block-Jacobi sweep of the bound-constrained solve: the sweep on the free directions, projected
        onto the bounds and accepted by the global steps' sufficient decrease (``_projected_trial``), the
        candidates it put on their bounds held: (u, R, G) after it, or None where it is not accepted."""
        trial, into, _, R1, G1, first, end = self._projected_trial(p, u, G, -self.hold.project(sweep))
        if not sufficient_decrease(first, end):
            return None
        if self.hold.take(into):
            G1 = self.hold.project(R1)
        return trial, R1, G1

    def _projected_trial(self, p, u, G, d):
        """trial = P(u + d) (P putting every candidate past its bound onto it, ``d`` on the free rows): (trial,
        the candidates P put on their bounds, step = trial - u on the free rows, R1 = R(trial), R1 on the held
        set's free directions G1, step . G, step . G1), the last two ``sufficient_decrease``'s test."""
        hold, residual = self.hold, self.residual
        trial = self._trial(u, d)
        into = hold.put_on(trial)
        step = (trial - u)[residual.rows]
        R1 = residual(p, trial)
        G1 = hold.project(R1)  # on the held set's free directions (a held particle's normal step is round-off only)
        return trial, into, step, R1, G1, float(np.vdot(step, G)), float(np.vdot(step, G1))

    def _projected_step(self, p, u, R, G, history, chol, output):
        """One iteration of the bound-constrained solve (module docstring): (u, R, G) after it.

        ``history`` (ProjectedPairs) holds the raw pairs (step, change of R) and gives them projected onto the
        current free directions for the direction. A search that finds no sufficient decrease leaves u as it
        is and clears the history (the next direction is the plain one), or returns None if the direction was
        the plain one already."""
        hold = self.hold
        pairs = history.pairs()
        self.stats.local_global_iterations += 1
        self.stats.count_linear_solve(output)
        d = hold.project(lbfgs_direction(G, pairs, chol))
        if pairs and not float(np.vdot(d, G)) < 0.0:  # not a descent direction: the plain one
            pairs = []
            history.clear()
            d = hold.project(lbfgs_direction(G, pairs, chol))
        a = 1.0
        for _ in range(SEARCH_TRIALS):
            trial, into, step, R1, G1, first, end = self._projected_trial(p, u, G, a * d)
            if sufficient_decrease(first, end):
                break
            if not (first < 0.0 and np.isfinite(end)):
                a *= 0.5
            else:  # the secant estimate of the minimum along the chord, kept within [0.1 a, 0.5 a]
                a *= min(0.5, max(0.1, first / (first - end)))
        else:
            if not pairs:
                return None
            history.clear()
            return u, R, G
        if hold.take(into):
            G1 = hold.project(R1)
        history.append(step, R1 - R)
        return trial, R1, G1


class ProjectedPairs:
    """The bound-constrained solve's L-BFGS memory: the raw pairs (step, change of R) of its last steps, and
    the same pairs projected onto the held set's free directions as (s, y, 1 / y.s), a pair whose projected
    curvature is not positive dropped; projected again only when the held set changes.

    Args:
        maxlen: The pairs kept (local_global_history); the oldest goes first.
        hold: The solve's ContactHold, whose held set projects.
    """

    def __init__(self, maxlen: int, hold):
        self.hold = hold
        self._raw = collections.deque(maxlen=maxlen)
        self._projected = collections.deque(maxlen=maxlen)  # aligned with _raw; None: a dropped pair
        self._held = None  # the held set _projected was made on (None: to be made again)

    def _project(self, s_, y_):
        """One raw pair projected: (s, y, 1 / y.s), or None where its projected curvature is not positive."""
        s_, y_ = self.hold.project(s_), self.hold.project(y_)
        curvature = float(np.vdot(s_, y_))
        if curvature > 1e-12 * float(np.linalg.norm(s_) * np.linalg.norm(y_)):
            return s_, y_, 1.0 / curvature
        return None

    def _current(self) -> bool:
        """Whether the projected pairs were made on the current held set."""
        return self._held is not None and np.array_equal(self._held, self.hold.held)

    def append(self, s_: np.ndarray, y_: np.ndarray) -> None:
        """The pair of a step taken (step on the free rows, m/s; change of R, kg m/s)."""
        if not self._raw.maxlen:
            return
        self._raw.append((s_, y_))
        if self._current():
            self._projected.append(self._project(s_, y_))
        else:
            self._held = None

    def clear(self) -> None:
        """No pairs: the next direction is the plain one."""
        self._raw.clear()
        self._projected.clear()
        self._held = None

    def pairs(self) -> list:
        """The kept pairs projected onto the current held set's free directions, oldest first."""
        if not self._current():
            self._projected.clear()
            self._projected.extend(self._project(s_, y_) for s_, y_ in self._raw)
            self._held = self.hold.held.copy()
        return [pair for pair in self._projected if pair is not None]


def sufficient_decrease(first: float, end: float) -> bool:
    """The bound-constrained solve's acceptance of a step along the chord u -> trial, ``first`` = step . G(u)
    and ``end`` = step . G(trial): the trapezoid estimate of Phi's change, (first + end) / 2, at most DECREASE
    times first (exact on a quadratic Phi; NaN fails)."""
    return first < 0.0 and end <= (1.0 - 2.0 * DECREASE) * -first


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


def inverse_diagonal_blocks(system, p: ImplicitProblem, u, free) -> np.ndarray:
    """(D_ii)^-1 on the free particles, D_ii = m_i I - c dF_i/dv_i - c alpha dF_i/dx_i.

    These are the diagonal blocks of the definite Jacobian (compressed springs keep their axial stiffness only,
    so each is positive definite).

    Args:
        system: The particle system.
        p: The implicit problem (its c, alpha, x_b and t).
        u: Velocities (m/s), shape (N, dim), at which the blocks are taken.
        free: The free particles' indices.

    Returns:
        The inverse blocks (1/kg), shape (free, dim, dim).
    """
    n, dim = system.n, system.dim
    x = p.position(u)
    D = np.zeros((n, dim * dim))
    D[:, ::dim + 1] = system.mass[:, None]
    for f in system.forces:
        if isinstance(f, Springs):  # the (i, i) and (j, j) blocks of each spring are its one block B
            i, j = f.pairs[:, 0], f.pairs[:, 1]
            jx, jv = spring_jacobian_blocks(x[i] - x[j], u[i] - u[j], f.K, f.L, f.D, f.simple, "definite")
            rows = np.concatenate([i, j])
            block = np.concatenate([-(p.c * p.alpha * jx + p.c * jv)] * 2)
        else:
            try:
                rows, cols, jx, jv = f.jacobian_blocks(x, u, p.t, "definite")
            except NotImplementedError:
                continue
            rows, keep = np.asarray(rows), np.asarray(rows) == np.asarray(cols)
            block = np.zeros((int(keep.sum()), dim, dim))
            if jx is not None:
                block -= p.c * p.alpha * jx[keep]
            if jv is not None:
                block -= p.c * jv[keep]
            rows = rows[keep]
        block = block.reshape(len(rows), dim * dim)
        for q in range(dim * dim):
            D[:, q] += np.bincount(rows, weights=block[:, q], minlength=n)
    return np.linalg.inv(D[free].reshape(-1, dim, dim))
