"""Implicit and mixed implicit/explicit methods. Every implicit update is an ``ImplicitProblem``,
R(u) = M (u - u_b) - c F(x_b + alpha u, u) = 0, solved by the stepper's one shared implicit solver."""
from __future__ import annotations

import math

import numpy as np

from ..errors import SceneError
from ..solve import ImplicitProblem
from ..system import State
from .base import (ACCELERATION, ALWAYS, H_PREV, V_HALF, Integrator, ModelProblemLimits, Parameter, StepPath,
                   register)

#: staggered_implicit_explicit's carried length of the step just taken (synchronize needs it)
H_LAST = "h"


def _with_acceleration(stepper, state):
    """The state carrying a = a(x0, v0)."""
    return State(state.t, state.x, state.v, {ACCELERATION: stepper.acceleration(state.x, state.v, state.t)})


@register
class BackwardEuler(Integrator):
    """x1 = x + h v1; v1 = v + h a(x1, v1). Carried: the last step's mean acceleration (v_n - v_{n-1})/h, only
    to start Newton from v + h/2 a."""

    name = "backward_euler"
    whole_step_solve = True
    order = 1
    family = "implicit"
    carried = (ACCELERATION,)
    equations = "x1 = x + h v1; v1 = v + h a(x1, v1)"
    properties = ModelProblemLimits(exact_constant_acceleration=False, stability_omega_h=ALWAYS, damping="strong",
                                    stability_Dh=ALWAYS, monotone_Dh=ALWAYS)

    def start(self, stepper, state):
        """``state`` carrying its acceleration a(x, v), from ``stepper`` (see Integrator.start)."""
        return _with_acceleration(stepper, state)

    def step(self, stepper, state, h):
        # u = v1, x1 = x + h u:  M (v1 - v) - h F(x + h v1, v1) = 0
        """One step of ``state`` by ``h`` (s), one implicit solve by ``stepper`` (see Integrator.step)."""
        problem = ImplicitProblem(u_base=state.v, c=h, x_base=state.x, alpha=h, t=state.t + h, chord=True)
        v1 = stepper.solve(problem, guess=state.v + 0.5 * h * state.carried[ACCELERATION])
        return State(state.t + h, state.x + h * v1, v1, {ACCELERATION: (v1 - state.v) / h})


NEWMARK_PRESETS = {"trapezoidal": (0.25, 0.5), "central_differencing": (0.0, 0.5),
                   "linear_acceleration": (1.0 / 6.0, 0.5), "fox_goodwin": (1.0 / 12.0, 0.5)}


def _real(value) -> str | None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return None if ok else f"must be a finite number, got {value!r}"


@register
class Newmark(Integrator):
    """x1 = x + h v + h^2/2 ((1 - 2 beta) a0 + 2 beta a1);  v1 = v + h ((1 - gamma) a0 + gamma a1).

    Parameters ``beta``, ``gamma`` or ``preset`` (trapezoidal, central_differencing, linear_acceleration,
    fox_goodwin). Carried: a = a(x_n, v_n), re-evaluated after an impact. With v1 = v~ + gamma h a1 as the
    unknown, x1 = x~ + (beta h/gamma)(v1 - v~), so the solve has c = gamma h and alpha = beta h / gamma
    (alpha = 0: one linear solve, no Newton)."""

    name = "newmark"
    carried = (ACCELERATION,)
    equations = "x1 = x + h v + h^2/2 ((1 - 2 beta) a0 + 2 beta a1); v1 = v + h ((1 - gamma) a0 + gamma a1)"
    parameters = {"beta": Parameter(0.25, "weight of a1 in the position update, 0 <= beta <= 1/2", _real),
                  "gamma": Parameter(0.5, "weight of a1 in the velocity update, 0 < gamma <= 1", _real),
                  "preset": Parameter(None, "a named (beta, gamma): " + ", ".join(NEWMARK_PRESETS))}

    def __init__(self, **params):
        super().__init__(**params)
        beta, gamma, preset = self.params["beta"], self.params["gamma"], self.params["preset"]
        if preset is not None:
            if preset not in NEWMARK_PRESETS:
                raise SceneError(f"unknown Newmark preset {preset!r}; presets: {', '.join(NEWMARK_PRESETS)}",
                                 key="run.integrator.preset")
            if set(params) & {"beta", "gamma"}:
                raise SceneError("give either preset or beta/gamma", key="run.integrator.preset")
            beta, gamma = NEWMARK_PRESETS[preset]
        self._set_coefficients(float(beta), float(gamma))
        # the preset resolved: what a run records rebuilds the same method
        self._params = {"beta": self.beta, "gamma": self.gamma}

    def _set_coefficients(self, beta: float, gamma: float) -> None:
        if not (0.0 <= beta <= 0.5) or not (0.0 < gamma <= 1.0):
            raise SceneError(f"Newmark needs 0 <= beta <= 1/2 and 0 < gamma <= 1, got beta = {beta}, "
                             f"gamma = {gamma}", key="run.integrator")
        self.beta, self.gamma = beta, gamma

    @property
    def order(self) -> int:
        """2 for gamma = 1/2, else 1."""
        return 2 if self.gamma == 0.5 else 1

    @property
    def family(self) -> str:
        """``"mixed"`` for beta = 0 (explicit in position), else ``"implicit"``."""
        return "mixed" if self.beta == 0.0 else "implicit"

    @property
    def properties(self) -> ModelProblemLimits:
        """The model-problem limits of these beta and gamma (``newmark_properties``)."""
        return newmark_properties(self.beta, self.gamma)

    def start(self, stepper, state):
        """``state`` carrying its acceleration a(x, v), from ``stepper`` (see Integrator.start)."""
        return _with_acceleration(stepper, state)

    def step(self, stepper, state, h):
        """One step of ``state`` by ``h`` (s), one implicit solve by ``stepper`` (see Integrator.step)."""
        b, g = self.beta, self.gamma
        x, v, a0 = state.x, state.v, state.carried[ACCELERATION]
        vt = v + h * (1.0 - g) * a0
        xt = x + h * v + 0.5 * h * h * (1.0 - 2.0 * b) * a0
        alpha = b * h / g
        problem = ImplicitProblem(u_base=vt, c=g * h, x_base=xt - alpha * vt, alpha=alpha, t=state.t + h)
        v1 = stepper.solve(problem, guess=v + h * a0)
        a1 = (v1 - vt) / (g * h)
        return State(state.t + h, xt + b * h * h * a1, v1, {ACCELERATION: a1})

    def after_jump(self, stepper, state):
        """``state`` carrying a(x, v) again, from ``stepper`` (see Integrator.after_jump)."""
        return _with_acceleration(stepper, state)


