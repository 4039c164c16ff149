"""Newton's method on the implicit problem, with a globalising line search and inexact linear solves.

The Jacobian dR/du = M - c dF/dv - c alpha dF/dx is assembled on the free particles (pinned ones are
eliminated: their u is u_b). When alpha = 0 and every force is linear in v, R is affine in u and one
linear solve gives the exact answer: no Newton iteration (the mixed methods' fast path)."""
from __future__ import annotations

import math

import numpy as np

from .linear import JacobiCG
from .problem import ImplicitProblem
from .settings import NotPositiveDefinite, SolverError

#: Newton gives up (a local minimum of |R| or a buckling path: a shorter step is cheaper) when, past
#: 2 STALL_WINDOW iterations, |R| fell by less than STALL_RATIO over the last STALL_WINDOW while still
#: STALL_FLOOR times above the acceptance test (slow progress just above it is round-off)
STALL_WINDOW, STALL_RATIO, STALL_FLOOR = 4, 0.5, 100.0

#: the line search keeps the full step once the incremental potential's slope along it has fallen to this
#: fraction of its start (the Wolfe curvature condition), so round-off never shortens an exact full step
CURVATURE = 0.1


class Newton:
    """Newton iterations u <- u + s du, J du = -R (see the module docstring).

    Args:
        residual: The problem's ``Residual``.
        assembler: The ``Assembler`` of J.
        linear: The main linear-solver strategy.
        settings: The solve's ``SolveSettings``.
        stats: The step statistics counted into.
        mode: The Jacobian: ``"exact"``, ``"symmetric"`` or ``"definite"``.
        linear_in_v: Every force is linear in the velocities (R is then affine in u when alpha = 0).
        hold: The contacts held in the solve (a ContactHold, the identity without contact_in_solve; not in the
            affine solves).
    """

    def __init__(self, residual, assembler, linear, settings, stats, mode: str, linear_in_v: bool, hold):
        self.residual, self.assembler, self.linear = residual, assembler, linear
        self.hold = hold
        self.settings, self.stats, self.mode = settings, stats, mode
        self.linear_in_v = linear_in_v
        # the affine solves: M - c dF/dv of the damping laws is symmetric positive definite and well
        # conditioned, so with "auto" Jacobi CG beats a factorisation; if CG ever fails, factorise from then on
        self.affine_linear = JacobiCG(settings, stats, assembler) if settings.linear_solver == "auto" else linear
        self.last_residuals: list[float] = []  # |R| per iteration of the last solve, kept after a failure too

    def memory(self) -> dict:
        """What Newton carries between solves: whether the affine solves switched to the main strategy."""
        return {"affine_factorises": self.affine_linear is self.linear, **self.linear.memory()}

    def restore(self, memory: dict) -> None:
        """Take up ``memory``'s state again (and the linear strategy's)."""
        if memory.get("affine_factorises"):
            self.affine_linear = self.linear
        self.linear.restore(memory)

    def affine(self, p: ImplicitProblem) -> bool:
        """Whether R is affine in u (the mixed methods' solves): one linear solve is then the exact answer.

        Args:
            p: The implicit problem.

        Returns:
            True when alpha = 0, every force is linear in the velocities and no friction term acts.
        """
        friction = self.residual.friction
        return p.alpha == 0.0 and self.linear_in_v and (friction is None or friction.rows.size == 0)

    def solve(self, p: ImplicitProblem, guess, output: bool = False) -> np.ndarray:
        """The u with R(u) = 0, by Newton iterations with a line search.

        Args:
            p: The implicit problem.
            guess: The first iterate, velocities (m/s), shape (N, dim) (None: u_b).
            output: A solve made only to report a state, counted as ``output_linear_solves``.

        Returns:
            The new velocities u (m/s), shape (N, dim).
        """
        residual, s, stats = self.residual, self.settings, self.stats
        u = residual.start(p, guess)
        if self.assembler.nf == 0:
            return u
        free, dim = residual.free, self.assembler.dim
        affine = self.affine(p)
        hold = self.hold
        hold.start(u, p, active=not output and not affine)
        R = residual(p, u)
        hold.press(u, R)
        scale = residual.scale(p, u)
        G = hold.project(R)  # the residual on the free directions
        norms = [float(np.linalg.norm(G))]
        # round-off floor of R = M (u - u_b) - c F: a few ulps of the momenta it subtracts
        mass = residual.system.mass
        floor = 64.0 * np.finfo(float).eps * float(np.linalg.norm(mass[free, None]
                                                                  * (np.abs(u) + np.abs(p.u_base))[free]))
        fixed = s.newton_fixed_iterations
        limit = s.newton_max_iterations if fixed is None else fixed
        for k in range(limit + 1):
            if hold.release(R):
                G = hold.project(R)
                norms[-1] = float(np.linalg.norm(G))
            if norms[-1] <= s.newton_rtol * scale + floor or k == fixed:  # a fixed count stops here, no error
                break
            if k == limit:
                raise SolverError(
                    f"Newton did not converge in {k} iterations at t = {p.t:.6g} s (relative residual "
                    f"{norms[-1] / scale:.3g}, wanted {s.newton_rtol:g}); reduce dt or raise newton_max_iterations")
            x = p.position(u)
            J = self.assembler.jacobian(x, u, p.t, p.c, p.alpha, self.mode)
            J = hold.restrict(J)
            du = np.zeros_like(u)
            # inexact Newton (Eisenstat-Walker-like forcing): a loose linear tolerance far from the solution,
            # tight near it; the affine fast path solves exactly to Newton's own acceptance test
            target = s.newton_rtol * scale + floor
            rtol = min(0.5, max(1e-14, 0.5 * target / norms[-1])) if affine else \
                min(1e-2, max(1e-10, 0.1 * norms[-1] / scale))
            try:
                du[free] = self._linear_solve(J, -G.ravel(), rtol, affine, output).reshape(-1, dim)
            except NotPositiveDefinite:
                # compressed springs made J indefinite: the definiteness fix, for this iteration
                stats.definite_fallbacks += 1
                J = self.assembler.jacobian(x, u, p.t, p.c, p.alpha, "definite")
                J = hold.restrict(J)
                stats.count_linear_solve(output)
                du[free] = self.linear.solve(J, -G.ravel(), rtol).reshape(-1, dim)
            if affine:  # R is affine in u and J exact: one solve is the answer
                u += du
                break
            stats.newton_iterations += 1
            u, R = self._line_search(p, u, du, G, norms[-1])
            if hold.clamp(u):  # candidates the step moved into their surface
                R = residual(p, u)
            G = hold.project(R)
            norms.append(float(np.linalg.norm(G)))
            if not math.isfinite(norms[-1]):
                raise SolverError(f"Newton diverged (non-finite residual) at t = {p.t:.6g} s; reduce dt")
            if len(norms) > 2 * STALL_WINDOW and norms[-1] > STALL_RATIO * norms[-1 - STALL_WINDOW] \
                    and norms[-1] > STALL_FLOOR * (s.newton_rtol * scale + floor):
                raise SolverError(f"Newton stalled at t = {p.t:.6g} s (relative residual {norms[-1] / scale:.3g} "
                                  f"after {k + 1} iterations, wanted {s.newton_rtol:g}); reduce dt")
            self.last_residuals = norms
        self.last_residuals = norms
        return hold.finish(u, R)

    def _linear_solve(self, J, b, rtol, affine, output):
        """J du = b by the affine strategy (for affine problems) or the main one; each try is counted."""
        strategy = self.affine_linear if affine else self.linear
        self.stats.count_linear_solve(output)
        try:
            return strategy.solve(J, b, rtol)
        except SolverError:
            if strategy is self.linear:
                raise
            self.affine_linear = self.linear  # CG failed: factorise from now on
            self.stats.count_linear_solve(output)
            return self.linear.solve(J, b, rtol)

    def _line_search(self, p: ImplicitProblem, u, du, R, norm, halvings=12):
        """Step length along the Newton direction d.

        Exact Jacobian: d is a descent direction of |R|^2 (grad . d = -2 |R|^2), so backtrack (Armijo) on
        |R| from the full step. Symmetric or definite Jacobian: R is, up to the x-dependence of damping,
        the gradient of the incremental potential Phi of the method and d (an SPD system's solution) a
        descent direction of Phi, so take the step where g(s) = d . R(u + s d) changes sign, the 1-D minimum
        of Phi. Near the solution both take the full step and Newton stays quadratic. The exact Newton
        direction need not descend Phi (d . R >= 0: the damping's x-dependence, large after an impact made
        the velocities jump); then no step along it lowers Phi, and the search backtracks on |R| instead.
        R and |R| are those on the free directions of ``self.hold``, which d keeps to."""
        residual = self.residual
        d = du[residual.free]
        slope = float(np.vdot(d, R))  # of Phi along d at the start
        trial = u + du
        R1 = residual(p, trial)
        if self.mode == "exact" and (self.settings.line_search == "residual" or slope >= 0.0):
            step = 1.0
            for _ in range(halvings):
                if float(np.linalg.norm(self.hold.project(R1))) <= (1.0 - 1e-4 * step) * norm:
                    return trial, R1
                step *= 0.5
                trial = u + step * du
                R1 = residual(p, trial)
            return trial, R1
        if float(np.vdot(d, R1)) <= -CURVATURE * slope:
            return trial, R1
        lo, hi = 0.0, 1.0
        for _ in range(halvings):
            mid = 0.5 * (lo + hi)
            if float(np.vdot(d, residual(p, u + mid * du))) <= 0.0:
                lo = mid
            else:
                hi = mid
        step = lo if lo > 0.0 else 0.5 * hi
        return u + step * du, residual(p, u + step * du)
