"""Colliders, continuous detection, restitution, Coulomb friction, resting contact, moving objects, repulsion."""
import math

import numpy as np
import pytest

import inertia
from inertia.colliders import Box, Capsule, Mesh, Plane, Sphere
from inertia.events import COLLISION, CONTACT
from inertia.forces import Repulsion
from inertia.integrators import INTEGRATORS
from inertia.simulation import Simulation
from inertia.trajectory import MemoryRecorder

G = 9.81
# methods exact on constant acceleration, one per family at least (the table's "exact on a = g")
EXACT = [n for n, c in sorted(INTEGRATORS.items()) if c().properties.exact_constant_acceleration]
FAMILIES = {"explicit": "symplectic_euler", "staggered": "staggered_symplectic_euler",
            "mixed": "staggered_implicit_explicit", "newmark": "central_differencing",
            "implicit": "backward_euler", "compromise": "implicit_compromise"}


def _run(system, integ, dt, duration, fps=30.0):
    sim = Simulation(system, integ, dt, duration, fps)
    rec = MemoryRecorder(sim.system, {}, {})
    result = sim.run(rec, progress=False)
    return rec.trajectory(), sim, result


def _ball(y0=1.0, v=(0.0, 0.0, 0.0), dim=3, gravity=True):
    s = inertia.System(dim)
    x = [0.0] * dim
    x[1] = y0
    s.add_particles([x], [list(v)[:dim]], mass=2.0)
    if gravity:
        s.add_force(inertia.Gravity(None if dim == 3 else [0.0, -G]))
    return s


@pytest.mark.parametrize("integ", EXACT)
@pytest.mark.parametrize("dt", [0.1, 0.0137, 1e-3])
def test_bounce_heights_are_eps_to_the_2k(integ, dt):
    eps = 0.5
    s = _ball()
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], restitution=eps))
    traj, _, _ = _run(s, integ, dt, 3.0)
    c = traj.contacts
    hits = c["kind"] == COLLISION
    jn = c["impulse"][hits, 1]
    heights = (eps / (1 + eps) * jn / 2.0) ** 2 / (2 * G)  # rebound speed eps |v_N|, J = m (1 + eps) |v_N|
    k = np.arange(1, 6)
    np.testing.assert_allclose(heights[:5], eps ** (2 * k) * 1.0, rtol=1e-9)
    # between impacts the ball flies freely: its times of impact are those of the exact bounce sequence
    t1 = math.sqrt(2 / G)
    expected = t1 + np.cumsum(2 * t1 * eps ** k[:4])
    np.testing.assert_allclose(c["time"][hits][1:5], expected, rtol=1e-9)


@pytest.mark.parametrize("integ", ["rk4", "trapezoidal"])
def test_run_drops_a_system_built_in_code_that_bounces_to_eps_squared_h0(integ):
    """inertia.run runs a System built in code, with its ground, to a Trajectory in one call: between the k-th
    and the next impact every frame has y + v_y^2 / (2 g) = eps^(2 k) h0 (free flight, exact for a method exact
    on constant acceleration), and its summary counts the steps and the collisions."""
    eps, h0 = 0.5, 1.0
    s = inertia.System(2)
    s.add_particles([[0.0, h0]], mass=1.0)
    s.add_force(inertia.Gravity([0.0, -G]))
    s.add_collider(Plane([0.0, 0.0], [0.0, 1.0], restitution=eps))
    traj = inertia.run(s, integrator=integ, dt=1e-3, duration=2.0, fps=100)
    assert isinstance(traj, inertia.Trajectory) and traj.x.shape == (201, 1, 2)
    hits = traj.contacts["time"][traj.contacts["kind"] == COLLISION]
    assert len(hits) >= 4 and traj.summary["steps"] == 2000 and traj.summary["contact"]["collisions"] >= 4
    apex = traj.x[:, 0, 1] + traj.v[:, 0, 1] ** 2 / (2 * G)
    for k in range(4):
        start = hits[k - 1] if k else -1.0
        flight = (traj.t > start + 1e-9) & (traj.t < hits[k] - 1e-9)
        assert flight.sum() >= 5
        np.testing.assert_allclose(apex[flight], eps ** (2 * k) * h0, rtol=1e-9, err_msg=f"flight {k}")


