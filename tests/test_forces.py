"""Every force: F = -grad E, analytic Jacobians = finite differences, momentum conservation, the laws."""
import math

import numba
import numpy as np
import pytest

import inertia
from inertia.bodies import add_grid


def _system(dim=3, n=6, seed=0):
    rng = np.random.default_rng(seed)
    s = inertia.System(dim)
    s.add_particles(rng.normal(size=(n, dim)), rng.normal(size=(n, dim)), mass=rng.uniform(0.5, 2.0, n), name="p")
    return s, rng


def _forces(dim):
    """One of each force, configured with non-trivial parameters (damping, wind, softening, moving target)."""
    path = inertia.Keyframes([0.0, 1.0], np.ones((2, dim)) * [[0.0], [1.0]])
    return {
        "gravity": lambda: inertia.Gravity(),
        "point_gravity": lambda: inertia.PointGravity(np.full(dim, 3.0), GM=2.0, softening=0.1),
        "mutual_gravity": lambda: inertia.MutualGravity(G=1.5, softening=0.2),
        "drag": lambda: inertia.Drag(0.7, wind=np.arange(dim, dtype=float), cross_section=[1, 2, 3, 4, 5, 6]),
        "springs_along": lambda: inertia.Springs([[0, 1], [1, 2], [2, 3], [0, 4], [4, 5]], K=[3, 4, 5, 6, 7],
                                                 rest_length=[0.5, 1.0, 1.5, 0.7, 0.9], damping=0.3),
        "springs_simple": lambda: inertia.Springs([[0, 1], [2, 5]], K=2.0, rest_length="initial", damping=0.4,
                                                  damping_model="simple"),
        "springs_zero_length": lambda: inertia.Springs([[0, 3], [1, 4]], K=5.0, rest_length=0.0, damping=0.2),
        "anchor_moving": lambda: inertia.Anchor([0, 2], K=4.0, keyframes=path, rest_length=0.3, damping=0.5),
        "anchor_fixed": lambda: inertia.Anchor([1], K=3.0, target=np.zeros(dim), damping=0.2,
                                               damping_model="simple"),
    }


CASES = [(dim, name) for dim in (2, 3) for name in _forces(dim)]


def _bound(dim, name):
    s, rng = _system(dim)
    f = s.add_force(_forces(dim)[name]())
    s.finalize()
    x = s.x0 + 0.1 * rng.normal(size=s.x0.shape)
    v = rng.normal(size=s.x0.shape)
    return s, f, x, v


def _force(f, x, v, t=0.4):
    out = np.zeros_like(x)
    f.add_forces(x, v, t, out)
    return out


