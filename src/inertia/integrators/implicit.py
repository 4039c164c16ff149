"""Implicit and mixed implicit/explicit methods. Every implicit update goes through the one shared solve
module (:mod:`inertia.solve`) in the form R(u) = M (u - u_b) - c F(x_b + alpha u, u) = 0."""
from __future__ import annotations

import math

import numpy as np

from ..errors import SceneError
from ..system import State
from .base import ALWAYS, Integrator, TestProperties, register


class _Implicit(Integrator):
    """Shared plumbing: one ImplicitSolver per system, counting into this integrator's stats."""

    def _solver(self, system):
        from ..solve import ImplicitSolver
        cached = getattr(self, "_solver_cache", None)
        if cached is None or cached[0] is not system:
            cached = self._solver_cache = (system, ImplicitSolver(system, self.stats, self.solve_settings))
        return cached[1]

    def start(self, system, state):
        self._solver(system)
        return state


def _with_acceleration(integ, system, state):
    """Carry a = a(x0, v0), then the last step's mean acceleration (v_n - v_{n-1})/h: Newton starts from
    v + h/2 a (on the hanging cloth this needed 35% fewer iterations than v + h a, and v alone failed)."""
    integ._solver(system)
    return State(state.t, state.x, state.v, {"a": system.acceleration(state.x, state.v, state.t)})


@register
class BackwardEuler(_Implicit):
    name = "backward_euler"
    order = 1
    family = "implicit"
    equations = "x1 = x + h v1; v1 = v + h a(x1, v1)"
    properties = TestProperties(False, ALWAYS, "strong", ALWAYS, ALWAYS)

    def start(self, system, state):
        return _with_acceleration(self, system, state)

    def step(self, system, state, h):
        # u = v1, x1 = x + h u:  M (v1 - v) - h F(x + h v1, v1) = 0; Newton starts from v + h/2 a_prev
        v1 = self._solver(system).solve(state.v, h, state.x, h, state.t + h,
                                        guess=state.v + 0.5 * h * state.carried["a"])
        return State(state.t + h, state.x + h * v1, v1, {"a": (v1 - state.v) / h})


NEWMARK_PRESETS = {"trapezoidal": (0.25, 0.5), "central_differencing": (0.0, 0.5),
                   "linear_acceleration": (1.0 / 6.0, 0.5), "fox_goodwin": (1.0 / 12.0, 0.5)}


@register
class Newmark(_Implicit):
    """x1 = x + h v + h^2/2 ((1 - 2 beta) a0 + 2 beta a1);  v1 = v + h ((1 - gamma) a0 + gamma a1).

    Parameters ``beta``, ``gamma`` or ``preset`` (trapezoidal, central_differencing, linear_acceleration,
    fox_goodwin). Carried: a = a_n. With v1 = v~ + gamma h a1 as the unknown, x1 = x~ + (beta h/gamma)(v1 - v~),
    so the solve has c = gamma h and alpha = beta h / gamma (alpha = 0: one linear solve, no Newton)."""

    name = "newmark"
    order = 2
    family = "implicit"
    equations = "x1 = x + h v + h^2/2 ((1 - 2 beta) a0 + 2 beta a1); v1 = v + h ((1 - gamma) a0 + gamma a1)"
    properties = TestProperties(True, ALWAYS, "none", ALWAYS, 2.0)
    parameters = {"beta": 0.25, "gamma": 0.5, "preset": None}

    def __init__(self, **params):
        super().__init__(**params)
        preset = self.params.pop("preset")
        if preset is not None:
            if preset not in NEWMARK_PRESETS:
                raise SceneError(f"unknown Newmark preset {preset!r}; presets: {', '.join(NEWMARK_PRESETS)}",
                                 key="run.integrator.preset")
            if set(params) & {"beta", "gamma"}:
                raise SceneError("give either preset or beta/gamma", key="run.integrator.preset")
            self.params["beta"], self.params["gamma"] = NEWMARK_PRESETS[preset]
        self.beta, self.gamma = float(self.params["beta"]), float(self.params["gamma"])
        if not (0.0 <= self.beta <= 0.5) or not (0.0 < self.gamma <= 1.0):
            raise SceneError(f"Newmark needs 0 <= beta <= 1/2 and 0 < gamma <= 1, got beta = {self.beta}, "
                             f"gamma = {self.gamma}", key="run.integrator")
        self.order = 2 if self.gamma == 0.5 else 1
        if self.beta == 0.0:
            self.family = "mixed"
        self.properties = newmark_properties(self.beta, self.gamma)

    def start(self, system, state):
        super().start(system, state)
        return State(state.t, state.x, state.v, {"a": system.acceleration(state.x, state.v, state.t)})

    def step(self, system, state, h):
        b, g = self.beta, self.gamma
        x, v, a0 = state.x, state.v, state.carried["a"]
        vt = v + h * (1.0 - g) * a0
        xt = x + h * v + 0.5 * h * h * (1.0 - 2.0 * b) * a0
        alpha = b * h / g
        v1 = self._solver(system).solve(vt, g * h, xt - alpha * vt, alpha, state.t + h, guess=v + h * a0)
        a1 = (v1 - vt) / (g * h)
        return State(state.t + h, xt + b * h * h * a1, v1, {"a": a1})


