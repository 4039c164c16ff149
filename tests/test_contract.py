"""The stepping contract (inertia.integrators.base): immutable methods, bound steppers, declared carried state,
and a user's integrator written against the contract alone running with colliders."""
import math

import numpy as np
import pytest

import inertia
from inertia.colliders import Plane
from inertia.events import COLLISION
from inertia.integrators import (ACCELERATION, H_PREV, INTEGRATORS, V_HALF, Integrator, ModelProblemLimits,
                                 register)
from inertia.simulation import Simulation
from inertia.system import State
from inertia.trajectory import MemoryRecorder

G = 9.81


def _chain():
    """Three particles on damped springs under gravity and drag, one pinned: forces in x and v."""
    s = inertia.System(3)
    s.add_particles([[0, 0, 0], [0.6, -0.1, 0.0], [1.1, -0.3, 0.2]], [[0, 0, 0], [0.1, 0.3, 0], [0, 0, -0.4]],
                    mass=[1.0, 0.5, 0.7], pinned=[0])
    s.add_force(inertia.Springs([[0, 1], [1, 2]], K=[40.0, 30.0], rest_length=[0.5, 0.5], damping=0.2))
    s.add_force(inertia.Gravity())
    s.add_force(inertia.Drag(0.3))
    return s.finalize()


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_every_method_carries_exactly_its_declared_keys(name):
    integ = inertia.make_integrator(name)
    assert set(integ.carried_velocities) <= set(integ.carried)
    stepper = integ.bind(_chain())
    state = stepper.start(stepper.system.initial_state())
    assert set(state.carried) == set(integ.carried)
    for _ in range(3):
        state = stepper.step(state, 1e-3)
        assert set(state.carried) == set(integ.carried)
    assert set(stepper.synchronize(state).carried) == set(integ.carried)


def test_an_integrator_is_immutable_and_keeps_no_run_state():
    integ = inertia.make_integrator("backward_euler")
    with pytest.raises(AttributeError, match="immutable"):
        integ.solve_settings = None
    # two steppers of one integrator are independent: same states, separate counters
    a, b = integ.bind(_chain()), integ.bind(_chain())
    sa = a.start(a.system.initial_state())
    for _ in range(5):
        sa = a.step(sa, 1e-2)
    sb = b.step(b.start(b.system.initial_state()), 1e-2)
    assert a.stats.newton_iterations > b.stats.newton_iterations > 0
    fresh = integ.bind(_chain())
    s1 = fresh.step(fresh.start(fresh.system.initial_state()), 1e-2)
    assert np.array_equal(s1.x, sb.x) and np.array_equal(s1.v, sb.v)


@pytest.mark.parametrize("name, per_step, at_start", [("forward_euler", 1, 0), ("midpoint", 2, 0), ("rk4", 4, 0),
                                                      ("symplectic_euler", 1, 0),
                                                      ("staggered_symplectic_euler", 1, 1)])
def test_force_evaluations_are_counted(name, per_step, at_start):
    stepper = inertia.make_integrator(name).bind(_chain())
    state = stepper.start(stepper.system.initial_state())
    for _ in range(7):
        state = stepper.step(state, 1e-3)
    stats = stepper.statistics()
    assert stats.force_evaluations == 7 * per_step + at_start
    state = stepper.step(state, 1e-3)
    assert stats.force_evaluations == 7 * per_step + at_start  # a value: later steps do not change it


def test_implicit_solves_count_their_residual_evaluations():
    stepper = inertia.make_integrator("backward_euler").bind(_chain())
    state = stepper.start(stepper.system.initial_state())
    stepper.step(state, 1e-2)
    s = stepper.statistics()
    # start's acceleration, then per solve the residual, its scale and one residual per Newton iteration at least
    assert s.newton_iterations >= 1 and s.force_evaluations >= 3 + s.newton_iterations


class _KickDriftKick(Integrator):
    """A user's leapfrog, written against the contract alone: it carries its half-step velocity and the
    acceleration, declares both, and knows nothing of colliders."""

    name = "test_kick_drift_kick"
    order = 2
    family = "explicit"
    staggered = True
    carried = (V_HALF, ACCELERATION, H_PREV)
    carried_velocities = (V_HALF,)
    properties = ModelProblemLimits(exact_constant_acceleration=True, stability_omega_h=2.0, damping="none",
                                    stability_Dh=2.0, monotone_Dh=1.0)

    def start(self, stepper, state):
        a = stepper.acceleration(state.x, state.v, state.t)
        return State(state.t, state.x, state.v, {V_HALF: state.v + 0.0, ACCELERATION: a, H_PREV: 0.0})

    def step(self, stepper, state, h):
        c = state.carried
        v_half = c[V_HALF] + 0.5 * (c[H_PREV] + h) * c[ACCELERATION]
        x1 = state.x + h * v_half
        a1 = stepper.acceleration(x1, v_half, state.t + h)
        return State(state.t + h, x1, v_half + 0.5 * h * a1, {V_HALF: v_half, ACCELERATION: a1, H_PREV: h})

    def after_jump(self, stepper, state):
        return State(state.t, state.x, state.v,
                     {**state.carried, ACCELERATION: stepper.acceleration(state.x, state.carried[V_HALF], state.t)})


