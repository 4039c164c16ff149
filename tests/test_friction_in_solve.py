"""friction_in_solve (inertia.solve.friction): the Coulomb friction of the last step's contacts inside the
implicit solve, checked against closed forms (sliding distance, sliding down a slope, the creep of the
smoothed sticking, the friction cone at rest) and against its Jacobian by finite differences."""
import math

import numpy as np
import pytest

import inertia
from inertia.colliders import Plane
from inertia.integrators import INTEGRATORS
from inertia.simulation import Simulation
from inertia.solve import SolveSettings
from inertia.solve.friction import SMOOTHING, SolveFriction
from inertia.trajectory import MemoryRecorder

G = 9.81
SOLVERS = [{"friction_in_solve": True},
           {"friction_in_solve": True, "nonlinear_solver": "local_global", "local_global_iterations": 50}]
IDS = ["newton", "local_global"]


def _run(system, dt, duration, solve, integrator="backward_euler"):
    sim = Simulation(system, integrator, dt, duration, 1.0 / duration, solve=solve)
    rec = MemoryRecorder(sim.system, {}, {})
    sim.run(rec, progress=False)
    return rec


def _on_plane(normal, v0=(0.0, 0.0, 0.0), mu=0.4, mus=None):
    s = inertia.System(3)
    s.add_particles([[0.0, 0.0, 0.0]], [list(v0)], mass=2.0)
    s.add_force(inertia.Gravity())
    s.add_collider(Plane([0, 0, 0], normal, friction=mu, friction_static=mus))
    return s.finalize()


@pytest.mark.parametrize("solve", SOLVERS, ids=IDS)
def test_a_particle_slides_v2_over_2_mu_g_and_stops(solve):
    """Backward Euler with the friction in the solve: v falls by mu g h a step (exact), x by h v, so the
    distance is v0^2 / (2 mu g) less at most v0 h; then the particle stops (within the smoothing speed)."""
    mu, v0, h = 0.4, 3.0, 1e-3
    rec = _run(_on_plane([0, 1, 0], (v0, 0.0, 0.0), mu), h, 1.5, solve)
    distance = rec.x[-1][0, 0]
    assert abs(distance - v0 ** 2 / (2 * mu * G)) <= v0 * h
    assert np.abs(rec.x[-1][0, 1]) < 1e-12
    assert np.linalg.norm(rec.v[-1][0]) < 1e-9


@pytest.mark.parametrize("solve", SOLVERS, ids=IDS)
def test_above_the_friction_angle_a_particle_slides_down_at_g_sin_minus_mu_g_cos(solve):
    mu, h, T = 0.3, 1e-3, 1.0
    theta = math.atan(mu) + 0.05
    n = np.array([-math.sin(theta), math.cos(theta), 0.0])
    rec = _run(_on_plane(n, mu=mu), h, T, solve)
    down = -np.array([math.cos(theta), math.sin(theta), 0.0])
    acc = G * (math.sin(theta) - mu * math.cos(theta))
    speed = float(rec.v[-1][0] @ down)
    # the first step is the stage's (no contact before it) and exact; then v rises by acc h a step
    assert speed == pytest.approx(acc * T, rel=1e-6)
    assert abs(float(rec.x[-1][0] @ n)) < 1e-12


@pytest.mark.parametrize("solve", SOLVERS, ids=IDS)
def test_below_the_friction_angle_a_particle_creeps_at_the_smoothed_sticking_speed(solve):
    """Sticking is viscous below SMOOTHING = eps: on a slope of tan(theta) < mu the particle creeps at the s
    where mu f1(s) = tan(theta), s = eps (1 - sqrt(1 - tan(theta) / mu)), not held still."""
    mu, h = 0.5, 1e-3
    theta = math.atan(mu) - 0.1
    n = np.array([-math.sin(theta), math.cos(theta), 0.0])
    rec = _run(_on_plane(n, mu=mu, mus=mu), h, 0.5, solve)
    creep = SMOOTHING * (1.0 - math.sqrt(1.0 - math.tan(theta) / mu))
    assert np.linalg.norm(rec.v[-1][0]) == pytest.approx(creep, rel=1e-6)