@pytest.mark.parametrize("integ", sorted(INTEGRATORS))
def test_inelastic_ball_comes_to_rest_exactly_on_the_ground(integ):
    s = _ball(0.7)
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], restitution=0.0))
    traj, _, _ = _run(s, integ, 1e-3, 1.0)
    assert traj.x[-1, 0, 1] == 0.0
    assert np.all(traj.x[:, 0, 1] >= 0.0)
    assert np.all(traj.x[-5:, 0, :] == traj.x[-1, 0, :])


@pytest.mark.parametrize("integ", sorted(INTEGRATORS))
@pytest.mark.parametrize("shape", ["box", "mesh"])
def test_fast_particle_never_passes_a_thin_wall(integ, shape, tmp_path):
    """1000 m/s at a 1 cm box (and a 1 mm closed mesh wall): continuous detection stops it at every step."""
    s = inertia.System(3)
    s.add_particles([[0.0, 0.3, 0.1]], [[1000.0, 0.0, 3.0]], mass=1.0)
    s.add_force(inertia.Gravity())
    if shape == "box":
        wall = Box([1.0, 0.0, 0.0], [0.005, 2.0, 2.0], restitution=0.3)
    else:
        import trimesh
        path = tmp_path / "wall.stl"
        slab = trimesh.creation.box([0.001, 4.0, 4.0])
        slab.apply_translation([1.0, 0.0, 0.0])
        slab.export(path)
        wall = Mesh(path, restitution=0.3)
    s.add_collider(wall)
    traj, sim, _ = _run(s, integ, 1e-2, 0.2, fps=100)
    near_face = 1.0 - (0.005 if shape == "box" else 0.0005)
    assert np.all(traj.x[:, 0, 0] <= near_face + 1e-9)
    hits = traj.contacts["kind"] == COLLISION
    assert hits.sum() >= 1
    assert traj.x[-1, 0, 0] < 0.5  # it came back


@pytest.mark.parametrize("integ", ["symplectic_euler", "trapezoidal", "staggered_implicit_explicit",
                                   "backward_euler", "rk4"])
def test_sliding_stops_after_v2_over_2_mu_g(integ):
    mu, v0 = 0.4, 3.0
    s = _ball(0.0, (v0, 0.0, 0.0))
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], friction=mu))
    traj, _, _ = _run(s, integ, 1e-3, 1.5)
    distance = traj.x[-1, 0, 0]
    assert distance == pytest.approx(v0 ** 2 / (2 * mu * G), rel=1e-6)
    assert np.all(traj.x[:, 0, 1] == 0.0)
    assert np.all(traj.v[-1] == 0.0) or np.abs(traj.v[-1]).max() < 1e-12


def _slope(theta, mu, mus, integ, duration=1.0):
    n = np.array([-math.sin(theta), math.cos(theta), 0.0])
    s = _ball(0.0)
    s.add_collider(Plane([0, 0, 0], n, friction=mu, friction_static=mus))
    traj, _, _ = _run(s, integ, 1e-3, duration)
    along = np.array([math.cos(theta), math.sin(theta), 0.0])
    return traj, traj.x[:, 0] @ along, traj.x[:, 0] @ n


@pytest.mark.parametrize("integ", ["symplectic_euler", "trapezoidal", "staggered_implicit_explicit"])
def test_static_friction_holds_below_atan_mu_static_and_slides_above(integ):
    mu, mus = 0.3, 0.5
    below = math.atan(mus) - 0.02
    traj, s, y = _slope(below, mu, mus, integ)
    assert np.abs(s).max() < 1e-12 and np.abs(y).max() < 1e-12
    above = math.atan(mus) + 0.02
    T = 1.0
    traj, s, y = _slope(above, mu, mus, integ, T)
    acc = G * (math.sin(above) - mu * math.cos(above))
    # downhill is -along: the particle slides down the slope with a = g (sin theta - mu cos theta)
    assert -s[-1] == pytest.approx(0.5 * acc * T * T, rel=1e-9)
    assert np.abs(y).max() < 1e-12


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_resting_contact_does_not_move_or_gain_energy(family):
    """A ball dropped into a bowl of ground + sphere + box with friction settles; then it moves less than
    1e-12 m per step for 10^4 steps, and the energy never rises at a frame."""
    s = _ball(0.5, (0.4, 0.0, 0.1))
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], restitution=0.4, friction=0.5))
    s.add_collider(Sphere([0.6, 0.0, 0.0], 0.3, restitution=0.6, friction=0.2))
    s.add_collider(Box([-0.3, 0.2, 0.0], [0.05, 0.2, 0.5], restitution=0.7, friction=0.1))
    integ = FAMILIES[family]
    sim = Simulation(s, integ, 1e-3, 3.0, 100)
    rec = MemoryRecorder(sim.system, {}, {})
    sim.run(rec, progress=False)
    traj = rec.trajectory()
    energy = traj.energy
    assert np.all(np.diff(energy) <= 1e-9 * abs(energy[0]))
    state = sim.stepper.start(inertia.State(traj.t[-1], traj.x[-1].copy(), traj.v[-1].copy()))
    start = state.x.copy()
    worst = 0.0
    for _ in range(10_000):
        before = state
        state = sim.stepper.step(state, 1e-3)
        state, _ = sim.contact_stage.apply(sim.stepper, before, state, 1e-3)
        worst = max(worst, float(np.abs(state.x - before.x).max()))
    assert worst < 1e-12
    assert np.abs(state.x - start).max() < 1e-12