@pytest.fixture
def kick_drift_kick():
    """The user's method registered by name for one test (the registry is global)."""
    register(_KickDriftKick)
    yield _KickDriftKick.name
    INTEGRATORS.pop(_KickDriftKick.name)


@pytest.mark.parametrize("dt", [0.1, 0.0137, 1e-3])
def test_a_user_integrator_bounces_to_eps_to_the_2k_with_colliders(dt, kick_drift_kick):
    """The contact stage reaches the user's method only through the contract: its bounce heights are the
    closed form eps^(2k) h0 and its times of impact those of the exact bounce sequence."""
    eps = 0.5
    s = inertia.System(3)
    s.add_particles([[0.0, 1.0, 0.0]], mass=2.0)
    s.add_force(inertia.Gravity())
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], restitution=eps))
    sim = Simulation(s, kick_drift_kick, dt, 3.0, 30)
    rec = MemoryRecorder(sim.system, {}, {})
    sim.run(rec, progress=False)
    c = rec.trajectory().contacts
    hits = c["kind"] == COLLISION
    heights = (eps / (1 + eps) * c["impulse"][hits, 1] / 2.0) ** 2 / (2 * G)
    k = np.arange(1, 6)
    np.testing.assert_allclose(heights[:5], eps ** (2 * k), rtol=1e-9)
    t1 = math.sqrt(2 / G)
    np.testing.assert_allclose(c["time"][hits][1:5], t1 + np.cumsum(2 * t1 * eps ** k[:4]), rtol=1e-9)


def _impact(name):
    """A stepper and the state after a step whose end the ground corrected (a ball with drag hitting it)."""
    s = inertia.System(3)
    s.add_particles([[0.0, 0.02, 0.0]], [[0.5, -2.0, 0.0]], mass=1.0)
    s.add_force(inertia.Gravity())
    s.add_force(inertia.Drag(0.8))
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], restitution=0.7))
    sim = Simulation(s, name, 0.02, 1.0, 10)
    stepper = sim.stepper
    s0 = stepper.start(sim.system.initial_state())
    s1 = stepper.step(s0, 0.02)
    s2, events = sim.contact_stage.apply(stepper, s0, s1, 0.02)
    assert len(events.only(COLLISION)) == 1 and s2.v[0, 1] > 0.0
    return stepper, s1, s2


@pytest.mark.parametrize("name", ["trapezoidal", "central_differencing", "newmark"])
def test_newmark_re_evaluates_its_acceleration_after_an_impact(name):
    """Newmark's carried a_n is a(x_n, v_n): after the impact it is the acceleration of the corrected state,
    so the next step is the method's step from that state as if started there."""
    stepper, _, s2 = _impact(name)
    a = stepper.system.acceleration(s2.x, s2.v, s2.t)
    assert np.array_equal(s2.carried[ACCELERATION], a)
    fresh = stepper.integrator.bind(stepper.system)
    restarted = fresh.start(State(s2.t, s2.x, s2.v))
    np.testing.assert_array_equal(stepper.step(s2, 0.02).x, fresh.step(restarted, 0.02).x)


def test_leapfrog_re_evaluates_its_kick_after_an_impact():
    stepper, s1, s2 = _impact("staggered_symplectic_euler")
    dv = s2.v - s1.v
    np.testing.assert_array_equal(s2.carried[V_HALF], s1.carried[V_HALF] + dv)
    np.testing.assert_array_equal(s2.carried[ACCELERATION],
                                  stepper.system.acceleration(s2.x, s2.carried[V_HALF], s2.t))


@pytest.mark.parametrize("name", ["backward_euler", "implicit_compromise", "staggered_implicit_explicit"])
def test_a_newton_warm_start_is_left_as_it_is_after_an_impact(name):
    """What only starts Newton (the last mean acceleration) is not a function of the state: kept."""
    _, s1, s2 = _impact(name)
    np.testing.assert_array_equal(s2.carried[ACCELERATION], s1.carried[ACCELERATION])


def test_a_run_ends_at_its_duration_not_at_the_last_frame_time():
    """duration 6.3259 s at 30 fps: frames at k/30 up to 6.3 s, then one at 6.3259 s, where the run ends."""
    s = inertia.System(2)
    s.add_particles([[1.0, 0.0]], [[0.0, 1.0]], mass=1.0)
    s.add_force(inertia.PointGravity([0.0, 0.0], GM=1.0))
    sim = Simulation(s, "rk4", 1e-3, 6.3259, 30)
    rec = MemoryRecorder(sim.system, {}, {})
    end = sim.run(rec, progress=False).state
    t = np.array(rec.t)
    assert end.t == t[-1] == 6.3259
    np.testing.assert_array_equal(t[:-1], np.arange(190) / 30)
    # the circular orbit of period 2 pi: the last frame is where the exact orbit is at t = 6.3259
    np.testing.assert_allclose(end.x[0], [math.cos(6.3259), math.sin(6.3259)], atol=1e-9)
    assert inertia.simulation.frame_count(6.3259, 30) == 191 and inertia.simulation.frame_count(6.3, 30) == 190
