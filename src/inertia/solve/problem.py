"""The implicit problem every implicit and mixed method reduces its step to, as a value.

    find u:   R(u) = M (u - u_b) - c F(x_b + alpha u, u, t) = 0,        x = x_b + alpha u

u is the new velocity; c and alpha are the method's weights (backward Euler c = alpha = h; trapezoidal
c = h/2, alpha = h/4; alpha = 0 for the mixed methods, explicit in position). A force that is
``treated_explicitly`` enters F at the problem's predictor x_b + alpha u_b, held fixed while u is solved for
(with alpha = 0 and a force of x alone, that is its exact value). With ``friction_in_solve`` R also holds the
friction impulses of the step's resting contacts (inertia.solve.friction)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ImplicitProblem:
    """R(u) = M (u - u_base) - c F(x_base + alpha u, u, t) = 0 (module docstring)."""

    u_base: np.ndarray
    c: float
    x_base: np.ndarray
    alpha: float
    t: float
    #: declared by the method: x_base is the step's start and x_base + alpha u its end (backward Euler), so the
    #: particles the solve keeps on their bounds move along the chord between them (inertia.solve.hold)
    chord: bool = False

    def position(self, u: np.ndarray) -> np.ndarray:
        """x = x_base + alpha u (x_base itself when alpha = 0)."""
        return self.x_base + self.alpha * u if self.alpha != 0.0 else self.x_base


class Residual:
    """R(u) and its scale on the free particles of a system, each call counted as a force evaluation.

    Args:
        system: The particle system.
        stats: The step statistics (``force_evaluations`` counted).
    """

    def __init__(self, system, stats):
        self.system, self.stats = system, stats
        self.free = np.flatnonzero(system.free)
        # the free particles' rows: a slice when every particle is free (no copies in the iterations)
        self.rows = slice(None) if len(self.free) == system.n else self.free
        self._mass_column = system.mass[:, None]
        self.explicit = [f for f in system.forces if f.treated_explicitly]
        self.implicit = [f for f in system.forces if not f.treated_explicitly]
        self._held: tuple[ImplicitProblem, np.ndarray] | None = None
        #: the solve's friction term (inertia.solve.friction.SolveFriction), None without friction_in_solve
        self.friction = None

    def held(self, p: ImplicitProblem) -> np.ndarray:
        """The explicitly treated forces at the predictor x_b + alpha u_b of ``p``, evaluated once per problem."""
        if self._held is None or self._held[0] is not p:
            self._held = (p, self.system.force(p.position(p.u_base), p.u_base, p.t, forces=self.explicit))
        return self._held[1]

    def forces(self, p: ImplicitProblem, u: np.ndarray) -> np.ndarray:
        """F(x_b + alpha u, u, t) (N), the explicitly treated forces held at ``held``."""
        held = self.held(p).copy() if self.explicit else None
        return self.system.force(p.position(u), u, p.t, out=held, forces=self.implicit,
                                 accumulate=held is not None)

    def __call__(self, p: ImplicitProblem, u: np.ndarray) -> np.ndarray:
        """R(u) = M (u - u_b) - c F(x_b + alpha u, u, t) on the free particles."""
        self.stats.force_evaluations += 1
        R = self.forces(p, u)
        R *= -p.c
        R += self._mass_column * (u - p.u_base)
        R = R[self.rows]
        if self.friction is not None:
            self.friction.add(u, R, p.c)
        return R

    def scale(self, p: ImplicitProblem, u: np.ndarray) -> float:
        """What the residual is measured against: c sum_f |F_f| (each force on its own, so the scale does not
        vanish when forces balance at equilibrium) plus |M (u - u_b)|."""
        self.stats.force_evaluations += 1
        x = p.position(u)
        total = float(np.linalg.norm(self.system.mass[self.free, None] * (u - p.u_base)[self.free]))
        out = np.zeros_like(u)
        for f in self.implicit:
            out[...] = 0.0
            f.add_forces(x, u, p.t, out)
            total += p.c * float(np.linalg.norm(out[self.free]))
        if self.explicit:
            total += p.c * float(np.linalg.norm(self.held(p)[self.free]))
        return max(total, 1e-300)

    def start(self, p: ImplicitProblem, guess: np.ndarray | None) -> np.ndarray:
        """The first iterate: ``guess`` (default u_b) with the pinned particles' u_b."""
        u = (p.u_base if guess is None else guess).copy()
        u[~self.system.free] = p.u_base[~self.system.free]
        return u