def test_moving_platform_carries_a_resting_particle_along():
    V = np.array([1.5, 0.0, 0.0])
    s = _ball(0.0)
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], friction=0.5, velocity=V))
    traj, _, _ = _run(s, "trapezoidal", 1e-3, 1.0)
    # kinetic friction mu g accelerates it to the platform's speed in V / (mu g), then it sticks
    ts = 1.5 / (0.5 * G)
    assert np.allclose(traj.v[-1, 0], V, atol=1e-12)
    assert traj.x[-1, 0, 0] == pytest.approx(0.5 * 0.5 * G * ts ** 2 + 1.5 * (1.0 - ts), rel=1e-9)
    assert np.all(traj.x[:, 0, 1] == 0.0)


@pytest.mark.parametrize("eps", [0.0, 0.8, 1.0])
def test_moving_paddle_gives_the_relative_velocity_rule(eps):
    V = np.array([-2.0, 0.0, 0.0])
    s = _ball(0.0, (0.0, 0.0, 0.0), gravity=False)
    s.add_collider(Box([1.0, 0.0, 0.0], [0.1, 0.5, 0.5], restitution=eps, friction=0.0, velocity=V))
    traj, _, _ = _run(s, "symplectic_euler", 1e-3, 1.0)
    np.testing.assert_allclose(traj.v[-1, 0], (1 + eps) * V, rtol=1e-12, atol=1e-12)
    hit = traj.contacts["time"][traj.contacts["kind"] == COLLISION]
    assert hit[0] == pytest.approx(0.9 / 2.0, rel=1e-12)


def test_rotating_collider_gives_surface_velocity():
    """A particle resting on a turntable (a plane spinning about its normal) with friction ends up moving
    with the table's surface: v = omega x r."""
    w = np.array([0.0, 2.0, 0.0])
    sysm = inertia.System(3)
    sysm.add_particles([[0.5, 0.0, 0.0]], mass=1.0)
    sysm.add_force(inertia.Gravity())
    sysm.add_collider(Plane([0, 0, 0], [0, 1, 0], friction=2.0, angular_velocity=w))
    traj, _, _ = _run(sysm, "trapezoidal", 1e-4, 0.2)
    r = traj.x[-1, 0]
    assert np.abs(traj.v[-1, 0] - np.cross(w, r)).max() < 2e-2 * 1.0
    assert np.linalg.norm(r) == pytest.approx(0.5, rel=2e-2)


# ---- geometry --------------------------------------------------------------------------------------------
def _shapes(dim=3):
    if dim == 2:
        return [Plane([0, 0.1], [0.3, 1.0]), Sphere([0.1, 0.2], 0.5), Box([0.1, 0.0], [0.3, 0.2], rotation=0.4),
                Capsule([-0.2, 0.0], [0.3, 0.2], 0.25)]
    import trimesh
    ico = trimesh.creation.icosphere(2, 0.6)
    return [Plane([0, 0.1, 0], [0.3, 1.0, -0.2]), Sphere([0.1, 0.2, 0.0], 0.5),
            Box([0.1, 0.0, 0.0], [0.3, 0.2, 0.4], rotation=[0.2, -0.5, 0.3]),
            Capsule([-0.2, 0.0, 0.1], [0.3, 0.2, -0.1], 0.25),
            Mesh(vertices=ico.vertices, faces=ico.faces)]


