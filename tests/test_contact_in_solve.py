"""Contact inside the implicit solve (contact_in_solve, inertia.solve.hold): the held particles' optimality
conditions, the release rule, resting exactly on the surface, energy on a sphere, the setting, the solve's
start (u_b, pressing candidates held) and the impulse handed back to the contact stage."""
import numpy as np
import pytest

import inertia
from inertia.colliders import Plane, Sphere
from inertia.contact import ContactStage
from inertia.solve import ImplicitProblem, ImplicitSolver, SolveSettings
from inertia.solve.hold import handed_back
from inertia.integrators import INTEGRATORS
from inertia.integrators.base import ACCELERATION
from inertia.simulation import Simulation
from inertia.trajectory import MemoryRecorder

G = 9.81


def _held(iterations=10, rtol=1e-8, **more):
    return SolveSettings(nonlinear_solver="local_global", local_global_iterations=iterations, newton_rtol=rtol,
                         contact_in_solve=True, **more)


def _cloth_over_ground(height):
    """A 6 x 6 cloth (0.5 m square) flat at ``height`` (m) over the ground (friction 0.3), not finalized."""
    s = inertia.System(3)
    inertia.add_grid(s, "c", [0, height, 0], [0.5, 0.5], [6, 6], mass=0.2,
                     stiffness={"structural": 300, "shear": 300, "bending": 30}, damping=0.2)
    s.add_force(inertia.Gravity())
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], friction=0.3))
    return s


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
    # the returned velocity: -lambda/m n on the held particles, lambda less the (vanishing) tangential residual
    given = handed_back(R[g], n)
    np.testing.assert_allclose(given, lam, rtol=1e-8, atol=0)
    np.testing.assert_allclose(u[g], w[g] - (given / s.mass[g])[:, None] * n, rtol=0, atol=1e-12)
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
    s = _cloth_over_ground(0.05)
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
    s = _cloth_over_ground(0.05)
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


def _cloth_falling_onto_sphere(n=6, damping=0.2, K=300.0, height=0.002):
    """An n x n cloth (0.4 m square, springs K, K, K / 10) ``height`` (m; 2 mm) above the top of a unit sphere,
    falling at 2 m/s: at 1/240 s its middle is within 2 h |v_N| of the sphere (speculative candidates) and
    moves past it unconstrained."""
    s = inertia.System(3)
    inertia.add_grid(s, "c", [-0.2, 1.0 + height, -0.2], [0.4, 0.4], [n, n], mass=0.2,
                     stiffness={"structural": K, "shear": K, "bending": K / 10}, damping=damping)
    s.add_force(inertia.Gravity())
    s.add_collider(Sphere([0.0, 0.0, 0.0], 1.0, friction=0.3))
    s.finalize()
    return s, np.tile([0.0, -2.0, 0.0], (s.n, 1))


def _kkt(solver, p, u):
    """The constrained optimality conditions of the held solve's answer ``u`` (no touching candidate, so
    nothing is handed back): feasibility n . u >= b on every candidate, R = lambda n with lambda >= 0 on the
    held ones (on their bound), R = 0 on every other particle."""
    hold = solver.hold
    R = solver.residual(p, u)
    scale = float(np.abs(R).max())
    gap = hold.gap(u)
    assert np.all(gap >= -1e-12)
    held = hold.held
    assert np.abs(gap[held]).max() <= 1e-12
    lam = hold.multipliers(R)
    assert np.all(lam[held] >= -1e-9 * scale)
    g, n = hold.particles[held], hold.normals[held]
    tangential = R[g] - lam[held][:, None] * n
    others = np.setdiff1d(np.arange(len(u)), g)
    assert np.abs(tangential).max() <= 1e-8 * scale
    assert np.abs(R[others]).max() <= 1e-8 * scale


@pytest.mark.parametrize("settings", [_held(iterations=5000, rtol=1e-12), SolveSettings(newton_rtol=1e-12,
                                                                                       contact_in_solve=True)],
                         ids=["local_global", "newton"])