def newmark_properties(beta: float, gamma: float) -> ModelProblemLimits:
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
    return ModelProblemLimits(exact_constant_acceleration=gamma == 0.5, stability_omega_h=omega,
                              damping="none" if gamma == 0.5 else "some", stability_Dh=stable_d,
                              monotone_Dh=monotone)


@register
class Trapezoidal(Newmark):
    """The trapezoidal rule, Newmark beta = 1/4, gamma = 1/2: x1 = x + h (v + v1)/2; v1 = v + h (a0 + a1)/2."""

    name = "trapezoidal"
    equations = "x1 = x + h (v + v1)/2; v1 = v + h (a(x, v) + a(x1, v1))/2"
    parameters = {}

    def __init__(self, **params):
        Integrator.__init__(self, **params)
        self._set_coefficients(0.25, 0.5)


@register
class CentralDifferencing(Integrator):
    """Newmark beta = 0, gamma = 1/2 in the seed's three-stage form (mixed: explicit in position):

        v_{n+1/2} = v_n + h/2 a(x_n, v_n);  x_{n+1} = x_n + h v_{n+1/2};  v_{n+1} = v_{n+1/2} + h/2 a(x_{n+1}, v_{n+1})

    The last stage is one linear solve (M - h/2 C) v_{n+1} = M v_{n+1/2} + h/2 F0(x_{n+1}) when the forces are
    linear in v. Carried: a = a(x_n, v_n) from the previous step (re-evaluated after an impact), so each step
    evaluates the force once."""

    name = "central_differencing"
    order = 2
    family = "mixed"
    carried = (ACCELERATION,)
    equations = ("v_{n+1/2} = v_n + h/2 a(x_n, v_n); x_{n+1} = x_n + h v_{n+1/2}; "
                 "v_{n+1} = v_{n+1/2} + h/2 a(x_{n+1}, v_{n+1})")
    properties = ModelProblemLimits(exact_constant_acceleration=True, stability_omega_h=2.0, damping="none",
                                    stability_Dh=ALWAYS, monotone_Dh=2.0)

    def start(self, stepper, state):
        """``state`` carrying its acceleration a(x, v), from ``stepper`` (see Integrator.start)."""
        return _with_acceleration(stepper, state)

    def step(self, stepper, state, h):
        """One step of ``state`` by ``h`` (s), one implicit solve by ``stepper`` (see Integrator.step)."""
        a0 = state.carried[ACCELERATION]
        v_half = state.v + 0.5 * h * a0
        x1 = state.x + h * v_half
        problem = ImplicitProblem(u_base=v_half, c=0.5 * h, x_base=x1, alpha=0.0, t=state.t + h)
        v1 = stepper.solve(problem, guess=v_half + 0.5 * h * a0)
        return State(state.t + h, x1, v1, {ACCELERATION: (v1 - v_half) / (0.5 * h)})

    def after_jump(self, stepper, state):
        """``state`` carrying a(x, v) again, from ``stepper`` (see Integrator.after_jump)."""
        return _with_acceleration(stepper, state)