def _smooth_here(col, x, r=2e-3):
    """Points where the normal is continuous nearby (off a box's edges and medial planes)."""
    _, n = col.distance(x, 0.0)
    ok = np.ones(len(x), dtype=bool)
    for j in range(x.shape[1]):
        for sgn in (-1, 1):
            d = np.zeros(x.shape[1])
            d[j] = sgn * r
            ok &= np.linalg.norm(col.distance(x + d, 0.0)[1] - n, axis=1) < 0.05
    return ok


@pytest.mark.parametrize("dim", [2, 3])
def test_normals_and_hessians_match_finite_differences(dim):
    rng = np.random.default_rng(3)
    for col in _shapes(dim):
        x = rng.uniform(-1.2, 1.2, (40, dim))
        phi, n = col.distance(x, 0.0)
        keep = (np.abs(phi) > 0.05) & _smooth_here(col, x)
        x, phi, n = x[keep], phi[keep], n[keep]
        e = 1e-6
        for j in range(dim):
            d = np.zeros(dim)
            d[j] = e
            fd = (col.distance(x + d, 0.0)[0] - col.distance(x - d, 0.0)[0]) / (2 * e)
            np.testing.assert_allclose(fd, n[:, j], atol=1e-5, err_msg=col.type_name)
            if col.type_name != "mesh":
                fdn = (col.distance(x + d, 0.0)[1] - col.distance(x - d, 0.0)[1]) / (2 * e)
                np.testing.assert_allclose(col.hessian(x, 0.0)[:, :, j], fdn, atol=1e-4, err_msg=col.type_name)
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)


def test_mesh_sign_matches_an_analytic_sphere():
    import trimesh
    ico = trimesh.creation.icosphere(4, 1.0)
    mesh = Mesh(vertices=ico.vertices, faces=ico.faces)
    x = np.random.default_rng(0).uniform(-1.5, 1.5, (300, 3))
    r = np.linalg.norm(x, axis=1)
    x = x[np.abs(r - 1) > 0.02]
    phi, _ = mesh.distance(x, 0.0)
    np.testing.assert_array_equal(phi < 0, np.linalg.norm(x, axis=1) < 1)
    np.testing.assert_allclose(phi, np.linalg.norm(x, axis=1) - 1, atol=5e-3)


def test_open_mesh_and_bad_values_are_refused(tmp_path):
    import trimesh
    open_mesh = trimesh.creation.box([1, 1, 1])
    open_mesh.update_faces(np.arange(len(open_mesh.faces) - 2))
    path = tmp_path / "open.obj"
    open_mesh.export(path)
    with pytest.raises(inertia.SceneError, match="open"):
        Mesh(path)
    for kwargs, key in (({"restitution": 1.5}, "restitution"), ({"friction": -1}, "friction"),
                        ({"friction": 0.5, "friction_static": 0.2}, "friction_static")):
        with pytest.raises(inertia.SceneError) as err:
            Plane([0, 0, 0], [0, 1, 0], **kwargs)
        assert err.value.key == key
    with pytest.raises(inertia.SceneError, match="radius"):
        Sphere([0, 0, 0], -1.0)


# ---- 2-D -------------------------------------------------------------------------------------------------
def test_2d_ball_bounces_in_a_corner_of_line_and_circle():
    s = _ball(1.0, (2.0, 0.0), dim=2)
    s.add_collider(Plane([0, 0], [0, 1], restitution=0.9, name="floor"))
    s.add_collider(Plane([1.0, 0], [-1, 0], restitution=0.9))
    s.add_collider(Sphere([0.9, 0.0], 0.3, restitution=0.9))
    traj, sim, _ = _run(s, "staggered_symplectic_euler", 5e-3, 3.0)
    assert np.all(traj.x[:, 0, 1] >= -1e-12) and np.all(traj.x[:, 0, 0] <= 1.0 + 1e-12)
    d = np.linalg.norm(traj.x[:, 0] - [0.9, 0.0], axis=1)
    assert np.all(d >= 0.3 - 1e-9)
    assert sim.contact_stage.counts["collisions"] >= 3
    assert np.all(np.diff(traj.energy) <= 1e-9)


