"""The fused explicit pass (inertia.forces.fused) and the contact stage's whole-step broad phase
(Collider.far_from): each gives exactly what the force-by-force sum and the per-particle test give."""
import contextlib

import numba
import numpy as np
import pytest

import inertia
from inertia.benchmarks import drape_scene
from inertia.bodies import add_grid
from inertia.colliders import Box, Plane, Sphere
from inertia.colliders._kernels import path_bounds, step_bounds
from inertia.contact import ContactStage
from inertia.response import SKIN
from inertia.forces.fused import FusedForces
from inertia.integrators._kernels import symplectic_euler_update


def _cloth(dim=3, n=7, forces=("springs", "gravity", "drag"), pinned=(), damping_model="along", rest="initial"):
    """n x n particles joined by springs (a grid in 3-D, a chain of pairs in 2-D), with the listed forces in
    that order."""
    s = inertia.System(dim)
    rng = np.random.default_rng(5)
    count = n * n
    x = rng.uniform(0.0, 1.0, size=(count, dim))
    s.add_particles(x, mass=rng.uniform(0.5, 2.0, count), pinned=pinned, name="c")
    pairs = np.array([[i, j] for i in range(count) for j in (i + 1, i + n) if j < count])
    path = inertia.Keyframes([0.0, 1.0], np.ones((2, dim)) * [[0.0], [2.0]])
    make = {"springs": lambda: inertia.Springs(pairs, K=rng.uniform(10, 100, len(pairs)), rest_length=rest,
                                              damping=0.3, damping_model=damping_model),
            "gravity": lambda: inertia.Gravity(),
            "drag": lambda: inertia.Drag(0.4, wind=path, cross_section=rng.uniform(0.5, 2.0, count),
                                         mass_proportional=True)}
    for name in forces:
        s.add_force(make[name]())
    return s.finalize()


def _sequential(s, x, v, t):
    out = np.zeros_like(x)
    for f in s.forces:
        f.add_forces(x, v, t, out)
    return out


def _state(s, seed=1):
    rng = np.random.default_rng(seed)
    return s.x0 + 1e-2 * rng.normal(size=s.x0.shape), rng.normal(size=s.x0.shape)


CASES = {
    "3-D springs, gravity, drag": {},
    "2-D": {"dim": 2},
    "drag first": {"forces": ("drag", "springs", "gravity")},
    "simple damping, pins": {"damping_model": "simple", "pinned": [0, 3]},
    "zero rest length": {"rest": 0.0},
    "gravity alone": {"forces": ("gravity",)},
    "large (parallel kernels)": {"n": 100},
}


@pytest.mark.parametrize("case", CASES)
def test_fused_force_is_the_force_by_force_sum_to_the_bit(case):
    s = _cloth(**CASES[case])
    assert s.fused is not None
    x, v = _state(s)
    for t in (0.0, 0.37):
        assert np.array_equal(s.force(x, v, t), _sequential(s, x, v, t))
        out = np.full_like(x, np.nan)
        assert s.force(x, v, t, out) is out and np.array_equal(out, _sequential(s, x, v, t))


@pytest.mark.parametrize("case", CASES)
def test_fused_symplectic_euler_step_is_the_separate_update_to_the_bit(case):
    s = _cloth(**CASES[case])
    x, v = _state(s, seed=2)
    h = 1e-3
    stepper = inertia.make_integrator("symplectic_euler").bind(s)
    new = stepper.step(inertia.State(0.2, x, v), h)
    x1, v1 = np.empty_like(x), np.empty_like(v)
    symplectic_euler_update(x, v, _sequential(s, x, v, 0.2), s.inv_mass, h, x1, v1)
    assert np.array_equal(new.x, x1) and np.array_equal(new.v, v1)
    assert stepper.stats.force_evaluations == 1
    assert np.array_equal(new.v[s.pinned], v[s.pinned])  # pinned particles do not move


@contextlib.contextmanager
def _one_thread():
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(old)


def test_fused_pass_does_not_depend_on_thread_count():
    s = _cloth(n=100)
    x, v = _state(s)
    with _one_thread():
        alone = s.force(x, v, 0.1)
    assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS
    assert np.array_equal(alone, s.force(x, v, 0.1))


