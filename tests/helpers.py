"""Helpers shared by the test modules: the lab-table comparison, the test scenes (the soft cloth, the hang-1s
cloth, the swinging chain), a stepping loop, and the checks that an integrator is a given method on the test
equations and first order on the chain. pytest puts this folder on sys.path (rootdir conftest.py, no
__init__.py), so the test modules import it as ``helpers``."""
import numpy as np
import pytest

import inertia
from inertia import analysis
from inertia.benchmarks import hang_scene
from inertia.integrators import ALWAYS, NEVER
from inertia.solve import SolveSettings


def _close(measured, expected, rel=0.01):
    if expected in (ALWAYS, NEVER):
        return measured == expected
    return abs(measured - expected) <= rel * expected


def _cloth(n=6, damping=0.5, drag=True):
    s = inertia.System(3)
    inertia.add_grid(s, "c", [0, 1, 0], [1, 1], [n, n], mass=0.5,
                     stiffness={"structural": 200, "shear": 200, "bending": 20}, damping=damping, pinned=[[0, 0]])
    s.add_force(inertia.Gravity())
    if drag:
        s.add_force(inertia.Drag(0.1, mass_proportional=True))
    return s.finalize()


def _hang_cloth(n):
    """The hang-1s cloth of docs/reference/benchmark-scenes.md, n x n, pinned at grid (0, 0) and (n-1, 0): the
    System of inertia.benchmarks.hang_scene, which bench/hang.py runs."""
    return hang_scene(n).system


def _run(system, spec, h, steps, rtol=1e-12):
    """``steps`` steps of ``spec`` bound to ``system``: (the stepper, the synchronized last state)."""
    integ = inertia.make_integrator(spec).with_solve(SolveSettings(newton_rtol=rtol)).bind(system)
    state = integ.start(system.initial_state())
    for _ in range(steps):
        state = integ.step(state, h)
    return integ, integ.synchronize(state)


def assert_same_method_on_the_test_equations(make, spec):
    """The integrators ``make()`` builds have the step map of ``spec`` on a = -K x and a = -D v (omega h 0.5,
    40, 1e3; D h 0.7, 1e3) to round-off, the same lab limits and the same constant-acceleration error."""
    for kind, z in (("spring", 0.5), ("spring", 40.0), ("spring", 1e3), ("drag", 0.7), ("drag", 1e3)):
        coefficient = z * z if kind == "spring" else z
        np.testing.assert_allclose(analysis.step_matrix(make(), kind, coefficient, 1.0),
                                   analysis.step_matrix(spec, kind, coefficient, 1.0), rtol=1e-9, atol=1e-12)
    assert analysis.stability_limit_omega_h(make()) == analysis.stability_limit_omega_h(spec)
    assert analysis.monotonicity_limit_Dh(make()) == analysis.monotonicity_limit_Dh(spec)
    assert analysis.constant_acceleration_error(make()) == \
        pytest.approx(analysis.constant_acceleration_error(spec), rel=1e-9, abs=1e-13)


def _swinging_chain():
    """Two particles on stiff springs of rest length 1 hung from a pin, started stretched and off the vertical:
    the forces are nonlinear in x (rotation), and R of every implicit method is not affine in u."""
    s = inertia.System(3)
    s.add_particles([[0, 0, 0], [1.1, 0.2, 0.0], [1.2, 1.3, 0.3]], mass=[1.0, 0.5, 0.7], pinned=[0])
    s.add_force(inertia.Springs([[0, 1], [1, 2]], K=[300.0, 200.0], rest_length=[1.0, 1.0]))
    s.add_force(inertia.Gravity())
    return s.finalize()


def chain_orders(make, tolerance):
    """Runs the integrators ``make()`` builds on the swinging chain for 0.4 s at 40, 80, 160 and 320 steps,
    asserts that the orders of the errors against RK4 are within ``tolerance`` of 1; returns the integrators."""
    s, T = _swinging_chain(), 0.4
    _, ref = _run(s, "rk4", T / 4000, 4000)
    errors, integrators = [], []
    for steps in (40, 80, 160, 320):
        integ = make().bind(s)
        state = integ.start(s.initial_state())
        for _ in range(steps):
            state = integ.step(state, T / steps)
        errors.append(float(np.abs(state.x - ref.x).max()))
        integrators.append(integ)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 1.0) < tolerance), (errors, orders)
    return integrators