# ---- repulsion ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("law", ["penalty", "linear", "inverse"])
def test_repulsion_equilibrium_height(law):
    m, K, y0 = 2.0, 400.0, 0.2
    s = _ball(0.1)
    ground = Plane([0, 0, 0], [0, 1, 0], detection="none")
    s.add_collider(ground)
    s.add_force(Repulsion(ground, law, K, D=8.0, extent=y0))
    s.add_force(inertia.Drag(4.0))  # the penalty law has no damping of its own
    expected = {"penalty": -m * G / K, "linear": y0 - m * G / K, "inverse": 1 / (m * G / K + 1 / y0)}[law]
    traj, _, _ = _run(s, "backward_euler", 1e-2, 20.0)
    assert traj.x[-1, 0, 1] == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("law", ["penalty", "linear", "inverse"])
@pytest.mark.parametrize("dim", [2, 3])
def test_repulsion_jacobians_match_finite_differences(law, dim):
    rng = np.random.default_rng(1)
    for col in _shapes(dim):
        s = inertia.System(dim)
        phi_target = rng.uniform(0.02, 0.15, 40) if law == "inverse" else rng.uniform(-0.1, 0.15, 40)
        # points at chosen distances along random directions from the surface
        x = rng.uniform(-1, 1, (40, dim))
        phi, n = col.distance(x, 0.0)
        x = x + (phi_target - phi)[:, None] * n
        x = x + (phi_target - col.distance(x, 0.0)[0])[:, None] * col.distance(x, 0.0)[1]
        x = x[_smooth_here(col, x)][:6]
        v = rng.normal(size=x.shape)
        s.add_particles(x, v)
        f = s.add_force(Repulsion(col, law, 50.0, 3.0, 0.2))
        s.finalize()
        jx, jv = f.jacobians(x, v, 0.0)
        e = 1e-7
        F = lambda xx, vv: (lambda o: (f.add_forces(xx, vv, 0.0, o), o)[1])(np.zeros_like(xx))
        num_x = np.zeros((x.size, x.size))
        num_v = np.zeros((x.size, x.size))
        for k in range(x.size):
            d = np.zeros(x.size)
            d[k] = e
            d = d.reshape(x.shape)
            num_x[:, k] = ((F(x + d, v) - F(x - d, v)) / (2 * e)).ravel()
            num_v[:, k] = ((F(x, v + d) - F(x, v - d)) / (2 * e)).ravel()
        tol = 1e-3 if col.type_name == "mesh" else 1e-6
        np.testing.assert_allclose(jx.toarray(), num_x, atol=tol * np.abs(num_x).max(),
                                   err_msg=f"{col.type_name} {law}")
        if law != "penalty":
            np.testing.assert_allclose(jv.toarray(), num_v, atol=1e-6, err_msg=col.type_name)
        # conservative part: F = -grad E
        g = np.zeros_like(x)
        for i in range(len(x)):
            for j in range(dim):
                d = np.zeros_like(x)
                d[i, j] = e
                g[i, j] = (f.energy(x + d, 0.0) - f.energy(x - d, 0.0)) / (2 * e)
        F0 = F(x, np.zeros_like(x))  # static collider: the damping term vanishes at v = 0
        np.testing.assert_allclose(F0, -g, atol=1e-4 * max(1.0, np.abs(g).max()), err_msg=col.type_name)


def test_inverse_repulsion_is_finite_and_outward_at_and_below_the_surface():
    """Below y_s = y0 / 100 the inverse law is its tangent there: at, near and below the surface the force is
    finite and outward, its stiffness K / y_s^2; force and slope are continuous at y_s, and F = -dE/dy on both
    sides."""
    from inertia.forces.repulsion import INVERSE_SWITCH
    K, y0 = 50.0, 0.2
    ys = INVERSE_SWITCH * y0
    y = np.concatenate([np.linspace(-0.5, 0.999 * y0, 400), [0.0, ys, ys * (1 - 1e-9), ys * (1 + 1e-9)]])
    s = inertia.System(2)
    s.add_particles(np.column_stack([np.zeros_like(y), y]))
    ground = s.add_collider(Plane([0, 0], [0, 1], detection="none"))
    f = s.add_force(Repulsion(ground, "inverse", K, extent=y0))
    s.finalize()
    x, v = s.x0, np.zeros_like(s.x0)
    F = np.zeros_like(x)
    f.add_forces(x, v, 0.0, F)
    assert np.all(np.isfinite(F)) and np.all(F[:, 1] > 0) and np.all(F[:, 0] == 0)
    jx, _ = f.jacobians(x, v, 0.0)
    stiffness = -jx.toarray().diagonal()[1::2]
    assert np.all(np.isfinite(jx.toarray())) and np.all(stiffness > 0)
    below = y <= ys
    np.testing.assert_allclose(F[below, 1], K * (1 / ys - 1 / y0) - K * (y[below] - ys) / ys ** 2, rtol=1e-12)
    np.testing.assert_allclose(stiffness[below], K / ys ** 2, rtol=1e-12)
    np.testing.assert_allclose(F[~below, 1], K * (1 / y[~below] - 1 / y0), rtol=1e-12)
    np.testing.assert_allclose(stiffness[~below], K / y[~below] ** 2, rtol=1e-12)
    lo, hi = F[-2, 1], F[-1, 1]   # just below and just above y_s
    assert abs(lo - hi) < 1e-6 * hi and abs(stiffness[-2] - stiffness[-1]) < 1e-6 * stiffness[-1]
    one = inertia.System(2)   # the energy of one particle at a time, against the force there
    one.add_particles([[0.0, 1.0]])
    g = one.add_force(Repulsion(ground, "inverse", K, extent=y0))
    one.finalize()
    E = lambda yy: g.energy(np.array([[0.0, yy]]), 0.0)
    e = 1e-8
    for i in list(range(0, 400, 25)) + [401]:
        assert (E(y[i] + e) - E(y[i] - e)) / (2 * e) == pytest.approx(-F[i, 1], rel=1e-6), y[i]


