"""The explicit methods: forward Euler, symplectic Euler, staggered symplectic Euler (leapfrog), RK2, RK4."""
from __future__ import annotations

import numpy as np

from ..forces._kernels import symplectic_euler_update
from ..system import State
from .base import NEVER, Integrator, TestProperties, register


@register
class ForwardEuler(Integrator):
    name = "forward_euler"
    order = 1
    family = "explicit"
    equations = "x1 = x + h v; v1 = v + h a(x, v)"
    properties = TestProperties(False, NEVER, "grows", 2.0, 1.0)

    def step(self, system, state, h):
        a = system.acceleration(state.x, state.v, state.t)
        return State(state.t + h, state.x + h * state.v, state.v + h * a)


@register
class SymplecticEuler(Integrator):
    name = "symplectic_euler"
    order = 1
    family = "explicit"
    equations = "v1 = v + h a(x, v); x1 = x + h v1"
    properties = TestProperties(False, 2.0, "none", 2.0, 1.0)

    def step(self, system, state, h):
        buf = getattr(self, "_f", None)
        if buf is None or buf.shape != state.x.shape:
            buf = self._f = np.empty_like(state.x)  # the force is used only within the step: reuse it
        f = system.force(state.x, state.v, state.t, out=buf)
        x1 = np.empty_like(state.x)
        v1 = np.empty_like(state.v)
        symplectic_euler_update(state.x, state.v, f, system.inv_mass, h, x1, v1)
        return State(state.t + h, x1, v1)


@register
class StaggeredSymplecticEuler(Integrator):
    """Leapfrog as the seed writes it, correct for a changing step:

        v_{n+1/2} = v_{n-1/2} + (t_{n+1} - t_{n-1})/2 a(x_n, v_{n-1/2});   x_{n+1} = x_n + h v_{n+1/2}

    started with v_{1/2} = v_0 + h/2 a_0. Carried: v_half = v_{n-1/2}, a = a(x_n, v_{n-1/2}) and h_prev =
    t_n - t_{n-1}. The velocity reported at whole steps is the second-order v_{n+1} = v_{n+1/2} + h/2 a_{n+1};
    the force evaluation it needs is the next step's, so the method still costs one evaluation per step.
    """

    name = "staggered_symplectic_euler"
    carried_velocities = ("v_half",)
    order = 2
    family = "explicit"
    staggered = True
    equations = ("v_{n+1/2} = v_{n-1/2} + (t_{n+1} - t_{n-1})/2 a(x_n, v_{n-1/2}); "
                 "x_{n+1} = x_n + h v_{n+1/2}")
    properties = TestProperties(True, 2.0, "none", 2.0, 1.0)

    def start(self, system, state):
        a = system.acceleration(state.x, state.v, state.t)
        return State(state.t, state.x, state.v, {"v_half": state.v.copy(), "a": a, "h_prev": 0.0})

    def step(self, system, state, h):
        c = state.carried
        v_half = c["v_half"] + 0.5 * (c["h_prev"] + h) * c["a"]
        x1 = state.x + h * v_half
        t1 = state.t + h
        a1 = system.acceleration(x1, v_half, t1)
        v1 = v_half + 0.5 * h * a1
        return State(t1, x1, v1, {"v_half": v_half, "a": a1, "h_prev": h})


@register
class Midpoint(Integrator):
    name = "midpoint"
    order = 2
    family = "explicit"
    equations = "x_m = x + h/2 v, v_m = v + h/2 a(x, v); x1 = x + h v_m; v1 = v + h a(x_m, v_m)"
    properties = TestProperties(True, NEVER, "grows", 2.0, 2.0)

    def step(self, system, state, h):
        x, v, t = state.x, state.v, state.t
        a0 = system.acceleration(x, v, t)
        xm = x + 0.5 * h * v
        vm = v + 0.5 * h * a0
        am = system.acceleration(xm, vm, t + 0.5 * h)
        return State(t + h, x + h * vm, v + h * am)


@register
class RK4(Integrator):
    name = "rk4"
    order = 4
    family = "explicit"
    equations = "classical fourth-order Runge-Kutta on (x, v)"
    properties = TestProperties(True, 2.8284271247461903, "slight", 2.785293563405282, 2.785293563405282)

    def step(self, system, state, h):
        x, v, t = state.x, state.v, state.t
        acc = system.acceleration
        # stage k: position slope is the stage velocity, velocity slope the acceleration there
        v1 = v
        a1 = acc(x, v1, t)
        v2 = v + 0.5 * h * a1
        a2 = acc(x + 0.5 * h * v1, v2, t + 0.5 * h)
        v3 = v + 0.5 * h * a2
        a3 = acc(x + 0.5 * h * v2, v3, t + 0.5 * h)
        v4 = v + h * a3
        a4 = acc(x + h * v3, v4, t + h)
        return State(t + h, x + h / 6.0 * (v1 + 2.0 * v2 + 2.0 * v3 + v4),
                     v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4))


__all__ = ["ForwardEuler", "SymplecticEuler", "StaggeredSymplecticEuler", "Midpoint", "RK4"]
