"""What the contact stage sees of a step: its two ends (``StepPath``) and, where the method computed them in its
own update, the step's broad-phase bounds (``StepBounds``); the stepping contract is inertia.integrators.base's."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StepBounds:
    """The broad-phase bounds of the step from (x0, v0) to (x1, v1) over h, computed by the method: the box
    [lo, hi] of the x0 rows and the largest reach (m), the numbers of ``colliders._kernels.step_bounds``, and the
    sum of |v1|'s entries (m/s, for the run's divergence test); they hold for those very arrays and that h only."""

    x0: np.ndarray
    v0: np.ndarray
    x1: np.ndarray
    v1: np.ndarray
    h: float
    lo: np.ndarray
    hi: np.ndarray
    reach: float
    v1_abs_sum: float

    def of(self, x0, v0, x1, v1, h) -> bool:
        """Whether these are the bounds of the step through these arrays over h."""
        return x0 is self.x0 and v0 is self.v0 and x1 is self.x1 and v1 is self.v1 and h == self.h


@dataclass(frozen=True)
class StepPath:
    """A step's ends as the contact stage sees them: positions x0, x1 and velocities v0, v1, where v0 is the
    velocity at t - lag0 and v1 at t + h - lag1 (a staggered method's half-step velocities lag); ``bounds``:
    the step's broad-phase bounds where the method computed them (None: the stage computes them); ``chord``:
    the particles whose path is the line x0 -> x1 (``ImplicitSolver.chord``; None: none); ``frictionless``:
    the (particle, collider index) pairs, shape (k, 2), whose contact friction the solve applied, which the
    stage applies none to (``ImplicitSolver.frictionless``; None: none)."""

    x0: np.ndarray
    v0: np.ndarray
    x1: np.ndarray
    v1: np.ndarray
    lag0: float = 0.0
    lag1: float = 0.0
    bounds: StepBounds | None = None
    chord: np.ndarray | None = None
    frictionless: np.ndarray | None = None