def test_speculative_contacts_satisfy_the_optimality_conditions(settings):
    """A cloth falling onto a sphere, one backward Euler step solved to convergence: the particles within
    2 h |v_N| of the sphere are candidates, those the unconstrained step would move past their bound end on
    it (held, pressing: lambda > 0), and the answer satisfies the bound-constrained optimality conditions."""
    s, v = _cloth_falling_onto_sphere()
    h = 1 / 240
    solver = ImplicitSolver(s, settings)
    solver.begin_step(s.x0, 0.0)
    p = ImplicitProblem(u_base=v, c=h, x_base=s.x0, alpha=h, t=h)
    u = solver.solve(p, guess=v.copy())
    hold = solver.hold
    psi = np.linalg.norm(s.x0, axis=1) - 1.0
    np.testing.assert_array_equal(hold.particles, np.flatnonzero(psi <= 2 * h * 2.0 * s.x0[:, 1] / (1 + psi)))
    assert not np.any(hold.touching) and 0 < hold.held.sum() < len(hold.rows)
    _kkt(solver, p, u)
    # a held particle's solve position is on the tangent plane at its start's closest point: outside the sphere
    g = hold.particles[hold.held]
    x1 = s.x0[g] + h * u[g]
    np.testing.assert_allclose(np.einsum("ij,ij->i", x1, hold.normals[hold.held]), 1.0, rtol=0, atol=1e-12)


def test_the_projected_iterations_lower_the_incremental_potential():
    """Undamped stiff cloth falling onto a sphere (speculative contacts), backward Euler at 1/60 s: after each
    local/global iteration of the bound-constrained solve the step's incremental potential
    Phi(u) = |u - u_b|_M^2 / 2 + V(x_b + h u) (springs and gravity) is no higher than before, and the iterate
    stays feasible. (Taking every projected L-BFGS step whole raises Phi by 28 % at some iteration here.)"""
    s, v = _cloth_falling_onto_sphere(n=10, damping=0.0, K=2000.0)
    h = 1 / 60
    p = ImplicitProblem(u_base=v, c=h, x_base=s.x0, alpha=h, t=h)

    def phi(u):
        return 0.5 * float(np.sum(s.mass[:, None] * (u - v) ** 2)) + s.potential_energy(s.x0 + h * u, h)

    values = []
    for k in range(1, 16):
        solver = ImplicitSolver(s, _held(iterations=k, rtol=1e-14))
        solver.begin_step(s.x0, 0.0)
        u = solver.solve(p, guess=v.copy())
        assert np.all(solver.hold.gap(u) >= -1e-12)
        values.append(phi(u))
    assert np.all(np.diff(values) <= 1e-12 * abs(values[0]))
    assert values[-1] < values[0]


def test_the_smoothing_sweeps_keep_every_candidate_on_or_above_its_bound():
    """A stiff wavy cloth falling onto a sphere (speculative candidates only), backward Euler at 1/60 s, one
    local/global iteration and two block-Jacobi sweeps with the contacts in the solve: every candidate ends on
    or above its bound (unprojected, a sweep moves candidates 0.04 m/s past theirs here), and a kept sweep
    lowers the incremental potential Phi(u) = |u - u_b|_M^2 / 2 + V(x_b + h u) (springs and gravity)."""
    s, v = _cloth_falling_onto_sphere(n=8, K=2000.0, height=0.006)
    s.x0 = s.x0 + 0.004 * np.sin(17 * s.x0[:, [0]] + 11 * s.x0[:, [2]]) * np.array([0.0, 1.0, 0.0])
    h = 1 / 60
    p = ImplicitProblem(u_base=v, c=h, x_base=s.x0, alpha=h, t=h)

    def phi(u):
        return 0.5 * float(np.sum(s.mass[:, None] * (u - v) ** 2)) + s.potential_energy(s.x0 + h * u, h)

    values = []
    for smoothing in (0, 2):
        solver = ImplicitSolver(s, _held(iterations=1, rtol=1e-14, local_global_smoothing=smoothing))
        solver.begin_step(s.x0, 0.0)
        u = solver.solve(p, guess=v.copy())
        hold = solver.hold
        assert len(hold.rows) > 0 and not np.any(hold.touching)
        assert np.all(hold.gap(u) >= -1e-12)
        values.append(phi(u))
    assert "sweep" in solver.local_global.last_kinds
    assert values[1] < values[0]