def _with(extra):
    s = inertia.System(3)
    s.add_particles(np.eye(3), mass=1.0, name="a")
    s.add_particles(np.eye(3) + 2.0, mass=1.0, name="b")
    s.add_force(inertia.Springs([[0, 1], [1, 2], [3, 4]], K=5.0))
    for f in extra:
        s.add_force(f)
    return s.finalize()


@pytest.mark.parametrize("extra", [
    [inertia.Anchor([0], K=3.0, target=[0.0, 0.0, 0.0])],
    [inertia.Drag(0.5, group="a")],
    [inertia.Gravity(group="b")],
    [inertia.Springs([[2, 3]], K=1.0)],
    [inertia.PointGravity([0.0, 0.0, 0.0], GM=1.0)],
], ids=["anchor", "drag on a group", "gravity on a group", "two spring sets", "point gravity"])
def test_other_forces_are_summed_one_by_one(extra):
    s = _with(extra)
    assert s.fused is None and FusedForces.of(s) is None
    x, v = _state(s)
    assert np.array_equal(s.force(x, v, 0.0), _sequential(s, x, v, 0.0))
    assert np.abs(s.force(x, v, 0.0)).max() > 0


def test_cloth_scene_takes_the_fused_pass():
    s = inertia.System(3)
    add_grid(s, "c", [0, 1, 0], [1, 1], [9, 9], mass=0.5, stiffness={"structural": 2000, "shear": 2000,
                                                                      "bending": 200}, damping=0.5)
    s.add_force(inertia.Gravity())
    s.add_force(inertia.Drag(0.1, mass_proportional=True))
    s.finalize()
    assert s.fused is not None and list(s.fused.terms) == [0, 1, 2]
    # at rest the springs give exactly zero: gravity and drag alone remain
    f = s.force(s.x0, np.zeros_like(s.x0), 0.0)
    assert np.array_equal(f, s.mass[:, None] * np.array([0.0, -9.81, 0.0]))


# ---- the contact stage's whole-step test --------------------------------------------------------------