def _compressed_pair(solve, press=50.0, mu=0.3, K=200.0, L=0.1, m=0.01, h=1 / 240, T=0.5):
    """Two particles on the ground joined by a spring compressed by 0.2 (force 0.2 K), each pressed onto it by
    ``press`` N: Coulomb friction can hold at most mu press, less than the spring's push."""
    s = inertia.System(3)
    s.add_particles([[0.0, 0.0, 0.0], [0.8 * L, 0.0, 0.0]], mass=m)
    s.add_force(inertia.Springs([[0, 1]], K=K, rest_length=L))
    s.add_force(inertia.Gravity([0.0, -press / m, 0.0]))
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], friction=mu))
    s.finalize()
    rec = _run(s, h, T, solve)
    x, v = rec.x[-1], rec.v[-1]
    return float(np.linalg.norm(x[1] - x[0]) / L - 1.0), float(np.abs(v).max())


LOCAL_GLOBAL = {"nonlinear_solver": "local_global", "local_global_iterations": 50}


@pytest.mark.parametrize("extra", [{}, LOCAL_GLOBAL, {"contact_in_solve": True},
                                   {"contact_in_solve": True, **LOCAL_GLOBAL}],
                         ids=["newton", "local_global", "newton_held", "local_global_held"])
def test_a_compressed_spring_on_the_ground_pushes_its_ends_apart_until_friction_can_hold_it(extra):
    """At rest a Coulomb contact holds a spring force of at most mu times the normal force: |K e| <= mu press.
    The stage's friction after the solve would freeze this spring at e = -0.2 (its budget, mu times the
    normal velocity change of a step, exceeds what the stiff spring relaxes in one implicit step)."""
    mu, press, K = 0.3, 50.0, 200.0
    strain, speed = _compressed_pair({"friction_in_solve": True, **extra}, press, mu, K)
    assert abs(K * strain) <= mu * press * (1 + 1e-9)
    assert strain > -0.2 + 0.1 and speed < 1e-3
    frozen, _ = _compressed_pair(extra, press, mu, K)  # the stage alone: the defect the setting removes
    assert frozen < -0.19


def test_the_friction_jacobian_matches_finite_differences():
    s = _on_plane([0, 1, 0])
    f = SolveFriction(s, np.arange(1))
    f.begin(s.x0, 0.0, np.array([[19.62]]))
    assert f.weight == pytest.approx([0.4 * 19.62])
    c = 1e-3
    for u0 in ([3e-4, -0.1, 2e-4], [0.2, 0.05, -0.3]):  # inside and outside the smoothing speed
        u = np.array([u0])
        data = np.zeros((1, 3, 3))
        f.add_jacobian(data, np.array([0]), u, c)
        fd = np.zeros((3, 3))
        for k in range(3):
            e = np.zeros((1, 3))
            e[0, k] = 1e-7
            Rp, Rm = np.zeros((1, 3)), np.zeros((1, 3))
            f.add(u + e, Rp, c)
            f.add(u - e, Rm, c)
            fd[:, k] = (Rp - Rm)[0] / 2e-7
        np.testing.assert_allclose(data[0], fd, rtol=1e-6, atol=1e-9)
        assert np.all(np.linalg.eigvalsh(data[0]) >= -1e-12)  # symmetric positive semi-definite


@pytest.mark.parametrize("bad", [1, "yes", None])
def test_friction_in_solve_must_be_a_boolean(bad):
    with pytest.raises(inertia.SceneError, match="friction_in_solve"):
        SolveSettings(friction_in_solve=bad)