def test_a_cloth_falling_onto_a_sphere_gains_no_energy_over_the_impact_with_the_contacts_in_the_solve():
    """A cloth falling at 2 m/s onto a sphere (friction 0.3), backward Euler at 1/240 s solved to convergence,
    the contact stage after each step: with the contacts in the solve (speculative at the impact, then
    touching) its energy (kinetic + gravity + springs) never rises from one step to the next over the impact
    (6 steps: every particle of the middle lands), and by at most 1e-5 of its start in a step over the
    settling (60 steps), where the middle rests held on the cap by the stage's static friction while the
    edges swing. (Without the speculative candidates, or unconstrained, the stage's pushes at the impact
    make it rise.)"""
    s, v = _cloth_falling_onto_sphere()
    settings = _held(iterations=3000, rtol=1e-12)
    stepper = inertia.make_integrator("backward_euler").with_solve(settings).bind(s)
    stage = ContactStage(s)
    state = stepper.start(s.initial_state())
    state = inertia.State(0.0, state.x, v, {k: np.zeros_like(v) for k in state.carried})
    energy = [s.kinetic_energy(state.v) + s.potential_energy(state.x, 0.0)]
    h = 1 / 240
    for _ in range(60):
        state, _ = stage.apply(stepper, state, stepper.step(state, h), h)
        energy.append(s.kinetic_energy(state.v) + s.potential_energy(state.x, 0.0))
    assert stage.counts["contacts"] + stage.counts["collisions"] > 0
    assert np.all(np.diff(energy[:7]) <= 1e-12 * energy[0])
    assert np.all(np.diff(energy) <= 1e-5 * energy[0])


@pytest.mark.parametrize("solver", ["local_global", "newton"])
def test_a_falling_particle_lands_exactly_on_the_ground_in_one_step(solver):
    """A particle 1 cm above the ground falling at 3 m/s, one backward Euler step of 1/240 s: within
    2 h |v_N| = 2.5 cm it is a speculative candidate, and the unconstrained step would end 2.7 mm below the
    ground, so the solve holds it on its bound n . u = -psi / h: it ends exactly on the ground (y = 0) with
    u_y = -0.01 / h; the stage then leaves it there, slower. On a ground with restitution 0.5 it is no candidate."""
    h, y0, v0 = 1 / 240, 0.01, -3.0
    settings = _held(iterations=50, rtol=1e-14) if solver == "local_global" else SolveSettings(contact_in_solve=True)
    for restitution in (0.0, 0.5):
        s = inertia.System(3)
        s.add_particles([[0.0, y0, 0.0]], mass=1.0)
        s.add_force(inertia.Gravity())
        s.add_collider(Plane([0, 0, 0], [0, 1, 0], restitution=restitution, friction=0.3))
        s.finalize()
        stepper = inertia.make_integrator("backward_euler").with_solve(settings).bind(s)
        state = stepper.start(s.initial_state())
        state = inertia.State(0.0, state.x, np.array([[0.0, v0, 0.0]]), {k: np.zeros((1, 3)) for k in state.carried})
        new = stepper.step(state, h)
        if restitution == 0.0:
            assert stepper.solver.hold.particles.tolist() == [0] and stepper.solver.hold.held[0]
            np.testing.assert_allclose(new.v[0], [0.0, -y0 / h, 0.0], rtol=0, atol=1e-12)
            assert abs(new.x[0, 1]) <= 1e-15
            after, _ = ContactStage(s).apply(stepper, state, new, h)
            assert 0.0 <= after.x[0, 1] <= 1e-15 and after.v[0, 1] > -y0 / h
        else:
            assert len(stepper.solver.hold.rows) == 0
            np.testing.assert_allclose(new.v[0, 1], v0 - h * G, rtol=0, atol=1e-12)


@pytest.mark.parametrize("bad", [1, "yes", None])
def test_contact_in_solve_must_be_a_boolean(bad):
    with pytest.raises(inertia.SceneError, match="contact_in_solve must be true or false"):
        SolveSettings(contact_in_solve=bad)


@pytest.mark.parametrize("collider", [Plane([0, 0, 0], [0, 1, 0], friction=0.3), Sphere([0.0, -1.0, 0.0], 1.0, friction=0.3)],
                         ids=["plane", "sphere"])