@register
class StaggeredImplicitExplicit(Integrator):
    """Staggered symplectic Euler with backward Euler in velocity (mixed):

        v_{n+1/2} = v_{n-1/2} + (t_{n+1} - t_{n-1})/2 a(x_n, v_{n+1/2});   x_{n+1} = x_n + h v_{n+1/2}

    started with h_prev = 0, v_{-1/2} = v_0. Carried: v_half, h_prev, h (the step just taken) and a (the last
    velocity change per time, only a warm start). One linear solve per step when the forces are linear in v.
    The whole-step velocity v_{n+1} = v_{n+1/2} + h/2 a(x_{n+1}, v_{n+1}) (a backward Euler half step: second
    order, stable for any damping) is computed only when a frame is recorded (``synchronize``), so
    stepping costs exactly one solve."""

    name = "staggered_implicit_explicit"
    whole_step_solve = True
    carried = (V_HALF, H_PREV, H_LAST, ACCELERATION)
    carried_velocities = (V_HALF,)
    frame_velocity_estimated = True
    order = 2
    family = "mixed"
    staggered = True
    equations = ("v_{n+1/2} = v_{n-1/2} + (t_{n+1} - t_{n-1})/2 a(x_n, v_{n+1/2}); "
                 "x_{n+1} = x_n + h v_{n+1/2}")
    properties = ModelProblemLimits(exact_constant_acceleration=True, stability_omega_h=2.0, damping="none",
                                    stability_Dh=ALWAYS, monotone_Dh=ALWAYS)

    def start(self, stepper, state):
        """``state`` carrying v_half = v, h_prev = h = 0, a = 0 (see Integrator.start; ``stepper`` unused)."""
        return State(state.t, state.x, state.v, {V_HALF: state.v.copy(), H_PREV: 0.0, H_LAST: 0.0,
                                                 ACCELERATION: np.zeros_like(state.v)})

    def step(self, stepper, state, h):
        """One step of ``state`` by ``h`` (s), one implicit solve by ``stepper`` (see Integrator.step)."""
        carried = state.carried
        k = 0.5 * (carried[H_PREV] + h)
        problem = ImplicitProblem(u_base=carried[V_HALF], c=k, x_base=state.x, alpha=0.0, t=state.t)
        vh = stepper.solve(problem, guess=carried[V_HALF] + k * carried[ACCELERATION])
        # v is left at the half step until synchronize() is asked for the whole-step estimate
        return State(state.t + h, state.x + h * vh, vh, {V_HALF: vh, H_PREV: h, H_LAST: h,
                                                         ACCELERATION: (vh - carried[V_HALF]) / k})

    def path(self, s0, s1, h):
        """The step's ends as v_half at t_n - h_prev/2 and t_{n+1} - h/2 (see Integrator.path).

        Args:
            s0: The state before the step.
            s1: The state after it.
            h: The step (s).

        Returns:
            The ``StepPath``.
        """
        return StepPath(s0.x, s0.carried[V_HALF], s1.x, s1.carried[V_HALF], 0.5 * s0.carried[H_PREV], 0.5 * h)

    def synchronize(self, stepper, state):
        """``state`` with v at the whole step, a half step by ``stepper`` (see Integrator.synchronize)."""
        carried = state.carried
        if carried[H_LAST] == 0.0:
            return state
        problem = ImplicitProblem(u_base=carried[V_HALF], c=0.5 * carried[H_LAST], x_base=state.x, alpha=0.0, t=state.t)
        v1 = stepper.solve(problem, guess=carried[V_HALF], output=True)
        return State(state.t, state.x, v1, dict(carried))


@register
class ImplicitCompromise(Integrator):
    """The seed's fully stable compromise: x1 = x + h (v + v1)/2;  v1 = v + h a((x + x1)/2, v1).

    With (x + x1)/2 = x + h/4 (v + v1), the solve has c = h and alpha = h/4. Carried: the last step's mean
    acceleration, only to start Newton."""

    name = "implicit_compromise"
    whole_step_solve = True
    order = 2
    family = "implicit"
    carried = (ACCELERATION,)
    equations = "x1 = x + h (v + v1)/2; v1 = v + h a((x + x1)/2, v1)"
    properties = ModelProblemLimits(exact_constant_acceleration=True, stability_omega_h=ALWAYS, damping="none",
                                    stability_Dh=ALWAYS, monotone_Dh=ALWAYS)

    def start(self, stepper, state):
        """``state`` carrying its acceleration a(x, v), from ``stepper`` (see Integrator.start)."""
        return _with_acceleration(stepper, state)

    def step(self, stepper, state, h):
        """One step of ``state`` by ``h`` (s), one implicit solve by ``stepper`` (see Integrator.step)."""
        x, v = state.x, state.v
        problem = ImplicitProblem(u_base=v, c=h, x_base=x + 0.25 * h * v, alpha=0.25 * h, t=state.t + 0.5 * h)
        v1 = stepper.solve(problem, guess=v + 0.5 * h * state.carried[ACCELERATION])
        return State(state.t + h, x + 0.5 * h * (v + v1), v1, {ACCELERATION: (v1 - v) / h})