@pytest.mark.parametrize("dim", [2, 3])
def test_inverse_repulsion_jacobians_match_finite_differences_across_the_switch(dim):
    """Points just either side of y_s = y0 / 100 (within the difference step, so the differences straddle the
    switch), between y_s and the surface, and below the surface of each analytic shape (a mesh's curvature is
    that of its triangles, checked outside it above): the analytic dF/dx and dF/dv match central differences."""
    from inertia.forces.repulsion import INVERSE_SWITCH
    rng = np.random.default_rng(5)
    y0 = 0.2
    ys = INVERSE_SWITCH * y0
    targets = np.array([ys - 4e-9, ys + 4e-9, ys, 0.5 * ys, 0.0, -0.3 * ys, -0.01, -0.05, 2 * ys])
    for col in [c for c in _shapes(dim) if c.type_name != "mesh"]:
        x = rng.uniform(-1, 1, (60, dim))
        phi_target = np.resize(targets, 60)
        for _ in range(3):
            phi, n = col.distance(x, 0.0)
            x = x + (phi_target - phi)[:, None] * n
        keep = _smooth_here(col, x, r=1e-3) & (np.abs(col.distance(x, 0.0)[0] - phi_target) < 1e-10)
        x = x[keep][:8]
        v = rng.normal(size=x.shape)
        s = inertia.System(dim)
        s.add_particles(x, v)
        f = s.add_force(Repulsion(col, "inverse", 50.0, 3.0, y0))
        s.finalize()
        jx, jv = f.jacobians(x, v, 0.0)
        F = lambda xx, vv: (lambda o: (f.add_forces(xx, vv, 0.0, o), o)[1])(np.zeros_like(xx))
        num_x = np.zeros((x.size, x.size))
        num_v = np.zeros((x.size, x.size))
        for k in range(x.size):
            d = np.zeros(x.size)
            d[k] = 1.0
            d = d.reshape(x.shape)
            num_x[:, k] = ((F(x + 1e-8 * d, v) - F(x - 1e-8 * d, v)) / 2e-8).ravel()  # straddles y_s +- 4e-9
            num_v[:, k] = ((F(x, v + 1e-4 * d) - F(x, v - 1e-4 * d)) / 2e-4).ravel()  # linear in v
        assert np.all(np.isfinite(jx.toarray()))
        np.testing.assert_allclose(jx.toarray(), num_x, atol=1e-5 * np.abs(num_x).max(), err_msg=col.type_name)
        np.testing.assert_allclose(jv.toarray(), num_v, atol=1e-6, err_msg=col.type_name)