def test_a_particle_the_solve_landed_is_not_impacted_a_second_time_by_the_stage(collider):
    """A particle 2 mm above a ground (or a unit sphere's top) falling at 3 m/s, one backward Euler step of
    1/240 s: the solve holds it on n . u = -psi / h, so it ends on the tangent plane at y = 0 with
    u_y = -0.002 / h. The curved path through the step's ends, x(tau) = x0 + (v0 + v1)/2 tau + (v1 - v0)/(2 h)
    tau^2, starts at (v0 + v1)/2 and dips 0.5 mm below that plane; the stage follows the chord the solve
    declares instead (StepPath.chord): its one impact is the landing at the step's end, which stops it on
    the surface, and no energy is gained (along the curved path the stage would stop it at the dip and throw
    it up with the path's acceleration). Unconstrained, or by the trapezoidal rule (whose position is not
    x0 + alpha u), the same step has no chord."""
    h, y0, v0 = 1 / 240, 0.002, -3.0
    s = inertia.System(3)
    s.add_particles([[0.0, y0, 0.0]], mass=1.0)
    s.add_force(inertia.Gravity())
    s.add_collider(collider)
    s.finalize()
    stepper = inertia.make_integrator("backward_euler").with_solve(_held(iterations=50, rtol=1e-14)).bind(s)
    state = stepper.start(s.initial_state())
    state = inertia.State(0.0, state.x, np.array([[0.0, v0, 0.0]]), {k: np.zeros((1, 3)) for k in state.carried})
    new = stepper.step(state, h)
    np.testing.assert_allclose(new.v[0], [0.0, -y0 / h, 0.0], rtol=0, atol=1e-12)
    v1 = new.v[0, 1]
    lowest = y0 - (0.5 * (v0 + v1)) ** 2 * h / (2.0 * (v1 - v0))  # the curved path's lowest point
    assert lowest < -4e-4
    path = stepper.path(state, new, h)
    assert path.chord.tolist() == [0]
    assert stepper.path(state, inertia.State(new.t, new.x.copy(), new.v, new.carried), h).chord is None
    after, events = ContactStage(s).apply(stepper, state, new, h)
    # the one impact is the landing at the step's end: the normal velocity stopped there, nothing thrown up
    assert events.time.tolist() == [h] and abs(after.x[0, 1]) <= 1e-15 and after.x[0, 0] == 0.0
    np.testing.assert_allclose(after.v[0], [0.0, 0.0, 0.0], rtol=0, atol=1e-12)
    energy = [s.kinetic_energy(x.v) + s.potential_energy(x.x, 0.0) for x in (state, after)]
    assert energy[1] < energy[0]
    # the next step, the particle far above the ground: no candidates, so no chord (not the last step's)
    high = inertia.State(after.t, after.x + [0.0, 1.0, 0.0], after.v, after.carried)
    assert stepper.path(high, stepper.step(high, h), h).chord is None
    for other in (inertia.make_integrator("backward_euler").with_solve(SolveSettings(nonlinear_solver="local_global")),
                  inertia.make_integrator("trapezoidal").with_solve(_held(iterations=50, rtol=1e-14))):
        free = other.bind(s)
        s0 = free.start(s.initial_state())
        s0 = inertia.State(0.0, s0.x, np.array([[0.0, v0, 0.0]]), {k: np.zeros((1, 3)) for k in s0.carried})
        assert free.path(s0, free.step(s0, h), h).chord is None


@pytest.mark.parametrize("settings", [_held(), SolveSettings(contact_in_solve=True)], ids=["local_global", "newton"])
def test_a_cloth_resting_on_the_ground_after_a_landing_stays_at_rest(settings):
    """A cloth at rest on the ground whose backward Euler step carries a landing's deceleration (320 m/s^2
    upward, which the method's guess v + h/2 a extrapolates): the solve starts from u_b = 0 with every
    particle on its bound and pressed (lambda = m g h) held, so its answer is exact at once, u = 0 on the
    plane, and it hands back -g h n; the stage then leaves the cloth exactly where it was, at rest (no energy)."""
    s = _cloth_over_ground(0.0)
    s.finalize()
    h = 1 / 240
    stepper = inertia.make_integrator("backward_euler").with_solve(settings).bind(s)
    state = stepper.start(s.initial_state())
    landing = np.tile([0.0, 320.0, 0.0], (s.n, 1))
    state = inertia.State(0.0, state.x, np.zeros_like(state.x), {ACCELERATION: landing})
    new = stepper.step(state, h)
    hold = stepper.solver.hold
    assert len(hold.rows) == s.n and np.all(hold.held) and np.all(hold.touching)
    np.testing.assert_allclose(new.v, np.tile([0.0, -G * h, 0.0], (s.n, 1)), rtol=0, atol=1e-12)
    after, _ = ContactStage(s).apply(stepper, state, new, h)
    np.testing.assert_array_equal(after.x, state.x)
    np.testing.assert_allclose(after.v, 0.0, rtol=0, atol=1e-12)


