"""The explicit methods: forward Euler, symplectic Euler, staggered symplectic Euler (leapfrog), RK2, RK4."""
from __future__ import annotations

import numpy as np

from ._kernels import symplectic_euler_update
from ..system import State
from .base import ACCELERATION, H_PREV, NEVER, V_HALF, Integrator, ModelProblemLimits, StepBounds, register

#: RK4's limits on the model problems, R(w) = 1 + w + w^2/2 + w^3/6 + w^4/24: |R(i z)| = 1 at z = 2 sqrt(2),
#: R(-z) = 1 at z = 2.785293563405282
RK4_OMEGA_H, RK4_DH = 2.8284271247461903, 2.785293563405282


@register
class ForwardEuler(Integrator):
    """Forward (explicit) Euler: x1 = x + h v; v1 = v + h a(x, v). First order, one force evaluation per step.

    Unstable for every step on an undamped oscillator (its energy grows); stable for drag up to D h = 2,
    monotone up to D h = 1 (D the drag rate, 1/s). Scenes name it ``forward_euler``.
    """

    name = "forward_euler"
    order = 1
    family = "explicit"
    equations = "x1 = x + h v; v1 = v + h a(x, v)"
    properties = ModelProblemLimits(exact_constant_acceleration=False, stability_omega_h=NEVER, damping="grows",
                                    stability_Dh=2.0, monotone_Dh=1.0)

    def step(self, stepper, state, h):
        """Both updates from the state at the start of the step (see Integrator.step)."""
        a = stepper.acceleration(state.x, state.v, state.t)
        return State(state.t + h, state.x + h * state.v, state.v + h * a)


@register
class SymplecticEuler(Integrator):
    """Symplectic Euler: v1 = v + h a(x, v); x1 = x + h v1. First order, one force evaluation per step.

    Stable on an undamped oscillator up to omega h = 2 (omega in rad/s) with no numerical damping; for drag
    stable up to D h = 2, monotone up to D h = 1. Scenes name it ``symplectic_euler``.
    """

    name = "symplectic_euler"
    order = 1
    family = "explicit"
    equations = "v1 = v + h a(x, v); x1 = x + h v1"
    properties = ModelProblemLimits(exact_constant_acceleration=False, stability_omega_h=2.0, damping="none",
                                    stability_Dh=2.0, monotone_Dh=1.0)

    def step(self, stepper, state, h):
        """The velocity update, then the position with the new velocity (see Integrator.step)."""
        x1 = np.empty_like(state.x)
        v1 = np.empty_like(state.v)
        system = stepper.system
        if system.fused is not None:  # forces and update in one compiled pass, the same arithmetic
            stepper.stats.force_evaluations += 1
            if stepper.bounds_wanted:  # and the contact stage's bounds of the step, in the same loop
                lo, hi = np.empty(system.dim), np.empty(system.dim)
                reach, speed = system.fused.symplectic_euler(state.x, state.v, state.t, h, system.inv_mass, x1, v1,
                                                             bounds=(lo, hi))
                stepper.keep_bounds(StepBounds(state.x, state.v, x1, v1, h, lo, hi, reach, speed))
            else:
                system.fused.symplectic_euler(state.x, state.v, state.t, h, system.inv_mass, x1, v1)
        else:
            f = stepper.force(state.x, state.v, state.t, out=stepper.buffer("force", state.x))
            symplectic_euler_update(state.x, state.v, f, system.inv_mass, h, x1, v1)
        return State(state.t + h, x1, v1)