@pytest.mark.parametrize("integ", ["staggered_symplectic_euler", "rk4", "backward_euler"])
def test_a_particle_thrown_at_the_surface_under_the_inverse_law_is_pushed_back_out(integ):
    """20 m/s down onto the ground, held up only by the inverse law (K = 0.01 N m, y0 = 1 cm, no damping): a 1 ms
    step takes it past the law's whole extent into the ground unseen, where the law's tangent (a spring K / y_s^2
    = 10^6 N/m, within the explicit limit at this step) pushes it back out. It dips no deeper than y_s sqrt(2 E / K)
    (energy E), and leaves upwards above the surface with no energy gained."""
    m, K, y0, v0, h0 = 1.0, 0.01, 0.01, 20.0, 0.2
    s = inertia.System(2)
    s.add_particles([[0.0, h0]], [[0.0, -v0]], mass=m)
    s.add_force(inertia.Gravity([0.0, -G]))
    ground = s.add_collider(Plane([0, 0], [0, 1], detection="none"))
    f = s.add_force(Repulsion(ground, "inverse", K, extent=y0))
    traj, _, _ = _run(s, integ, 1e-3, 0.1, fps=1000)
    y, E = traj.x[:, 0, 1], traj.energy
    assert np.all(np.isfinite(traj.x)) and y.min() < 0.0   # it did land inside
    assert y.min() > -1.05 * f.ys * math.sqrt(2 * E[0] / K)
    assert y[-1] > 0.0 and traj.v[-1, 0, 1] > 0.0
    assert E[-1] <= 1.01 * E[0]


# ---- data and scenes ---------------------------------------------------------------------------------------
def test_contacts_are_recorded_to_the_trajectory_file(tmp_path):
    scene = {"run": {"integrator": "trapezoidal", "dt": 1e-3, "duration": 2.0, "fps": 20},
             "particles": [{"name": "ball", "x": [[0.0, 0.5, 0.0], [0.3, 0.8, 0.0]], "mass": 1.0}],
             "forces": [{"type": "gravity"}],
             "colliders": [{"type": "ground", "restitution": 0.5, "friction": 0.2}]}
    from inertia.api import simulate
    from inertia.scene import load_scene
    traj, summary, failure = simulate(load_scene(scene), tmp_path, preview=False)
    assert failure is None
    back = inertia.read_trajectory(tmp_path / "trajectory.h5")
    assert back.colliders[0]["type"] == "plane"
    fs = back.contacts["frame_start"]
    assert len(fs) == back.frames + 1 and fs[-1] == len(back.contacts["particle"])
    hits = back.contacts["kind"] == COLLISION
    assert summary["contact"]["collisions"] == hits.sum() > 2
    # the first impact of particle 0 is at sqrt(2 * 0.5 / g), with normal +y and impulse m (1 + eps) v
    first = np.nonzero(hits & (back.contacts["particle"] == 0))[0][0]
    assert back.contacts["time"][first] == pytest.approx(math.sqrt(1.0 / G), rel=1e-12)
    np.testing.assert_allclose(back.contacts["normal"][first], [0, 1, 0])
    assert back.contacts["impulse"][first][1] == pytest.approx(1.5 * math.sqrt(2 * G * 0.5), rel=1e-12)
    frame = back.frame_contacts(back.frames - 1)
    assert np.all(frame["kind"] == CONTACT) and len(frame["particle"]) == 2


def test_a_scene_without_colliders_runs_exactly_as_before():
    scene = inertia.load_scene("rope")
    assert not scene.system.colliders
    a = inertia.run("rope", duration=0.2)
    sim = Simulation(inertia.load_scene("rope").system, scene.run["integrator"], scene.run["dt"], 0.2,
                     scene.run["fps"])
    assert not sim.contact_stage
    rec = MemoryRecorder(sim.system, {}, {})
    sim.run(rec, progress=False)
    np.testing.assert_array_equal(rec.trajectory().x, a.x)
    assert a.contacts == {}


@pytest.mark.parametrize("bad, key, text", [
    ('type = "sphere"\ncenter = [0, 0, 0]\nradius = -1.0', "colliders[0].radius", "> 0"),
    ('type = "ground"\nrestitution = 1.5', "colliders[0].restitution", "<= 1"),
    ('type = "mesh"\npath = "missing.stl"', "colliders[0].path", "not found"),
    ('type = "mesh"\npath = "open.obj"', "colliders[0].path", "open"),
    ('type = "box"\ncenter = [0, 0, 0]\nhalf_extents = [1, 1]', "colliders[0].half_extents", "3"),
    ('type = "ground"\ndetection = "sometimes"', "colliders[0].detection", "continuous"),
    ('type = "plane"\nnormal = [0, 0, 0]', "colliders[0].normal", "zero"),
])
def test_bad_collider_tables_name_the_key_and_line(bad, key, text, tmp_path, capsys):
    import trimesh
    from inertia.cli import main
    open_mesh = trimesh.creation.box([1, 1, 1])
    open_mesh.update_faces(np.arange(len(open_mesh.faces) - 2))
    open_mesh.export(tmp_path / "open.obj")
    scene = tmp_path / "bad.toml"
    scene.write_text('[[particles]]\nname = "p"\nx = [[0.0, 1.0, 0.0]]\n\n[[colliders]]\n' + bad + "\n")
    assert main(["check", str(scene)]) == 2
    err = capsys.readouterr().err
    assert key in err and text in err and "bad.toml:" in err