def _landing(solve, h=1e-3):
    """A particle thrown onto the ground (vx = 3, vy = -2 at impact): its x velocity after each step."""
    s = inertia.System(3)
    s.add_particles([[0.0, 0.05, 0.0]], [[3.0, -2.0, 0.0]], mass=1.0)
    s.add_force(inertia.Gravity())
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], friction=0.4))
    s.finalize()
    sim = Simulation(s, "backward_euler", h, 0.1, 1.0 / h, solve=solve)
    rec = MemoryRecorder(sim.system, {}, {})
    sim.run(rec, progress=False)
    return np.array(rec.v)[:, 0, 0]


def test_an_impact_gets_the_stages_friction_once_and_resting_contact_then_mu_g_h_a_step():
    """The landing's friction is the stage's collision response; from the next step on the particle rests,
    and the solve's friction takes mu g h a step, as the stage's would."""
    on, off = _landing({"friction_in_solve": True}), _landing({})
    hit = int(np.argmax(np.abs(np.diff(off)) > 0.1)) + 1
    assert on[hit] == off[hit] and off[hit] < 2.2  # the impact's tangential loss, mu (1 + eps) |v_N|
    np.testing.assert_allclose(np.diff(on[hit:hit + 20]), -0.4 * G * 1e-3, rtol=1e-9)


def test_a_particle_in_a_corner_gets_the_friction_of_both_surfaces():
    s = inertia.System(3)
    s.add_particles([[0.0, 0.0, 0.0]], [[0.0, 0.0, 2.0]], mass=1.0)
    s.add_force(inertia.Gravity([-5.0, -G, 0.0]))
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], friction=0.4))
    s.add_collider(Plane([0, 0, 0], [1, 0, 0], friction=0.4))
    s.finalize()
    rec = _run(s, 1e-3, 0.1, {"friction_in_solve": True})
    np.testing.assert_allclose(np.diff(np.array(rec.v)[5:50, 0, 2]), -0.4 * (G + 5.0) * 1e-3, rtol=1e-3)


def test_the_staggered_methods_frame_velocity_is_the_exact_sliding_one():
    """staggered_implicit_explicit's frame velocity comes from a half-step solve: its friction is half a step's."""
    rec = _run(_on_plane([0, 1, 0], (3.0, 0.0, 0.0)), 1e-2, 0.5, {"friction_in_solve": True},
               "staggered_implicit_explicit")
    assert rec.v[-1][0, 0] == pytest.approx(3.0 - 0.4 * G * 0.5, rel=1e-9)


@pytest.mark.parametrize("name", sorted(n for n, c in INTEGRATORS.items() if c().family != "explicit"
                                        and not c.whole_step_solve))
def test_a_method_that_carries_part_of_a_steps_force_refuses_the_friction_in_the_solve(name):
    with pytest.raises(inertia.SceneError, match="friction_in_solve needs") as info:
        inertia.make_integrator(name).with_solve(SolveSettings(friction_in_solve=True)).bind(_on_plane([0, 1, 0]))
    assert info.value.key == "run.friction_in_solve"


@pytest.mark.parametrize("name", sorted(n for n, c in INTEGRATORS.items() if c.whole_step_solve))
def test_every_method_that_takes_it_resumes_bit_for_bit_with_the_friction_in_the_solve(name):
    """The stage's velocity change, which the next step's friction reads, is carried in the State."""
    s = _on_plane([0, 1, 0], (1.0, 0.0, 0.5))
    s2 = _on_plane([0, 1, 0], (1.0, 0.0, 0.5))
    solve = {"friction_in_solve": True}
    sim = Simulation(s, name, 1e-2, 0.4, 20, solve=solve)
    full = MemoryRecorder(s, {}, {}, checkpoint_every=1)
    sim.run(full, progress=False)
    assert np.linalg.norm(full.v[-1][0]) < np.linalg.norm(full.v[0][0])  # friction acted
    rec = MemoryRecorder(s2, {}, {})
    Simulation(s2, name, 1e-2, 0.4, 20, solve=solve).run(rec, progress=False, resume=full.checkpoints[3])
    np.testing.assert_array_equal(np.array(rec.x), np.array(full.x[4:]))
    np.testing.assert_array_equal(np.array(rec.v), np.array(full.v[4:]))
