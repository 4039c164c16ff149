"""Explicit integrators against docs/reference/integrators.md, measured by running their own step code."""
import math

import numpy as np
import pytest

import inertia
from inertia import analysis
from inertia.integrators import INTEGRATORS, NEVER

from helpers import _close

EXPLICIT = [n for n, c in INTEGRATORS.items() if c().family == "explicit"]

# the table of docs/reference/integrators.md: name -> (order, exact on a = g, omega h limit, D h stable, D h monotone)
TABLE = {
    "forward_euler": (1, False, NEVER, 2.0, 1.0),
    "symplectic_euler": (1, False, 2.0, 2.0, 1.0),
    "staggered_symplectic_euler": (2, True, 2.0, 2.0, 1.0),
    "midpoint": (2, True, NEVER, 2.0, 2.0),
    "rk4": (4, True, 2.83, 2.78, 2.78),
}


def test_every_explicit_method_is_in_the_table():
    assert set(EXPLICIT) == set(TABLE)


@pytest.mark.parametrize("name", EXPLICIT)
def test_convergence_order(name):
    order = analysis.convergence_order(name)
    assert abs(order - TABLE[name][0]) < 0.1, order
    assert INTEGRATORS[name]().order == TABLE[name][0]


@pytest.mark.parametrize("name", EXPLICIT)
def test_constant_acceleration(name):
    err = analysis.constant_acceleration_error(name)
    if TABLE[name][1]:
        assert err < 1e-12
    else:
        assert err > 1e-3  # visible: first-order methods miss the parabola by O(h) g t
    assert INTEGRATORS[name]().properties.exact_constant_acceleration == TABLE[name][1]


@pytest.mark.parametrize("name", EXPLICIT)
def test_stability_limit_on_spring(name):
    measured = analysis.stability_limit_omega_h(name)
    assert _close(measured, TABLE[name][2]), measured
    assert _close(INTEGRATORS[name]().properties.stability_omega_h, TABLE[name][2])


@pytest.mark.parametrize("name", EXPLICIT)
def test_limits_on_drag(name):
    stable, monotone = analysis.stability_limit_Dh(name), analysis.monotonicity_limit_Dh(name)
    assert _close(stable, TABLE[name][3]), stable
    assert _close(monotone, TABLE[name][4]), monotone
    assert _close(INTEGRATORS[name]().properties.stability_Dh, TABLE[name][3])
    assert _close(INTEGRATORS[name]().properties.monotone_Dh, TABLE[name][4])


def test_forward_euler_spectral_radius_matches_formula():
    for z in (0.1, 0.5, 2.0):
        assert analysis.spectral_radius("forward_euler", "spring", z) == pytest.approx(math.sqrt(1 + z * z), rel=1e-12)


def test_symplectic_methods_do_not_damp_and_rk4_damps_slightly():
    for name in ("symplectic_euler", "staggered_symplectic_euler"):
        assert analysis.damping_per_period(name, 0.5) == pytest.approx(1.0, abs=1e-9)
    assert 0.9 < analysis.damping_per_period("rk4", 1.0) < 1.0 - 1e-4


def _kepler(name, periods, per_period):
    system = inertia.System(3)
    system.add_particles([[1.0, 0.0, 0.0]], [[0.0, math.sqrt(1.5), 0.0]], mass=1.0)
    system.add_force(inertia.PointGravity([0.0, 0.0, 0.0], GM=1.0))
    system.finalize()
    period = 2 * math.pi * 2 ** 1.5
    h = period / per_period
    integ = inertia.make_integrator(name).bind(system)
    state = integ.start(system.initial_state())
    e0 = sum(system.energy(state))
    errs = []
    for _ in range(periods):
        worst = 0.0
        for _ in range(per_period):
            state = integ.step(state, h)
            worst = max(worst, abs(sum(system.energy(state)) - e0) / abs(e0))
        errs.append(worst)
    return np.array(errs)


@pytest.mark.parametrize("name", ["symplectic_euler", "staggered_symplectic_euler"])
def test_kepler_energy_bounded_for_symplectic_methods(name):
    errs = _kepler(name, 1000, 200)
    # bounded: the worst error over the last 100 periods is no larger than over the first 10
    assert errs[-100:].max() <= 1.05 * errs[:10].max()
    # seed leapfrog (kick-drift-kick at whole steps): 2.69e-3, as an independent KDK loop gives;
    # REBOUND's 6.3e-4 is drift-kick-drift, the other staggering
    assert errs.max() < (0.1 if name == "symplectic_euler" else 3e-3)