def newmark_properties(beta: float, gamma: float) -> TestProperties:
    """The table's Newmark row: unconditionally stable iff 2 beta >= gamma >= 1/2; otherwise stable for
    omega h <= 1/sqrt(gamma/2 - beta) (gamma = 1/2: 2 for central differencing); no damping at gamma = 1/2.
    On a = -D v the velocity update is v1 = v (1 - (1 - gamma) z)/(1 + gamma z), z = D h: stable for every z
    when gamma >= 1/2, monotone for z <= 1/(1 - gamma)."""
    if 2 * beta >= gamma >= 0.5:
        omega = ALWAYS
    elif gamma >= 0.5:
        omega = 1.0 / math.sqrt(gamma / 2.0 - beta)
    else:
        omega = 0.0
    monotone = ALWAYS if gamma == 1.0 else 1.0 / (1.0 - gamma)
    stable_d = ALWAYS if gamma >= 0.5 else 2.0 / (1.0 - 2.0 * gamma)
    return TestProperties(gamma == 0.5, omega, "none" if gamma == 0.5 else "some", stable_d, monotone)


@register
class Trapezoidal(Newmark):
    """The trapezoidal rule, Newmark beta = 1/4, gamma = 1/2: x1 = x + h (v + v1)/2; v1 = v + h (a0 + a1)/2."""

    name = "trapezoidal"
    equations = "x1 = x + h (v + v1)/2; v1 = v + h (a(x, v) + a(x1, v1))/2"
    parameters = {}

    def __init__(self, **params):
        Integrator.__init__(self, **params)
        self.params = {"beta": 0.25, "gamma": 0.5}
        self.beta, self.gamma = 0.25, 0.5
        self.properties = newmark_properties(0.25, 0.5)


@register
class CentralDifferencing(_Implicit):
    """Newmark beta = 0, gamma = 1/2 in the seed's three-stage form (mixed: explicit in position):

        v_{n+1/2} = v_n + h/2 a(x_n, v_n);  x_{n+1} = x_n + h v_{n+1/2};  v_{n+1} = v_{n+1/2} + h/2 a(x_{n+1}, v_{n+1})

    The last stage is one linear solve (M - h/2 C) v_{n+1} = M v_{n+1/2} + h/2 F0(x_{n+1}) when the forces are
    linear in v. Carried: a = a(x_n, v_n) from the previous step, so each step evaluates the force once."""

    name = "central_differencing"
    order = 2
    family = "mixed"
    equations = ("v_{n+1/2} = v_n + h/2 a(x_n, v_n); x_{n+1} = x_n + h v_{n+1/2}; "
                 "v_{n+1} = v_{n+1/2} + h/2 a(x_{n+1}, v_{n+1})")
    properties = TestProperties(True, 2.0, "none", ALWAYS, 2.0)

    def start(self, system, state):
        super().start(system, state)
        return State(state.t, state.x, state.v, {"a": system.acceleration(state.x, state.v, state.t)})

    def step(self, system, state, h):
        a0 = state.carried["a"]
        v_half = state.v + 0.5 * h * a0
        x1 = state.x + h * v_half
        v1 = self._solver(system).solve(v_half, 0.5 * h, x1, 0.0, state.t + h, guess=v_half + 0.5 * h * a0)
        return State(state.t + h, x1, v1, {"a": (v1 - v_half) / (0.5 * h)})