def test_the_solve_with_candidates_does_not_depend_on_the_methods_guess():
    """A cloth falling onto a sphere (speculative candidates), one step of 3 local/global iterations: the
    answer is the same from the guess u_b and from a guess far off (the start is u_b either way); without
    contact_in_solve the guess changes the unconverged answer."""
    s, v = _cloth_falling_onto_sphere()
    h = 1 / 240
    p = ImplicitProblem(u_base=v, c=h, x_base=s.x0, alpha=h, t=h)
    off = v + 0.7 * np.sin(9 * s.x0[:, [0]] + 5 * s.x0[:, [2]]) * np.array([0.0, 1.0, 0.0])
    answers = {}
    for held in (True, False):
        solver = ImplicitSolver(s, SolveSettings(nonlinear_solver="local_global", local_global_iterations=3,
                                                 newton_rtol=1e-14, contact_in_solve=held))
        for name, guess in (("base", v), ("off", off)):
            solver.begin_step(s.x0, 0.0)
            answers[held, name] = solver.solve(p, guess=guess.copy())
        if held:
            assert len(solver.hold.rows) > 0
    np.testing.assert_array_equal(answers[True, "base"], answers[True, "off"])
    assert np.abs(answers[False, "base"] - answers[False, "off"]).max() > 1e-6


def test_the_hand_back_is_the_multiplier_less_the_tangential_residual():
    """handed_back: n . R less |R - (n . R) n|, never below 0 (closed forms)."""
    n = np.array([[0.0, 1.0, 0.0]] * 4)
    R = np.array([[0.0, 2.0, 0.0], [0.3, 2.0, 0.4], [0.0, 0.3, 1.0], [0.0, -1.0, 0.0]])
    np.testing.assert_allclose(handed_back(R, n), [2.0, 1.5, 0.0, 0.0], rtol=0, atol=1e-15)


def test_a_cloth_on_a_sphere_is_handed_back_a_bounded_non_negative_impulse():
    """An 8 x 8 cloth laid over a sphere, one backward Euler step of 1/60 s: converged (5000 iterations) the
    touching held particles are handed back their multiplier n . R (the tangential residual vanishes);
    unconverged (2 iterations) n . R is above that multiplier on every one of them (mostly the solve's
    error), and the hand-back, exactly handed_back of their residual, lies between 0 and the converged
    multiplier."""
    s = _cloth_on_sphere()
    h = 1 / 60
    v = np.zeros_like(s.x0)
    p = ImplicitProblem(u_base=v, c=h, x_base=s.x0, alpha=h, t=h)
    out = {}
    for iterations, rtol in ((5000, 1e-13), (2, 1e-14)):
        solver = ImplicitSolver(s, _held(iterations=iterations, rtol=rtol))
        solver.begin_step(s.x0, 0.0)
        u = solver.solve(p, guess=v.copy())
        hold = solver.hold
        back = hold.held & hold.touching
        g, n = hold.particles[back], hold.normals[back]
        w = u.copy()  # the solve's own iterate: the hand-back removed
        w[g] -= np.einsum("ij,ij->i", w[g], n)[:, None] * n
        R = solver.residual(p, w)
        given = -s.mass[g] * np.einsum("ij,ij->i", u[g] - w[g], n)
        np.testing.assert_allclose(given, handed_back(R[g], n), rtol=0, atol=1e-12)
        out[iterations] = g, given, np.einsum("ij,ij->i", R[g], n)
    g, given, lam = out[5000]
    assert len(g) > 0 and np.all(lam > 0.0)
    np.testing.assert_allclose(given, lam, rtol=1e-9, atol=0)
    g2, given2, lam2 = out[2]
    np.testing.assert_array_equal(g2, g)
    assert np.all(lam2 > lam)
    assert np.all(given2 >= -1e-15) and np.all(given2 <= lam + 1e-15)


class _GravityNotLinearInV(inertia.Gravity):
    """Gravity, undeclared linear in v: every method's solve is a nonlinear one (as a python force's is)."""

    linear_in_v = False


@pytest.mark.parametrize("name", sorted(n for n, c in INTEGRATORS.items() if c().family != "explicit"))
def test_only_a_method_that_declares_the_chord_names_one(name):
    """A particle on the ground leaving it (a candidate the solve does not hold): only backward Euler, which
    declares its solve's position the step's end (ImplicitProblem.chord), names it on the chord; no other
    implicit or mixed method does, whatever its problem looks like (staggered implicit/explicit solves with
    x_base = x0 too)."""
    h = 1 / 240
    s = inertia.System(3)
    s.add_particles([[0.0, 0.0, 0.0]], [[1.0, 1.0, 0.0]], mass=1.0)
    s.add_force(_GravityNotLinearInV())
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], friction=0.3))
    s.finalize()
    stepper = inertia.make_integrator(name).with_solve(_held(iterations=50, rtol=1e-14)).bind(s)
    state = stepper.start(s.initial_state())
    chord = stepper.path(state, stepper.step(state, h), h).chord
    assert (chord.tolist() if chord is not None else None) == ([0] if name == "backward_euler" else None)
