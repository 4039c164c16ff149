"""Contact inside the implicit solve (contact_in_solve, inertia.solve.hold): the held particles' optimality
conditions, the release rule, resting exactly on the surface, energy on a sphere, and the setting."""
import numpy as np
import pytest

import inertia
from inertia.colliders import Plane, Sphere
from inertia.contact import ContactStage
from inertia.solve import ImplicitProblem, ImplicitSolver, SolveSettings
from inertia.simulation import Simulation
from inertia.trajectory import MemoryRecorder

G = 9.81


def _held(iterations=10, rtol=1e-8, **more):
    return SolveSettings(nonlinear_solver="local_global", local_global_iterations=iterations, newton_rtol=rtol,
                         contact_in_solve=True, **more)


def _cloth_on_sphere(n=8):
    """An n x n cloth (0.6 m square) laid over the top of a unit-radius sphere: the middle rests on it."""
    s = inertia.System(3)
    inertia.add_grid(s, "c", [-0.3, 1.0, -0.3], [0.6, 0.6], [n, n], mass=0.2,
                     stiffness={"structural": 300, "shear": 300, "bending": 30}, damping=0.2)
    s.add_force(inertia.Gravity())
    s.add_collider(Sphere([0.0, 0.0, 0.0], 1.0, friction=0.3))
    s.finalize()
    # the particles within 0.2 m of the axis on the sphere, the rest a little above it
    r = np.linalg.norm(s.x0, axis=1)
    s.x0 = s.x0 / r[:, None] * np.where(np.hypot(s.x0[:, 0], s.x0[:, 2]) < 0.2, 1.0, 1.0 + 1e-3)[:, None]
    return s


@pytest.mark.parametrize("settings", [_held(iterations=5000, rtol=1e-13), SolveSettings(newton_rtol=1e-12,
                                                                                       contact_in_solve=True)],
                         ids=["local_global", "newton"])
def test_the_converged_held_solve_satisfies_the_constrained_optimality_conditions(settings):
    """Iterated to convergence: R = lambda n on the held particles with lambda >= 0, R = 0 elsewhere, the held
    normal velocity the surface's (0), so each held particle ends outside the sphere; the returned velocities carry
    -lambda / m n, and the held set is the particles pressed into the sphere (those touching it: all on the
    top, where gravity presses). Local/global iterations and Newton (exact Jacobian restricted to the free
    directions) both."""
    s = _cloth_on_sphere()
    solver = ImplicitSolver(s, settings)
    h = 1 / 60
    v = np.zeros_like(s.x0)
    solver.begin_step(s.x0, 0.0)
    p = ImplicitProblem(u_base=v, c=h, x_base=s.x0, alpha=h, t=h)
    u = solver.solve(p, guess=v.copy())
    hold = solver.hold
    assert hold.held.sum() == len(hold.rows) > 0
    touching = np.flatnonzero(np.abs(np.linalg.norm(s.x0, axis=1) - 1.0) < 1e-12)
    np.testing.assert_array_equal(hold.particles, touching)
    # the solve's own iterate: the returned velocities with the held particles' normal parts removed
    g, n = hold.particles, hold.normals
    w = u.copy()
    w[g] -= np.einsum("ij,ij->i", w[g], n)[:, None] * n
    R = solver.residual(p, w)
    lam = np.einsum("ij,ij->i", R[g], n)
    scale = float(np.abs(R).max())
    assert np.all(lam > 0.0)
    tangential = R[g] - lam[:, None] * n
    others = np.setdiff1d(np.arange(s.n), g)
    assert np.abs(tangential).max() <= 1e-9 * scale
    assert np.abs(R[others]).max() <= 1e-9 * scale
    # the returned velocity: -lambda/m n on the held particles
    np.testing.assert_allclose(u[g], w[g] - (lam / s.mass[g])[:, None] * n, rtol=0, atol=1e-12)
    x1 = s.x0[g] + h * w[g]  # on the tangent planes of a convex surface: outside it
    assert np.all(np.linalg.norm(x1, axis=1) >= 1.0 - 1e-12)