@pytest.mark.parametrize("dim,name", CASES)
def test_force_is_minus_energy_gradient(dim, name):
    s, f, x, v = _bound(dim, name)
    if f.energy(x, 0.4) is None:
        pytest.skip("dissipative force: no potential")
    # the conservative part: velocities equal to the target velocity (zero damping force)
    v0 = np.zeros_like(x)
    if name == "anchor_moving":
        v0[f.particles] = f.target(0.4)[1]
    grad = np.zeros(x.size)
    eps = 1e-6
    for k in range(x.size):
        xp, xm = x.copy().ravel(), x.copy().ravel()
        xp[k] += eps
        xm[k] -= eps
        grad[k] = (f.energy(xp.reshape(x.shape), 0.4) - f.energy(xm.reshape(x.shape), 0.4)) / (2 * eps)
    np.testing.assert_allclose(_force(f, x, v0).ravel(), -grad, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("dim,name", CASES)
def test_jacobians_match_finite_differences(dim, name):
    s, f, x, v = _bound(dim, name)
    jx, jv = f.jacobians(x, v, 0.4)
    size = x.size
    jx = np.zeros((size, size)) if jx is None else jx.toarray()
    jv = np.zeros((size, size)) if jv is None else jv.toarray()
    eps = 1e-6
    fdx = np.zeros((size, size))
    fdv = np.zeros((size, size))
    for k in range(size):
        d = np.zeros(size)
        d[k] = eps
        d = d.reshape(x.shape)
        fdx[:, k] = ((_force(f, x + d, v) - _force(f, x - d, v)) / (2 * eps)).ravel()
        fdv[:, k] = ((_force(f, x, v + d) - _force(f, x, v - d)) / (2 * eps)).ravel()
    np.testing.assert_allclose(jx, fdx, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(jv, fdv, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", ["mutual_gravity", "springs_along", "springs_simple", "springs_zero_length"])
def test_pair_forces_conserve_momentum(name):
    s, f, x, v = _bound(3, name)
    total = _force(f, x, v).sum(axis=0)
    scale = np.abs(_force(f, x, v)).max()
    assert np.all(np.abs(total) <= 1e-13 * scale)


def test_every_force_declares_linearity_in_v():
    for name, make in _forces(3).items():
        assert make().linear_in_v is True, name


def test_nonzero_rest_length_law_and_units():
    """F = -K (|x - x0|/L - 1) u: a spring of L = 2 stretched to 3 pulls with K/2 (K per unit strain)."""
    s = inertia.System(3)
    s.add_particles([[0, 0, 0], [3, 0, 0]])
    s.add_force(inertia.Springs([[0, 1]], K=10.0, rest_length=2.0))
    s.finalize()
    f = s.force(s.x0, np.zeros_like(s.x0), 0.0)
    np.testing.assert_allclose(f, [[5.0, 0, 0], [-5.0, 0, 0]], rtol=1e-14)


def test_zero_rest_length_anchor_is_hookean():
    s = inertia.System(2)
    s.add_particles([[1.0, -2.0]])
    s.add_force(inertia.Anchor([0], K=3.0, target=[0.5, 0.5]))
    s.finalize()
    np.testing.assert_allclose(s.force(s.x0, np.zeros_like(s.x0), 0.0), [[-1.5, 7.5]], rtol=1e-14)


def test_along_spring_damping_leaves_rotation_alone_and_simple_damps_it():
    """Two particles spinning rigidly about their centre: along-spring damping gives no force, simple does."""
    for model, expect_zero in (("along", True), ("simple", False)):
        s = inertia.System(3)
        s.add_particles([[-1, 0, 0], [1, 0, 0]], [[0, -1, 0], [0, 1, 0]])
        s.add_force(inertia.Springs([[0, 1]], K=0.0, damping=2.0, damping_model=model))
        s.finalize()
        f = s.force(s.x0, s.v0, 0.0)
        assert (np.abs(f).max() == 0.0) == expect_zero


def test_critical_damping_gives_fastest_non_oscillating_decay():
    """Two equal masses on one spring with D = critical_damping: the 1-D relative motion decays without
    crossing zero, and a tenth of it oscillates (crosses zero)."""
    m, K, L = 0.3, 50.0, 0.5
    crit = inertia.critical_damping(K, L, m, m)
    mu, k = m / 2, K / L
    assert crit / L == pytest.approx(2 * math.sqrt(k * mu))

    def min_gap(D):
        s = inertia.System(3)
        s.add_particles([[0, 0, 0], [L + 0.1, 0, 0]], mass=m)
        s.add_force(inertia.Springs([[0, 1]], K=K, rest_length=L, damping=D))
        s.finalize()
        integ = inertia.make_integrator("rk4").bind(s)
        state = integ.start(s.initial_state())
        gaps = []
        for _ in range(4000):
            state = integ.step(state, 1e-4)
            gaps.append(state.x[1, 0] - state.x[0, 0] - L)
        return min(gaps)

    assert min_gap(crit) > -1e-6
    assert min_gap(0.1 * crit) < -0.01


def test_drag_relaxes_to_the_wind():
    s = inertia.System(3)
    s.add_particles([[0, 0, 0]], mass=2.0)
    s.add_force(inertia.Drag(4.0, wind=[1.0, 0.0, -2.0]))
    s.finalize()
    integ = inertia.make_integrator("rk4").bind(s)
    state = integ.start(s.initial_state())
    for _ in range(2000):  # rate D/m = 2/s, 4 s
        state = integ.step(state, 2e-3)
    np.testing.assert_allclose(state.v[0], [1.0, 0.0, -2.0], atol=1e-3)


def test_cross_section_scales_drag():
    s = inertia.System(2)
    s.add_particles([[0, 0], [1, 0]], [[1, 0], [1, 0]])
    s.add_force(inertia.Drag(0.5, cross_section=[1.0, 3.0]))
    s.finalize()
    f = s.force(s.x0, s.v0, 0.0)
    np.testing.assert_allclose(f[:, 0], [-0.5, -1.5])


def test_anchor_follows_keyframed_target_with_its_velocity():
    path = inertia.Keyframes([0.0, 2.0], [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    s = inertia.System(3)
    s.add_particles([[0.0, 0.0, 0.0]])
    a = s.add_force(inertia.Anchor([0], K=1.0, keyframes=path, damping=1.0, damping_model="simple"))
    s.finalize()
    xt, vt = a.target(1.0)
    np.testing.assert_allclose(xt, [[2.0, 0, 0]])
    np.testing.assert_allclose(vt, [[2.0, 0, 0]])
    # moving with the target at its position: no force
    x = np.array([[2.0, 0, 0]])
    v = np.array([[2.0, 0, 0]])
    assert np.abs(s.force(x, v, 1.0)).max() == 0.0


def test_a_windowed_anchor_on_a_stepping_path_acts_just_after_its_times_and_jumps_just_after_each_key():
    """between = (1, 3) and keys at 1 and 2: no force up to t = 1 (a step ending there sees none) and after 3;
    -K (x - p) with p the key before t in between, the first key's point at t = 2 itself; zero blocks off."""
    path = inertia.Keyframes([1.0, 2.0], [[0.0, 1.0], [3.0, 1.0]], interpolation="step")
    s = inertia.System(2)
    s.add_particles([[1.0, 0.0]])
    a = s.add_force(inertia.Anchor([0], K=2.0, keyframes=path, damping=0.5, damping_model="simple",
                                    between=(1.0, 3.0)))
    s.finalize()
    x, v = s.x0, np.array([[0.5, 0.0]])
    for t, p in ((1.0 + 1e-12, [0.0, 1.0]), (2.0, [0.0, 1.0]), (2.0 + 1e-12, [3.0, 1.0]), (3.0, [3.0, 1.0])):
        np.testing.assert_array_equal(s.force(x, v, t), -2.0 * (x - p) - 0.5 * v, err_msg=str(t))
        assert a.energy(x, t) == pytest.approx(0.5 * 2.0 * np.sum((x - p) ** 2))
    for t in (0.0, 1.0, 3.0 + 1e-12, 9.0):
        assert not np.any(s.force(x, v, t)) and a.energy(x, t) == 0.0
        rows, cols, jx, jv = a.jacobian_blocks(x, v, t)
        assert list(rows) == list(cols) == [0] and not np.any(jx) and not np.any(jv)
    assert np.array_equal(path.rate(1.5), [0.0, 0.0])
    with pytest.raises(inertia.SceneError, match="between"):
        inertia.Anchor([0], K=1.0, target=[0.0, 0.0], between=(2.0, 2.0))
    with pytest.raises(inertia.SceneError, match="interpolation"):
        inertia.Keyframes([0.0], [[0.0, 0.0]], interpolation="cubic")


def test_an_anchor_acting_later_counts_in_the_step_limits():
    """A 1e6 N/m anchor on a 1 kg particle acting from t = 0.1 s: the limits (and dt = "auto") are those of
    the anchor acting from the start, omega = 1000 rad/s, not the free particle's at t = 0."""
    from inertia.simulation import Simulation
    from inertia.stability import eigen_rates

    def system(between):
        s = inertia.System(2)
        s.add_particles([[0.1, 0.0]], mass=1.0)
        s.add_force(inertia.Anchor([0], K=1e6, target=[0.0, 0.0], between=between))
        return s.finalize()

    windowed = system((0.1, 1.0))
    assert eigen_rates(windowed) == eigen_rates(system(None))
    assert eigen_rates(windowed)[0] == pytest.approx(1000.0)
    assert Simulation(windowed, "symplectic_euler", "auto", 1.0, 30).dt < 2.0 / 1000.0


def test_point_gravity_inverse_square():
    s = inertia.System(3)
    s.add_particles([[2.0, 0, 0]], mass=3.0)
    s.add_force(inertia.PointGravity([0, 0, 0], GM=5.0))
    s.finalize()
    np.testing.assert_allclose(s.force(s.x0, s.v0, 0.0), [[-3.0 * 5.0 / 4.0, 0, 0]], rtol=1e-14)


def test_pinned_particles_do_not_accelerate():
    s = inertia.System(3)
    s.add_particles([[0, 0, 0], [1, 0, 0]], pinned=[0])
    s.add_force(inertia.Gravity())
    s.add_force(inertia.Springs([[0, 1]], K=10.0, rest_length=0.5))
    s.finalize()
    a = s.acceleration(s.x0, s.v0, 0.0)
    assert np.all(a[0] == 0.0) and np.abs(a[1]).max() > 0


def test_cloth_at_rest_has_exactly_zero_spring_force():
    s = inertia.System(3)
    add_grid(s, "c", [0, 1, 0], [1, 1], [17, 17], mass=0.5,
             stiffness={"structural": 2000, "shear": 2000, "bending": 200}, damping=0.5)
    s.finalize()
    f = s.force(s.x0, np.zeros_like(s.x0), 0.0)
    assert np.abs(f).max() == 0.0


def test_grid_spring_counts_match_the_benchmark_formula():
    n = 9
    s = inertia.System(3)
    add_grid(s, "c", [0, 0, 0], [1, 1], [n, n], stiffness={"structural": 1, "shear": 1, "bending": 1})
    s.finalize()
    assert s.forces[0].count == 2 * n * (n - 1) + 2 * (n - 1) ** 2 + 2 * n * (n - 2)


def test_spring_forces_do_not_depend_on_thread_count():
    s = inertia.System(3)
    add_grid(s, "c", [0, 1, 0], [1, 1], [80, 80], mass=0.5,
             stiffness={"structural": 2000, "shear": 2000, "bending": 200}, damping=0.5)
    s.finalize()
    rng = np.random.default_rng(3)
    x = s.x0 + 1e-3 * rng.normal(size=s.x0.shape)
    v = rng.normal(size=s.x0.shape)
    old = numba.get_num_threads()
    try:
        results = []
        for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
            numba.set_num_threads(threads)
            results.append(s.force(x, v, 0.0))
    finally:
        numba.set_num_threads(old)
    assert all(np.array_equal(results[0], r) for r in results)


def test_user_force_plugs_in_without_core_changes():
    class Magnet(inertia.Force):
        type_name = "magnet"

        def add_forces(self, x, v, t, out):
            out[:, 1] += 2.0

    s = inertia.System(2)
    s.add_particles([[0.0, 0.0]], mass=2.0)
    s.add_force(Magnet())
    s.finalize()
    traj_state = inertia.make_integrator("staggered_symplectic_euler").bind(s)
    st = traj_state.start(s.initial_state())
    for _ in range(10):
        st = traj_state.step(st, 0.1)
    assert st.x[0, 1] == pytest.approx(0.5 * 1.0 * 1.0 ** 2, rel=1e-12)  # a = 1, t = 1: exact for leapfrog


def test_bad_force_parameters_are_rejected():
    with pytest.raises(inertia.SceneError, match="K"):
        inertia.Springs([[0, 1]], K=-1.0)
    with pytest.raises(inertia.SceneError, match="GM"):
        inertia.PointGravity([0, 0, 0], GM=-1.0)
    with pytest.raises(inertia.SceneError, match="damping_model"):
        inertia.Springs([[0, 1]], K=1.0, damping_model="viscous")
    with pytest.raises(inertia.SceneError, match="itself"):
        inertia.Springs([[1, 1]], K=1.0)


class _QuadraticDrag(inertia.Force):
    """F = -c |v| v, nonlinear in v; declares nothing about linearity (a user force as written from the docs)."""

    def __init__(self, c):
        self.c = c

    def add_forces(self, x, v, t, out):
        out -= self.c * np.linalg.norm(v, axis=1)[:, None] * v

    def jacobian_blocks(self, x, v, t, mode="exact"):
        n = len(v)
        speed = np.linalg.norm(v, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(speed[:, None] > 0, v / speed[:, None], 0.0)
        blocks = -self.c * (speed[:, None, None] * np.eye(v.shape[1]) + speed[:, None, None] * u[:, :, None]
                            * u[:, None, :])
        return np.arange(n), np.arange(n), None, blocks


def test_a_user_force_is_nonlinear_in_v_unless_it_says_so():
    """The mixed methods' single linear solve is exact only for forces linear in v: a user's quadratic drag that
    declares nothing is solved by Newton, so every step satisfies its implicit equation."""
    assert not _QuadraticDrag(1.0).linear_in_v
    s = inertia.System(3)
    s.add_particles([[0.0, 0.0, 0.0]], [[1.0, 0.5, 0.0]], mass=1.0)
    s.add_force(_QuadraticDrag(5.0))
    s.finalize()
    assert not s.linear_in_v
    stepper = inertia.make_integrator("staggered_implicit_explicit").bind(s)
    state = stepper.start(s.initial_state())
    for _ in range(20):
        new = stepper.step(state, 0.05)
        k = 0.5 * (state.carried["h_prev"] + 0.05)
        vh, before = new.carried["v_half"], state.carried["v_half"]
        np.testing.assert_allclose(vh - before, -k * 5.0 * np.linalg.norm(vh) * vh, atol=1e-9)
        state = new
    assert stepper.stats.newton_iterations > 20