COLLIDERS = {
    "sphere": lambda: Sphere([0.5, 0.3, 0.5], 0.3),
    "moving sphere": lambda: Sphere([0.5, 0.3, 0.5], 0.3, velocity=[0.0, 2.0, 0.0]),
    "ground": lambda: Plane([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
    "thick tilted plane": lambda: Plane([0.0, 0.2, 0.0], [0.3, 1.0, -0.2], thickness=0.05),
    "spinning plane": lambda: Plane([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], angular_velocity=[0.0, 0.0, 1.0]),
    "box": lambda: Box([0.2, 0.1, 0.0], [0.3, 0.2, 0.4]),
}


@pytest.mark.parametrize("name", COLLIDERS)
def test_far_from_is_true_only_where_no_particle_is_near(name):
    col = COLLIDERS[name]()
    rng = np.random.default_rng(7)
    told_far = 0
    for trial in range(400):
        k = int(rng.integers(1, 40))
        centre = rng.uniform(-1.5, 2.5, 3)
        x0 = centre + rng.uniform(0, 10.0 ** rng.uniform(-3, 0), (k, 3))
        v0 = rng.normal(size=(k, 3))
        h = 10.0 ** rng.uniform(-4, -1)
        v1 = v0 + h * rng.normal(size=(k, 3)) * 10.0
        x1 = x0 + h * v1
        lo, hi = np.empty(3), np.empty(3)
        reach = path_bounds(x0, x1, v0, v1, h, lo, hi)
        assert np.array_equal(lo, x0.min(axis=0)) and np.array_equal(hi, x0.max(axis=0))
        skin = SKIN * max(1.0, col.size)
        t = float(rng.uniform(0, 1))
        if col.far_from(lo, hi, reach, h, t, skin):
            told_far += 1
            assert not np.any(col.near(x0, x1, v0, v1, h, t, skin))
    if name == "spinning plane":  # sweeps all of space: never far
        assert told_far == 0
    else:
        assert told_far > 50  # the test decides often enough to matter


def test_far_from_on_the_drape_start_and_on_contact():
    system = drape_scene(16).system
    x0 = system.x0
    lo, hi = np.empty(3), np.empty(3)
    reach = path_bounds(x0, x0, system.v0, system.v0, 1e-3, lo, hi)
    assert all(c.far_from(lo, hi, reach, 1e-3, 0.0, SKIN) for c in system.colliders)
    touching = x0.copy()
    touching[0] = [0.5, 0.6, 0.5]  # on the sphere's top
    reach = path_bounds(touching, touching, system.v0, system.v0, 1e-3, lo, hi)
    sphere, ground = system.colliders
    assert not sphere.far_from(lo, hi, reach, 1e-3, 0.0, SKIN)
    assert ground.far_from(lo, hi, reach, 1e-3, 0.0, SKIN)
    assert not ground.far_from(lo, hi, np.nan, 1e-3, 0.0, SKIN)  # undecidable: the per-particle test


@pytest.mark.parametrize("dim", [3, 2])
def test_the_parallel_path_bounds_are_the_serial_ones_exactly(dim):
    rng = np.random.default_rng(11)
    n = 20000  # past the parallel rule's threshold: step_bounds takes the sliced parallel build
    x0, x1, v0, v1 = (rng.normal(size=(n, dim)) for _ in range(4))
    x0[:, 0] = np.abs(x0[:, 0])
    x0[[100, 15000], 0] = [0.0, -0.0]  # a tie for the lowest x in two slices: the first row's zero is kept
    x0[7, 1] = np.nan  # NaN rows are ignored alike
    v1[9000, 0] = np.nan
    serial, sliced = (np.empty(dim), np.empty(dim)), (np.empty(dim), np.empty(dim))
    reach = path_bounds(x0, x1, v0, v1, 1e-3, *serial)
    assert step_bounds(x0, x1, v0, v1, 1e-3, *sliced) == reach and np.isfinite(reach)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(serial, sliced))
    assert serial[0][0] == 0.0 and not np.signbit(serial[0][0])
    with _one_thread():
        assert step_bounds(x0, x1, v0, v1, 1e-3, *sliced) == reach
    assert all(a.tobytes() == b.tobytes() for a, b in zip(serial, sliced))


# ---- the step's bounds computed in the fused update (the stepping contract, item 6) ----------------------

@pytest.mark.parametrize("case", CASES)
def test_the_fused_update_computes_the_stages_bounds_exactly(case):
    s = _cloth(**CASES[case])
    x, v = _state(s, seed=3)
    v[min(4, s.n - 1), 0] = np.nan  # a NaN row is ignored alike
    plain, bounded = (np.empty_like(x), np.empty_like(v)), (np.empty_like(x), np.empty_like(v))
    assert s.fused.symplectic_euler(x, v, 0.2, 1e-3, s.inv_mass, *plain) is None
    lo, hi = np.empty(s.dim), np.empty(s.dim)
    reach, speed = s.fused.symplectic_euler(x, v, 0.2, 1e-3, s.inv_mass, *bounded, bounds=(lo, hi))
    assert all(a.tobytes() == b.tobytes() for a, b in zip(plain, bounded))  # the same step to the bit
    assert np.isnan(speed)  # the sum of |v_out| holds the NaN row's velocity
    lo2, hi2 = np.empty(s.dim), np.empty(s.dim)
    assert reach == step_bounds(x, plain[0], v, plain[1], 1e-3, lo2, hi2) and np.isfinite(reach)
    assert lo.tobytes() == lo2.tobytes() and hi.tobytes() == hi2.tobytes()
    with _one_thread():
        assert s.fused.symplectic_euler(x, v, 0.2, 1e-3, s.inv_mass, *bounded, bounds=(lo, hi))[0] == reach
    assert lo.tobytes() == lo2.tobytes() and hi.tobytes() == hi2.tobytes()
    v[min(4, s.n - 1), 0] = 0.5
    speed = s.fused.symplectic_euler(x, v, 0.2, 1e-3, s.inv_mass, *bounded, bounds=(lo, hi))[1]
    assert speed == pytest.approx(np.sum(np.abs(bounded[1])), rel=1e-13)


def test_the_runs_divergence_test_reads_the_updates_sum_of_speeds():
    """Symplectic Euler with colliders hands its sum of |v1| to the run's divergence test for that step's v1
    only; a step whose velocity turns NaN is caught either way."""
    from inertia.simulation import DivergenceMonitor

    s = _falling_cloth()
    stepper = inertia.make_integrator("symplectic_euler").bind(s)
    state = stepper.start(s.initial_state())
    new = stepper.step(state, 1e-3)
    assert stepper.v1_abs_sum(new.v) == pytest.approx(np.sum(np.abs(new.v)), rel=1e-13)
    assert stepper.v1_abs_sum(new.v.copy()) is None and stepper.v1_abs_sum(state.v) is None
    assert DivergenceMonitor.after_step(new, stepper) is None
    x, v = new.x.copy(), new.v.copy()
    v[3, 1] = np.inf
    bad = stepper.step(inertia.State(new.t, x, v), 1e-3)
    assert not np.isfinite(stepper.v1_abs_sum(bad.v))
    assert "non-finite" in DivergenceMonitor.after_step(bad, stepper)
    assert "non-finite" in DivergenceMonitor.after_step(bad)


def _falling_cloth(colliders=True):
    """A small cloth just above the ground and a sphere, falling onto them."""
    s = inertia.System(3)
    add_grid(s, "c", [0.2, 0.02, 0.2], [0.6, 0.6], [8, 8], mass=0.5, stiffness={"structural": 200.0},
             damping=0.05)
    s.add_force(inertia.Gravity())
    if colliders:
        s.add_collider(Plane([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], friction=0.3))
        s.add_collider(Sphere([0.2, 0.0, 0.2], 0.05, restitution=0.5))
    return s.finalize()


def test_the_stepper_hands_the_stage_the_bounds_of_its_own_step_only():
    s = _falling_cloth()
    stepper = inertia.make_integrator("symplectic_euler").bind(s)
    assert s.fused is not None and stepper.bounds_wanted
    s0 = stepper.start(s.initial_state())
    s1 = stepper.step(s0, 1e-3)
    b = stepper.path(s0, s1, 1e-3).bounds
    lo, hi = np.empty(3), np.empty(3)
    assert b.reach == step_bounds(s0.x, s1.x, s0.v, s1.v, 1e-3, lo, hi)
    assert np.array_equal(b.lo, lo) and np.array_equal(b.hi, hi)
    assert stepper.path(s0, s1.copy(), 1e-3).bounds is None  # other arrays: the stage computes them
    assert stepper.path(s0, s1, 2e-3).bounds is None
    s2 = stepper.step(s1, 1e-3)
    assert stepper.path(s0, s1, 1e-3).bounds is None and stepper.path(s1, s2, 1e-3).bounds is not None
    # no colliders the stage applies: no bounds computed
    bare = inertia.make_integrator("symplectic_euler").bind(_falling_cloth(colliders=False))
    assert not bare.bounds_wanted
    b0 = bare.start(bare.system.initial_state())
    assert bare.path(b0, bare.step(b0, 1e-3), 1e-3).bounds is None


@pytest.mark.filterwarnings("ignore::inertia.contact.ContactWarning")  # grazing particles: not what is tested
def test_the_stage_gives_the_same_steps_with_the_methods_bounds_as_with_its_own():
    s = _falling_cloth()
    stage = ContactStage(s)
    stepper = inertia.make_integrator("symplectic_euler").bind(s)
    state = stepper.start(s.initial_state())
    h = 1e-3
    touched = 0
    for _ in range(150):
        new = stepper.step(state, h)
        p = stepper.path(state, new, h)
        assert p.bounds is not None
        x, v, events = stage.resolve(state.t, h, p.x0, p.v0, p.x1, p.v1, (0.0, 0.0), p.bounds)
        x2, v2, events2 = stage.resolve(state.t, h, p.x0, p.v0, p.x1, p.v1)
        assert np.array_equal(x, x2) and np.array_equal(v, v2) and len(events) == len(events2)
        touched += len(events) > 0
        state = stage.apply(stepper, state, new, h)[0]
        assert np.array_equal(state.x, x) and np.array_equal(state.v, new.v + (v - new.v))
    assert touched > 50 and np.all(state.x[:, 1] >= 0.0)  # the cloth reached the ground and stayed on it