def test_a_particle_pulled_away_is_released_and_leaves_the_surface():
    """A particle on the ground pulled up by a spring stronger than its weight, started from a guess that
    moves it into the ground: the solve first holds it, then releases it (the multiplier would pull), and
    its answer is the unconstrained one; stepped, it leaves the ground."""
    s = inertia.System(3)
    s.add_particles([[0.0, 0.0, 0.0]], mass=1.0)
    s.add_force(inertia.Gravity())
    s.add_force(inertia.Anchor([0], K=50.0, target=[[0.0, 1.0, 0.0]], rest_length=0.0))
    s.add_collider(Plane([0, 0, 0], [0, 1, 0]))
    s.finalize()
    h = 0.01
    p = ImplicitProblem(u_base=np.zeros((1, 3)), c=h, x_base=s.x0, alpha=h, t=h)
    free = ImplicitSolver(s, SolveSettings(nonlinear_solver="local_global", local_global_iterations=200,
                                           newton_rtol=1e-14))
    held = ImplicitSolver(s, _held(iterations=200, rtol=1e-14))
    held.begin_step(s.x0, 0.0)
    assert held.hold.particles.tolist() == [0]
    guess = np.array([[0.0, -1.0, 0.0]])
    u = held.solve(p, guess=guess.copy())
    assert not held.hold.held[0]
    # the unconstrained answer: (m + h^2 K) u = h (K (1 - 0) - m g) in y
    expected = h * (50.0 - G) / (1.0 + h * h * 50.0)
    np.testing.assert_allclose(u, free.solve(p, guess=guess.copy()), rtol=0, atol=1e-12)
    np.testing.assert_allclose(u[0], [0.0, expected, 0.0], rtol=0, atol=1e-12)
    stepper = inertia.make_integrator("backward_euler").with_solve(_held()).bind(s)
    stage = ContactStage(s)
    state = stepper.start(s.initial_state())
    new, _ = stage.apply(stepper, state, stepper.step(state, h), h)
    assert new.x[0, 1] > 0.0 and new.v[0, 1] > 0.0


@pytest.mark.parametrize("spec, solver", [("backward_euler", "local_global"), ("implicit_compromise", "local_global"),
                                          ("trapezoidal", "local_global"), ("backward_euler", "newton")])
def test_a_cloth_dropped_on_the_ground_rests_exactly_on_it(spec, solver):
    """A cloth falls onto the ground and settles: at the end every particle is exactly on it (y = 0) with
    zero normal velocity, none below it at any frame; with the solve holding the contacts."""
    s = inertia.System(3)
    inertia.add_grid(s, "c", [0, 0.05, 0], [0.5, 0.5], [6, 6], mass=0.2,
                     stiffness={"structural": 300, "shear": 300, "bending": 30}, damping=0.2)
    s.add_force(inertia.Gravity())
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], friction=0.3))
    settings = _held(iterations=20) if solver == "local_global" else SolveSettings(contact_in_solve=True)
    integ = inertia.make_integrator(spec).with_solve(settings)
    sim = Simulation(s, integ, 1 / 240, 1.0, 20)
    rec = MemoryRecorder(sim.system, {}, {})
    sim.run(rec, progress=False)
    traj = rec.trajectory()
    assert traj.x[..., 1].min() >= 0.0
    assert np.all(traj.x[-1, :, 1] == 0.0)
    assert np.all(traj.v[-1, :, 1] == 0.0)
    assert sim.contact_stage.counts["contacts"] > 0 and np.all(sim.stepper.solver.hold.held)


def test_a_wavy_cloth_settling_on_the_ground_never_gains_energy():
    """A wavy cloth settles on the ground (friction 0.3), backward Euler with the contacts held in the solve,
    iterated to convergence: its energy (kinetic + gravity + springs) never rises from one step to the next,
    and it ends flat on the ground."""
    s = inertia.System(3)
    inertia.add_grid(s, "c", [0, 0.05, 0], [0.5, 0.5], [6, 6], mass=0.2,
                     stiffness={"structural": 300, "shear": 300, "bending": 30}, damping=0.2)
    s.add_force(inertia.Gravity())
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], friction=0.3))
    s.finalize()
    s.x0 = s.x0 + 0.01 * np.sin(7 * s.x0[:, [0]] + 3 * s.x0[:, [2]]) * np.array([0.0, 1.0, 0.0])
    stepper = inertia.make_integrator("backward_euler").with_solve(_held(iterations=500, rtol=1e-10)).bind(s)
    stage = ContactStage(s)
    state = stepper.start(s.initial_state())
    energy = [sum(s.energy(state))]
    for _ in range(240):
        before = state
        state, _ = stage.apply(stepper, before, stepper.step(before, 1 / 240), 1 / 240)
        energy.append(sum(s.energy(state)))
    assert np.all(np.diff(energy) <= 1e-12 * energy[0])
    assert energy[-1] < 0.01 * energy[0]
    assert np.all(state.x[:, 1] == 0.0)


@pytest.mark.parametrize("bad", [1, "yes", None])
def test_contact_in_solve_must_be_a_boolean(bad):
    with pytest.raises(inertia.SceneError, match="contact_in_solve must be true or false"):
        SolveSettings(contact_in_solve=bad)