@register
class StaggeredSymplecticEuler(Integrator):
    """Leapfrog as the seed writes it, correct for a changing step:

        v_{n+1/2} = v_{n-1/2} + (t_{n+1} - t_{n-1})/2 a(x_n, v_{n-1/2});   x_{n+1} = x_n + h v_{n+1/2}

    started with v_{1/2} = v_0 + h/2 a_0. Carried: v_half = v_{n-1/2}, a = a(x_n, v_{n-1/2}) and h_prev =
    t_n - t_{n-1}. The velocity reported at whole steps is the second-order v_{n+1} = v_{n+1/2} + h/2 a_{n+1};
    the force evaluation it needs is the next step's, so the method still costs one evaluation per step.
    After an impact, a is re-evaluated at the corrected (x, v_half).
    """

    name = "staggered_symplectic_euler"
    carried = (V_HALF, ACCELERATION, H_PREV)
    carried_velocities = (V_HALF,)
    order = 2
    family = "explicit"
    staggered = True
    equations = ("v_{n+1/2} = v_{n-1/2} + (t_{n+1} - t_{n-1})/2 a(x_n, v_{n-1/2}); "
                 "x_{n+1} = x_n + h v_{n+1/2}")
    properties = ModelProblemLimits(exact_constant_acceleration=True, stability_omega_h=2.0, damping="none",
                                    stability_Dh=2.0, monotone_Dh=1.0)

    def start(self, stepper, state):
        """Carry v_half = v_0, a_0 and h_prev = 0, so the first step gives v_{1/2} = v_0 + h/2 a_0
        (see Integrator.start)."""
        a = stepper.acceleration(state.x, state.v, state.t)
        return State(state.t, state.x, state.v, {V_HALF: state.v.copy(), ACCELERATION: a, H_PREV: 0.0})

    def step(self, stepper, state, h):
        """One leapfrog step, reporting the whole-step velocity v_{n+1} (see Integrator.step)."""
        carried = state.carried
        v_half = carried[V_HALF] + 0.5 * (carried[H_PREV] + h) * carried[ACCELERATION]
        x1 = state.x + h * v_half
        t1 = state.t + h
        a1 = stepper.acceleration(x1, v_half, t1)
        v1 = v_half + 0.5 * h * a1
        return State(t1, x1, v1, {V_HALF: v_half, ACCELERATION: a1, H_PREV: h})

    def after_jump(self, stepper, state):
        """Re-evaluate the carried a at the corrected (x, v_half) (see Integrator.after_jump)."""
        a = stepper.acceleration(state.x, state.carried[V_HALF], state.t)
        return State(state.t, state.x, state.v, {**state.carried, ACCELERATION: a})


@register
class Midpoint(Integrator):
    """The explicit midpoint method (RK2): a half forward Euler step to (x_m, v_m), then the whole step with
    the slopes there. Second order, two force evaluations per step; exact for constant acceleration.

    Unstable for every step on an undamped oscillator (its energy grows slowly); stable and monotone for drag
    up to D h = 2. Scenes name it ``midpoint``.
    """

    name = "midpoint"
    order = 2
    family = "explicit"
    equations = "x_m = x + h/2 v, v_m = v + h/2 a(x, v); x1 = x + h v_m; v1 = v + h a(x_m, v_m)"
    properties = ModelProblemLimits(exact_constant_acceleration=True, stability_omega_h=NEVER, damping="grows",
                                    stability_Dh=2.0, monotone_Dh=2.0)

    def step(self, stepper, state, h):
        """x_m = x + h/2 v, v_m = v + h/2 a(x, v); x1 = x + h v_m, v1 = v + h a(x_m, v_m) (see Integrator.step)."""
        x, v, t = state.x, state.v, state.t
        a0 = stepper.acceleration(x, v, t)
        xm = x + 0.5 * h * v
        vm = v + 0.5 * h * a0
        am = stepper.acceleration(xm, vm, t + 0.5 * h)
        return State(t + h, x + h * vm, v + h * am)


@register
class RK4(Integrator):
    """The classical fourth-order Runge-Kutta method on (x, v): four force evaluations per step.

    Stable on an undamped oscillator up to omega h = 2 sqrt(2) with slight numerical damping; for drag
    stable and monotone up to D h = 2.785 (RK4_OMEGA_H, RK4_DH). Scenes name it ``rk4``.
    """

    name = "rk4"
    order = 4
    family = "explicit"
    equations = "classical fourth-order Runge-Kutta on (x, v)"
    properties = ModelProblemLimits(exact_constant_acceleration=True, stability_omega_h=RK4_OMEGA_H,
                                    damping="slight", stability_Dh=RK4_DH, monotone_Dh=RK4_DH)

    def step(self, stepper, state, h):
        """The four stages at t, t + h/2, t + h/2, t + h, weighted 1, 2, 2, 1 (see Integrator.step)."""
        x, v, t = state.x, state.v, state.t
        acc = stepper.acceleration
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