@pytest.mark.parametrize("integ, dt", [("symplectic_euler", 1e-4), ("staggered_symplectic_euler", 1e-4),
                                       ("staggered_implicit_explicit", 4e-4), ("central_differencing", 4e-4),
                                       ("backward_euler", 2e-3), ("implicit_compromise", 2e-3)])
def test_drape_stays_outside_the_sphere_and_above_the_ground(integ, dt):
    from inertia.scene import load_scene
    data = inertia.load_scene("drape").data
    data["grid"][0]["resolution"] = [8, 8]
    scene = load_scene(data, {"integrator": integ, "dt": dt, "duration": 0.8, "fps": 10})
    traj, summary, failure = inertia.simulate(scene)
    assert failure is None
    x = traj.x
    depth = np.linalg.norm(x - np.array([0.5, 0.3, 0.5]), axis=2) - 0.3
    assert depth.min() >= -1e-3 and x[..., 1].min() >= -1e-3
    assert summary["contact"]["contacts"] > 0  # it did reach the sphere
    assert np.abs(depth[-1]).min() < 1e-9  # and lies on it


def test_compiled_sphere_advancement_equals_the_generic_one():
    from inertia.colliders import Collider
    rng = np.random.default_rng(7)
    sphere = Sphere([0.1, 0.2, -0.1], 0.4, thickness=0.01)
    k = 400
    p = rng.uniform(-1, 1, (k, 3))
    u = rng.normal(scale=3.0, size=(k, 3))
    a = rng.normal(scale=10.0, size=(k, 3))
    r = rng.uniform(0.01, 0.5, k)
    t0 = np.zeros(k)
    fast = sphere.first_hit(p, u, a, t0, r)
    slow = Collider.first_hit(sphere, p, u, a, t0, r)
    np.testing.assert_array_equal(fast[1], slow[1])
    np.testing.assert_allclose(fast[0], slow[0], rtol=1e-12, atol=1e-15)
    assert np.isfinite(fast[0]).sum() > 20  # many of the paths do hit


@pytest.mark.parametrize("dim", [2, 3])
def test_exact_box_time_of_impact_equals_conservative_advancement(dim):
    from inertia.colliders import Collider
    rng = np.random.default_rng(11)
    rot = 0.4 if dim == 2 else [0.3, -0.2, 0.5]
    box = Box([0.1, -0.2, 0.3][:dim], [0.3, 0.2, 0.25][:dim], rotation=rot, velocity=[0.2, -0.1, 0.05][:dim])
    k = 1000
    p = rng.uniform(-1.2, 1.2, (k, dim))
    r = rng.uniform(0.01, 0.4, k)
    t0 = rng.uniform(0, 1, k)
    # aimed near the box, with scatter and curvature: most paths hit a face, some an edge, some miss
    aim = box.center + np.outer(t0 + 0.5 * r, box.motion.velocity) + rng.normal(scale=0.25, size=(k, dim))
    u = (aim - p) / r[:, None] * rng.uniform(0.5, 2.0, (k, 1))
    a = rng.normal(scale=10.0, size=(k, dim))
    exact, _ = box.first_hit(p, u, a, t0, r)
    ca, split = Collider.first_hit(box, p, u, a, t0, r)
    outside = box.distance(p, t0)[0] > 1e-6
    sel = outside & ~split
    assert np.isfinite(exact[sel]).sum() > 200 and (~np.isfinite(exact[sel])).sum() > 50
    np.testing.assert_array_equal(np.isfinite(exact[sel]), np.isfinite(ca[sel]))
    hit = sel & np.isfinite(exact)
    np.testing.assert_allclose(exact[hit], ca[hit], rtol=0, atol=1e-9)
    # the exact hit lies on the surface
    tau = exact[hit]
    X = p[hit] + u[hit] * tau[:, None] + 0.5 * a[hit] * (tau ** 2)[:, None]
    assert np.abs(box.distance(X, t0[hit] + tau)[0]).max() < 1e-12