def test_kepler_energy_grows_for_forward_euler():
    errs = _kepler("forward_euler", 10, 2000)  # at P/200 the orbit is flung out within a few periods
    assert errs[-1] > 5 * errs[0]
    assert np.all(np.diff(errs) > 0)


def test_staggered_changing_step_stays_second_order():
    """Alternating steps h and h/3 (the (t_{n+1} - t_{n-1})/2 factor at work): error still O(h^2)."""
    order = analysis.convergence_order("staggered_symplectic_euler", alternate=1 / 3)
    assert abs(order - 2.0) < 0.1, order


def test_staggered_without_the_factor_would_be_first_order():
    """Guard on the test above: a naive leapfrog kick with h instead of (h_prev + h)/2 loses an order."""
    class Naive(inertia.integrators.explicit.StaggeredSymplecticEuler):
        name = "naive_leapfrog"

        def step(self, system, state, h):
            if state.carried["h_prev"] > 0.0:
                state.carried["h_prev"] = h  # (h + h)/2 = h
            return super().step(system, state, h)

    assert analysis.convergence_order(Naive, alternate=1 / 3) < 1.5


def test_unknown_integrator_lists_known_ones():
    with pytest.raises(inertia.SceneError) as exc:
        inertia.make_integrator("verlet_magic")
    assert "symplectic_euler" in str(exc.value) and "run.integrator" in str(exc.value)


def test_integrator_rejects_unknown_parameter():
    with pytest.raises(inertia.SceneError, match="beta"):
        inertia.make_integrator({"name": "rk4", "beta": 0.25})


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_a_method_is_rebuilt_from_its_name_and_params(name):
    # resume, branch and a live session's saved scene rebuild the method from what the run recorded
    method = INTEGRATORS[name]()
    again = inertia.make_integrator({"name": method.name, **method.params})
    assert again.params == method.params and again.describe() == method.describe()


def test_step_does_not_mutate_its_input():
    system = analysis.model_problem("spring", 4.0)
    for name in EXPLICIT:
        integ = inertia.make_integrator(name).bind(system)
        s0 = integ.start(system.initial_state())
        before = s0.copy()
        integ.step(s0, 0.01)
        assert np.array_equal(s0.x, before.x) and np.array_equal(s0.v, before.v)


def test_user_integrator_is_measured_by_the_same_lab():
    @inertia.register
    class Heun(inertia.Integrator):
        name = "test_heun"
        order = 2
        family = "explicit"
        properties = inertia.integrators.ModelProblemLimits(exact_constant_acceleration=True, stability_omega_h=NEVER,
                                                              damping="grows", stability_Dh=2.0, monotone_Dh=2.0)

        def step(self, system, state, h):
            a0 = system.acceleration(state.x, state.v, state.t)
            xp, vp = state.x + h * state.v, state.v + h * a0
            a1 = system.acceleration(xp, vp, state.t + h)
            return inertia.State(state.t + h, state.x + 0.5 * h * (state.v + vp), state.v + 0.5 * h * (a0 + a1))

    try:
        assert abs(analysis.convergence_order("test_heun") - 2) < 0.1
        assert analysis.stability_limit_omega_h("test_heun") == NEVER
        assert analysis.stability_limit_Dh("test_heun") == pytest.approx(2.0, rel=1e-3)
    finally:
        INTEGRATORS.pop("test_heun")


# measured order with a force that depends on v (damping): methods that evaluate it at a lagging or leading
# velocity (v_{n-1/2}, v_{n+1/2}, v_{n+1} at the midpoint position) are first order there
DAMPED_ORDER = {"forward_euler": 1, "symplectic_euler": 1, "staggered_symplectic_euler": 1, "midpoint": 2, "rk4": 4,
                "backward_euler": 1, "trapezoidal": 2, "newmark": 2, "central_differencing": 2,
                "staggered_implicit_explicit": 1, "implicit_compromise": 1}


@pytest.mark.parametrize("name", sorted(DAMPED_ORDER))
def test_convergence_order_with_damping(name):
    assert set(DAMPED_ORDER) == set(INTEGRATORS)
    order = analysis.damped_convergence_order(name)
    assert abs(order - DAMPED_ORDER[name]) < 0.1, order