@register
class StaggeredImplicitExplicit(_Implicit):
    """Staggered symplectic Euler with backward Euler in velocity (mixed):

        v_{n+1/2} = v_{n-1/2} + (t_{n+1} - t_{n-1})/2 a(x_n, v_{n+1/2});   x_{n+1} = x_n + h v_{n+1/2}

    started with h_prev = 0, v_{-1/2} = v_0. Carried: v_half, h_prev. One linear solve per step when the
    forces are linear in v. The whole-step velocity v_{n+1} = v_{n+1/2} + h/2 a(x_{n+1}, v_{n+1}) (a backward
    Euler half step: second order, stable for any damping) is computed only when a frame is recorded
    (:meth:`synchronize`), so stepping costs exactly one solve."""

    name = "staggered_implicit_explicit"
    carried_velocities = ("v_half",)
    stepping_velocity = "v_half"
    order = 2
    family = "mixed"
    staggered = True
    equations = ("v_{n+1/2} = v_{n-1/2} + (t_{n+1} - t_{n-1})/2 a(x_n, v_{n+1/2}); "
                 "x_{n+1} = x_n + h v_{n+1/2}")
    properties = TestProperties(True, 2.0, "none", ALWAYS, ALWAYS)

    def start(self, system, state):
        super().start(system, state)
        return State(state.t, state.x, state.v, {"v_half": state.v.copy(), "h_prev": 0.0, "h": 0.0,
                                                 "a": np.zeros_like(state.v)})

    def step(self, system, state, h):
        c = state.carried
        k = 0.5 * (c["h_prev"] + h)
        # warm start: the previous step's velocity change per time, extrapolated (only a guess)
        vh = self._solver(system).solve(c["v_half"], k, state.x, 0.0, state.t, guess=c["v_half"] + k * c["a"])
        # v is left at the half step until synchronize() is asked for the whole-step estimate
        return State(state.t + h, state.x + h * vh, vh, {"v_half": vh, "h_prev": h, "h": h,
                                                         "a": (vh - c["v_half"]) / k})

    def velocity_lags(self, s0, s1, h):
        """v_half of a step's start and end are the velocities at t_n - h_prev/2 and t_{n+1} - h/2."""
        return 0.5 * s0.carried.get("h_prev", 0.0), 0.5 * h

    def synchronize(self, system, state):
        c = state.carried
        if c["h"] == 0.0:
            return state
        solver = self._solver(system)
        solver.for_output = True  # counted as output_linear_solves, not as the step's one solve
        try:
            v1 = solver.solve(c["v_half"], 0.5 * c["h"], state.x, 0.0, state.t, guess=c["v_half"])
        finally:
            solver.for_output = False
        self.output_solves = solver.output_solves
        return State(state.t, state.x, v1, dict(c))


@register
class ImplicitCompromise(_Implicit):
    """The seed's fully stable compromise: x1 = x + h (v + v1)/2;  v1 = v + h a((x + x1)/2, v1).

    With (x + x1)/2 = x + h/4 (v + v1), the solve has c = h and alpha = h/4."""

    name = "implicit_compromise"
    order = 2
    family = "implicit"
    equations = "x1 = x + h (v + v1)/2; v1 = v + h a((x + x1)/2, v1)"
    properties = TestProperties(True, ALWAYS, "none", ALWAYS, ALWAYS)

    def start(self, system, state):
        return _with_acceleration(self, system, state)

    def step(self, system, state, h):
        x, v = state.x, state.v
        v1 = self._solver(system).solve(v, h, x + 0.25 * h * v, 0.25 * h, state.t + 0.5 * h,
                                        guess=v + 0.5 * h * state.carried["a"])
        return State(state.t + h, x + 0.5 * h * (v + v1), v1, {"a": (v1 - v) / h})
