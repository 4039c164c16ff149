"""The implicit solver a bound integrator owns: the linear strategy chosen once, then Newton or local/global
iterations on each ImplicitProblem."""
from __future__ import annotations

import numpy as np

from ..stats import StepStats
from .assembly import Assembler
from .linear import make_linear_solver, resolve_linear_solver
from .friction import SolveFriction
from .hold import ContactHold
from .local_global import LocalGlobal
from .newton import Newton
from .problem import ImplicitProblem, Residual
from .settings import SolveSettings


class ImplicitSolver:
    """Solves R(u) = 0 (an ``ImplicitProblem``) for one system, counting into ``stats``.

    ``linear_solver = "auto"`` takes PARDISO when installed, else SuperLU; ``jacobian = "auto"`` the exact
    Jacobian for the factorisations (true Newton, quadratic), the symmetric one for CG, and the definite one
    when Newton stops after a fixed count (its step then always descends the incremental potential).

    Args:
        system: The particle system.
        settings: The solve's settings (default ``SolveSettings()``).
        stats: The step statistics counted into (default a new ``StepStats``).
    """

    def __init__(self, system, settings: SolveSettings | None = None, stats: StepStats | None = None):
        self.system = system
        self.settings = settings = settings or SolveSettings()
        self.stats = stats if stats is not None else StepStats()
        self.assembler = Assembler(system)
        self.residual = Residual(system, self.stats)
        name = resolve_linear_solver(settings.linear_solver)
        mode = settings.jacobian
        if mode == "auto":
            mode = "definite" if settings.newton_fixed_iterations is not None else \
                "exact" if name in ("lu", "pardiso") else "symmetric"
        self.mode = mode
        self.linear = make_linear_solver(name, mode, settings, self.stats, self.assembler)
        #: the contacts held inside the solve (contact_in_solve), set at each step's start by ``begin_step``
        self.hold = ContactHold(system, self.residual.free, enabled=settings.contact_in_solve)
        if settings.friction_in_solve:  # one term, in the residual and in its Jacobian
            self.assembler.friction = self.residual.friction = SolveFriction(system, self.residual.free)
        self.newton = Newton(self.residual, self.assembler, self.linear, settings, self.stats, mode,
                             system.linear_in_v, self.hold)
        self.local_global = LocalGlobal(self.residual, settings, self.stats, self.hold) \
            if settings.nonlinear_solver == "local_global" else None

    def begin_step(self, x: np.ndarray, t: float, contact_force: np.ndarray | None = None) -> None:
        """The step starting at positions ``x`` (m), shape (N, dim), and time ``t`` (s) begins, after a step
        whose contact stage held particle i on collider k with normal force ``contact_force[i, k]`` (N; None:
        none): with contact_in_solve, the particles touching a collider there are the solves' candidate
        contacts; with friction_in_solve, those held and still touching are the friction term's."""
        if self.hold.enabled:
            self.hold.begin(x, t)
        if self.residual.friction is not None:
            self.residual.friction.begin(x, t, contact_force)

    @property
    def frictionless(self) -> np.ndarray:
        """The (particle, collider index) pairs whose contact friction the step's solves applied, shape (k, 2)
        (friction_in_solve; none otherwise): the contact stage applies none there (``StepPath.frictionless``)."""
        friction = self.residual.friction
        return np.zeros((0, 2), np.int64) if friction is None else friction.pairs

    @property
    def chord(self) -> np.ndarray:
        """The particles (indices) whose step the step's last solve kept on the chord x0 -> x1, on or above a
        collider's tangent plane (contact_in_solve's candidates but the touching held ones, where the solve's
        position is x0 + alpha u; empty otherwise): the contact stage follows them along the chord
        (``StepPath.chord``, inertia.solve.hold)."""
        return self.hold.chord

    def memory(self) -> dict:
        """What the solver carries from one step to the next (its warm starts), for a checkpoint: flat, of
        scalars and arrays. Caches that are functions of the system alone (the Jacobian's pattern, PARDISO's
        symbolic analysis) are rebuilt instead."""
        out = self.newton.memory()
        if self.local_global is not None:
            out.update(self.local_global.memory())
        return out

    def restore(self, memory: dict) -> None:
        """Take up ``memory``'s warm starts again (counted in no statistic)."""
        counts = self.stats.copy()
        self.newton.restore(memory)
        if self.local_global is not None:
            self.local_global.restore(memory)
        self.stats.__dict__.update(counts.__dict__)

    def solve(self, problem: ImplicitProblem, guess: np.ndarray | None = None, output: bool = False) -> np.ndarray:
        """The u with R(u) = 0.

        Args:
            problem: The implicit problem.
            guess: The first iterate, new velocities (m/s), shape (N, dim) (default u_b).
            output: A solve made only to report a state, counted as ``output_linear_solves``.

        Returns:
            The new velocities u (m/s), shape (N, dim).
        """
        with self.linear.context():
            if self.local_global is not None and not self.newton.affine(problem):
                return self.local_global.solve(problem, guess, output)
            return self.newton.solve(problem, guess, output)
