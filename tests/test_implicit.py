"""Implicit and mixed integrators against docs/reference/integrators.md, and the shared Newton/linear solver."""
import math

import numpy as np
import pytest

import inertia
from inertia import analysis
from inertia.integrators import ALWAYS, INTEGRATORS
from inertia.solve import ImplicitProblem, ImplicitSolver, SolveSettings

from helpers import _close, _cloth, _hang_cloth, _run, assert_same_method_on_the_test_equations, chain_orders

# name -> (order, exact on a = g, omega h limit, D h stable, D h monotone, damping of a = -Kx)
TABLE = {
    "backward_euler": (1, False, ALWAYS, ALWAYS, ALWAYS, "strong"),
    "trapezoidal": (2, True, ALWAYS, ALWAYS, 2.0, "none"),
    "central_differencing": (2, True, 2.0, ALWAYS, 2.0, "none"),
    "staggered_implicit_explicit": (2, True, 2.0, ALWAYS, ALWAYS, "none"),
    "implicit_compromise": (2, True, ALWAYS, ALWAYS, ALWAYS, "none"),
    "newmark": (2, True, ALWAYS, ALWAYS, 2.0, "none"),  # default beta = 1/4, gamma = 1/2
}
IMPLICIT = [n for n, c in INTEGRATORS.items() if c().family != "explicit"]


def test_every_implicit_and_mixed_method_is_in_the_table():
    assert set(IMPLICIT) == set(TABLE)


@pytest.mark.parametrize("name", IMPLICIT)
def test_convergence_order(name):
    assert abs(analysis.convergence_order(name) - TABLE[name][0]) < 0.1


@pytest.mark.parametrize("name", IMPLICIT)
def test_constant_acceleration(name):
    err = analysis.constant_acceleration_error(name)
    assert (err < 1e-12) if TABLE[name][1] else (err > 1e-3)


@pytest.mark.parametrize("name", IMPLICIT)
def test_stability_and_monotonicity_limits(name):
    """Measured by the lab out to omega h = D h = 1e3 (ALWAYS = stable there everywhere)."""
    assert _close(analysis.stability_limit_omega_h(name), TABLE[name][2])
    assert _close(analysis.stability_limit_Dh(name), TABLE[name][3])
    assert _close(analysis.monotonicity_limit_Dh(name), TABLE[name][4])
    integ = inertia.make_integrator(name)
    p = integ.properties
    assert _close(p.stability_omega_h, TABLE[name][2]) and _close(p.stability_Dh, TABLE[name][3])
    assert _close(p.monotone_Dh, TABLE[name][4]) and p.damping == TABLE[name][5]


@pytest.mark.parametrize("name", ["trapezoidal", "implicit_compromise", "central_differencing",
                                  "staggered_implicit_explicit"])
def test_no_numerical_damping_below_the_limit(name):
    for z in (0.3, 1.0, 1.9):
        assert analysis.damping_per_period(name, z) == pytest.approx(1.0, abs=1e-9)


def test_backward_euler_spectral_radius():
    for z in (0.1, 1.0, 10.0, 1e3):
        assert analysis.spectral_radius("backward_euler", "spring", z) == pytest.approx(1 / math.sqrt(1 + z * z),
                                                                                        rel=1e-9)


@pytest.mark.parametrize("beta,gamma,limit", [(0.25, 0.5, ALWAYS), (1 / 6, 0.5, math.sqrt(12.0)),
                                              (1 / 12, 0.5, math.sqrt(6.0)), (0.0, 0.5, 2.0), (0.3, 0.6, ALWAYS)])
def test_newmark_family_limits(beta, gamma, limit):
    spec = {"name": "newmark", "beta": beta, "gamma": gamma}
    assert _close(analysis.stability_limit_omega_h(spec), limit)
    assert _close(inertia.make_integrator(spec).properties.stability_omega_h, limit)


def test_newmark_gamma_above_half_damps_and_is_first_order():
    spec = {"name": "newmark", "beta": 0.3025, "gamma": 0.6}
    assert analysis.damping_per_period(spec, 1.0) < 0.9
    assert abs(analysis.convergence_order(spec) - 1.0) < 0.1


def test_newmark_presets():
    assert inertia.make_integrator({"name": "newmark", "preset": "linear_acceleration"}).beta == pytest.approx(1 / 6)
    with pytest.raises(inertia.SceneError, match="preset"):
        inertia.make_integrator({"name": "newmark", "preset": "wilson"})
    with pytest.raises(inertia.SceneError, match="beta"):
        inertia.make_integrator({"name": "newmark", "beta": 0.7})


def test_newmark_beta_zero_equals_central_differencing():
    s = _cloth()
    _, a = _run(s, {"name": "newmark", "beta": 0.0, "gamma": 0.5}, 2e-3, 50)
    _, b = _run(s, "central_differencing", 2e-3, 50)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.v, b.v, rtol=0, atol=1e-10)


@pytest.mark.parametrize("name", ["central_differencing", "staggered_implicit_explicit",
                                  {"name": "newmark", "beta": 0.0, "gamma": 0.5}])
def test_mixed_methods_do_one_linear_solve_and_no_newton(name):
    s = _cloth()
    assert s.linear_in_v
    integ, state = _run(s, name, 1e-3, 40)
    assert integ.stats.newton_iterations == 0
    assert integ.stats.linear_solves == 40
    assert np.all(np.isfinite(state.x))


def test_mixed_method_through_the_cli_counts_prove_the_fast_path(tmp_path):
    scene = {"dim": 2, "run": {"integrator": "staggered_implicit_explicit", "dt": 1e-3, "duration": 0.1, "fps": 20},
             "chain": [{"name": "r", "start": [0, 0], "end": [1, 0], "count": 8, "stiffness": 100.0,
                        "damping": 2.0, "pinned": [0]}],
             "forces": [{"type": "gravity"}, {"type": "drag", "D": 0.3}]}
    inertia.run(scene, out=tmp_path)
    import json
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["newton_iterations"] == 0
    assert summary["linear_solves"] == summary["steps"] == 100
    assert summary["output_linear_solves"] == summary["frames"] - 1


def test_staggered_implicit_explicit_changing_step_stays_second_order():
    order = analysis.convergence_order("staggered_implicit_explicit", alternate=1 / 3)
    assert abs(order - 2.0) < 0.15, order


def test_staggered_implicit_explicit_is_monotone_for_huge_damping():
    system = analysis.model_problem("drag", 1e4, x0=(0.0, 0.0), v0=(1.0, 0.0))
    integ = inertia.make_integrator("staggered_implicit_explicit").bind(system)
    state = integ.start(system.initial_state())
    last = 1.0
    for _ in range(20):
        state = integ.synchronize(integ.step(state, 0.1))  # D h = 1000
        assert 0.0 <= state.v[0, 0] <= last
        last = state.v[0, 0]


def test_newton_converges_quadratically_on_a_nonlinear_spring():
    s = inertia.System(3)
    s.add_particles([[0, 0, 0], [1.5, 0.2, 0.0], [1.5, 1.4, 0.3]], mass=[1.0, 0.5, 0.7], pinned=[0])
    s.add_force(inertia.Springs([[0, 1], [1, 2]], K=[300.0, 200.0], rest_length=[1.0, 1.0]))
    s.finalize()
    integ = inertia.make_integrator("backward_euler")
    solver = ImplicitSolver(s, SolveSettings(newton_rtol=1e-14, newton_max_iterations=30))
    h = 0.05
    solver.solve(ImplicitProblem(u_base=s.v0, c=h, x_base=s.x0, alpha=h, t=h), guess=s.v0)
    r = np.array(solver.newton.last_residuals)
    r = r[r > 1e-11 * r[0]]
    ratios = np.log(r[2:]) / np.log(r[1:-1])  # e_{k+1} ~ e_k^2: ratio of logs -> 2
    assert len(r) >= 4 and ratios[-1] > 1.7, r


def test_newton_failure_is_a_clear_error():
    s = _cloth(4)
    integ = inertia.make_integrator("backward_euler").with_solve(
        SolveSettings(newton_max_iterations=1, newton_rtol=1e-15)).bind(s)
    state = integ.start(s.initial_state())
    with pytest.raises(inertia.InertiaError, match="Newton did not converge in 1 iterations at t = "):
        integ.step(state, 0.05)


@pytest.mark.parametrize("solver", ["lu", "pardiso", "cholesky", "cg", "cg_block_jacobi", "cg_amg"])
def test_linear_solvers_agree(solver):
    if solver == "pardiso":
        pytest.importorskip("pypardiso")
    s = _cloth(8)
    ref = _run(s, {"name": "implicit_compromise"}, 5e-3, 5)[1]
    integ = inertia.make_integrator("implicit_compromise").with_solve(
        SolveSettings(linear_solver=solver, jacobian="auto")).bind(s)
    state = integ.start(s.initial_state())
    for _ in range(5):
        state = integ.step(state, 5e-3)
    np.testing.assert_allclose(state.x, ref.x, atol=1e-8)
    if solver.startswith("cg"):
        assert integ.stats.linear_iterations > 0


def test_pinned_particles_are_eliminated():
    s = _cloth(5)
    integ, state = _run(s, "backward_euler", 1e-2, 10)
    np.testing.assert_array_equal(state.x[0], s.x0[0])
    assert ImplicitSolver(s).assembler.nf == s.n - 1


def test_implicit_method_runs_stiff_cloth_far_past_the_explicit_limit():
    s = _cloth(8)
    from inertia.stability import step_limits
    lim = step_limits(s, inertia.make_integrator("symplectic_euler"))
    h = 20 * min(lim["dt_spring"], lim["dt_damping"])
    for name in ("backward_euler", "implicit_compromise"):
        _, state = _run(s, name, h, 30, rtol=1e-8)
        assert np.all(np.isfinite(state.x)) and np.abs(state.x).max() < 3.0
    from inertia.simulation import StabilityWarning
    with pytest.warns(StabilityWarning, match="exceeds the estimated stability limit of symplectic_euler"):
        sim = inertia.Simulation(s, "symplectic_euler", h, 30 * h, 1 / h)
    with pytest.raises(inertia.DivergenceError):
        sim.run(inertia.trajectory.MemoryRecorder(s, {}, {}), progress=False)


def test_backward_euler_energy_decays_trapezoidal_keeps_it():
    system = analysis.model_problem("spring", 100.0)
    e0 = sum(system.energy(system.initial_state()))
    for name, check in (("backward_euler", lambda e: e < 0.5 * e0), ("trapezoidal", lambda e: abs(e - e0) < 1e-9 * e0)):
        _, state = _run(system, name, 0.05, 200)
        assert check(sum(system.energy(state)))


@pytest.mark.parametrize("mode", ["exact", "symmetric", "definite", "velocity"])
def test_compiled_spring_assembly_equals_the_block_definition(mode):
    """Springs.scatter_jacobian (one compiled pass) adds exactly what jacobian_blocks defines."""
    from inertia.forces.base import Force
    rng = np.random.default_rng(5)
    s = inertia.System(3)
    inertia.add_grid(s, "c", origin=[0, 0, 0], size=[1, 1], resolution=[5, 5], plane="xz",
                     stiffness={"structural": 50.0, "shear": 20.0, "bending": 5.0}, damping=0.3)
    s.add_force(inertia.Springs([[0, 24], [3, 7]], K=[10.0, 4.0], rest_length=[0.0, 0.2], damping=0.1,
                                damping_model="simple"))
    s.finalize()
    x = s.x0 + rng.normal(scale=0.05, size=s.x0.shape)  # stretched and compressed springs
    v = rng.normal(size=x.shape)
    for f in s.forces:
        rows, cols, _, _ = f.jacobian_blocks(x, v, 0.0)
        pos = np.arange(len(rows))
        pos[::7] = -1  # some blocks left out, as for pinned particles
        a = np.zeros((len(rows), 3, 3))
        b = np.zeros((len(rows), 3, 3))
        f.scatter_jacobian(a, pos, x, v, 0.0, 0.3, -0.7, mode)
        Force.scatter_jacobian(f, b, pos, x, v, 0.0, 0.3, -0.7, mode)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_a_failed_implicit_solve_is_retried_in_halves():
    """Newton capped at 3 iterations cannot do the 0.05 s step of the cloth but can do its halves: the run
    completes with halved steps, and it is backward Euler still (close to the uncapped run at 0.05 s)."""
    from inertia.simulation import Simulation
    from inertia.trajectory import MemoryRecorder
    s = _cloth(6)
    capped = Simulation(s, "backward_euler", 0.05, 0.5, 10, solve={"newton_max_iterations": 3})
    result = capped.run(MemoryRecorder(s, {}, {}), progress=False)
    end = result.state
    assert result.halved_steps > 0
    assert end.t == pytest.approx(0.5, abs=1e-12)
    free = Simulation(s, "backward_euler", 0.05, 0.5, 10).run(MemoryRecorder(s, {}, {}), progress=False)
    ref = free.state
    assert free.halved_steps == 0
    fine = Simulation(s, "backward_euler", 0.05 / 16, 0.5, 10).run(MemoryRecorder(s, {}, {}), progress=False).state
    # the halved steps are shorter, so the capped run is nearer the fine-step solution than the 0.05 s one
    assert np.abs(end.x - fine.x).max() < np.abs(ref.x - fine.x).max()


def test_a_solve_that_fails_at_every_halving_is_a_divergence():
    from inertia.simulation import MAX_HALVINGS, Simulation
    from inertia.trajectory import MemoryRecorder
    s = _cloth(4)
    sim = Simulation(s, "backward_euler", 0.05, 0.2, 10, solve={"newton_max_iterations": 0})
    with pytest.raises(inertia.DivergenceError, match="the implicit solve failed: Newton did not converge") as info:
        sim.run(MemoryRecorder(s, {}, {}), progress=False)
    assert info.value.result.halved_steps == MAX_HALVINGS


def test_pardiso_analyses_the_pattern_once():
    pytest.importorskip("pypardiso")
    s = _cloth(8)
    integ, state = _run(s, "backward_euler", 0.02, 5, rtol=1e-10)
    solver = integ.solver
    assert solver.linear.name == "pardiso"  # auto picks it when installed
    assert integ.stats.factorizations >= 5 and solver.linear.pardiso.analyses == 1
    lu = inertia.make_integrator("backward_euler").with_solve(
        SolveSettings(linear_solver="lu", newton_rtol=1e-10)).bind(s)
    ref = lu.start(s.initial_state())
    for _ in range(5):
        ref = lu.step(ref, 0.02)
    np.testing.assert_allclose(state.x, ref.x, atol=1e-9)


class _OverstatedSpring(inertia.Force):
    """F = -k x whose Jacobian claims 100 times its stiffness: each Newton step goes 1 % of the way."""

    def __init__(self, k):
        self.k = k

    def add_forces(self, x, v, t, out):
        out -= self.k * x

    def jacobian_blocks(self, x, v, t, mode="exact"):
        return [0], [0], [-100.0 * self.k * np.eye(3)], None


def test_newton_that_stalls_is_stopped_early_with_a_clear_error():
    from inertia.solve.newton import STALL_WINDOW
    s = inertia.System(3)
    s.add_particles([[1.0, 0.0, 0.0]], mass=1.0)
    s.add_force(_OverstatedSpring(1e4))
    s.finalize()
    integ = inertia.make_integrator("backward_euler").bind(s)
    state = integ.start(s.initial_state())
    with pytest.raises(inertia.InertiaError, match="Newton stalled at t = 0.1 s"):
        integ.step(state, 0.1)
    # it gave up at the first test, long before newton_max_iterations (25)
    assert integ.stats.newton_iterations == 2 * STALL_WINDOW


def test_pardiso_runs_repeat_bit_for_bit():
    """MKL's threaded factorisation is made reproducible (MKL_CBWR): two identical backward Euler steps
    of the 32 x 32 hanging cloth (3066 unknowns) give identical bits; without MKL_CBWR they differed by
    1e-15 here."""
    pytest.importorskip("pypardiso")
    s = _hang_cloth(32)
    runs = []
    for _ in range(3):
        integ, state = _run(s, "backward_euler", 1 / 60, 1, rtol=1e-8)
        assert integ.solver.linear.name == "pardiso"
        runs.append(state.x)
    assert all(np.array_equal(runs[0], x) for x in runs[1:])


def test_line_search_backtracks_on_the_residual_when_newton_does_not_descend_the_potential():
    """A compressed spring whose transverse stiffness outweighs the mass (h^2 K (L/l - 1) > m) makes the exact
    Jacobian indefinite, and there the Newton direction d can climb the incremental potential (d . R >= 0):
    no step along d lowers it (the bisection used to return a step of 2^-13, |R| unchanged, and Newton
    stalled; seen on the drape after impacts). The search must then backtrack on |R|, which d descends."""
    s = inertia.System(3)
    s.add_particles([[0, 0, 0], [0.5, 0, 0]], mass=[1.0, 0.01], pinned=[0])
    s.add_force(inertia.Springs([[0, 1]], K=[100.0], rest_length=[1.0]))
    s.finalize()
    h = 0.1
    solver = ImplicitSolver(s)
    ub = np.zeros((2, 3))
    u = np.array([[0.0, 0.0, 0.0], [-2.0, 9.4, -0.2]])  # x1 = (0.3, 0.94, -0.02): |x1| = 0.987 < L
    p = ImplicitProblem(u_base=ub, c=h, x_base=s.x0, alpha=h, t=0.0)
    R = solver.residual(p, u)
    J = solver.assembler.jacobian(s.x0 + h * u, u, 0.0, h, h, "exact").toarray()
    assert np.linalg.eigvalsh(0.5 * (J + J.T)).min() < 0.0
    du = np.zeros_like(u)
    du[1] = np.linalg.solve(J, -R.ravel())
    assert float(du[1] @ R.ravel()) >= 0.0  # the case under test: d does not descend the potential
    norm = float(np.linalg.norm(R))
    u1, R1 = solver.newton._line_search(p, u, du, R, norm)
    assert np.linalg.norm(R1) <= 0.95 * norm
    assert np.allclose(R1, solver.residual(p, u1))


# ---- the linearly implicit variant: newton_fixed_iterations ----------------------------------------------------

def _fixed(spec, k=1):
    return inertia.make_integrator(spec).with_solve(SolveSettings(newton_fixed_iterations=k))


@pytest.mark.parametrize("spec", ["backward_euler", "trapezoidal", "implicit_compromise",
                                  {"name": "newmark", "preset": "linear_acceleration"}])
def test_one_newton_iteration_is_the_converged_method_on_the_test_equations(spec):
    """R is affine in u on the seed's test equations, so one Newton step from any guess is the converged
    update: the same step map to round-off, and the lab measures the same table row."""
    assert_same_method_on_the_test_equations(lambda: _fixed(spec), spec)


def test_one_newton_iteration_is_first_order_on_nonlinear_springs():
    """Linearly implicit backward Euler converges at order 1 (the converged method's order): the one Newton
    step from v + h/2 a leaves an O(h^2) velocity error per step."""
    integrators = chain_orders(lambda: _fixed("backward_euler"), 0.15)
    for steps, integ in zip((40, 80, 160, 320), integrators):
        assert integ.stats.newton_iterations == steps  # exactly one per step, no convergence test


def test_one_newton_iteration_holds_stiff_cloth_at_frame_steps():
    """The hang-1s cloth (12 x 12, 2000 N per unit strain) at h = 1/30, over 130 times the explicit limit: one
    definite Newton step per step keeps it stretched by under 7 %, and its energy never rises above the start."""
    s = _hang_cloth(12)
    springs = next(f for f in s.forces if isinstance(f, inertia.Springs))
    from inertia.stability import step_limits
    h = 1 / 30
    assert h > 100 * step_limits(s, inertia.make_integrator("symplectic_euler"))["dt_stable"]
    integ = _fixed("backward_euler").bind(s)
    assert integ.solver.mode == "definite"  # what "auto" takes with a fixed count
    state = integ.start(s.initial_state())
    e0, lowest = sum(s.energy(state)), 1.0
    for _ in range(30):
        state = integ.step(state, h)
        assert sum(s.energy(state)) <= e0
        lowest = min(lowest, state.x[:, 1].min())
    assert np.abs(springs.strain(state.x)).max() < 0.07
    assert integ.stats.newton_iterations == 30
    assert lowest < 0.1  # it swung down: the pins hold the 1 m cloth from y = 1


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "1"])
def test_newton_fixed_iterations_must_be_a_positive_integer(bad):
    with pytest.raises(inertia.SceneError, match="newton_fixed_iterations must be a positive integer") as info:
        inertia.Simulation(_cloth(3), "backward_euler", 0.01, 0.1, 10, solve={"newton_fixed_iterations": bad})
    assert info.value.key == "run.newton_fixed_iterations"


def test_pardiso_definite_is_cholesky_and_falls_back_to_ldlt_when_not_positive_definite():
    pytest.importorskip("pypardiso")
    import scipy.sparse as sp
    from inertia.solve import PardisoFactor
    rng = np.random.default_rng(0)
    B = sp.random(60, 60, density=0.1, random_state=1) + sp.eye(60)
    b = rng.standard_normal(60)
    for A, mtype in ((B @ B.T, 2), (B + B.T - 2.5 * sp.eye(60), -2)):
        A = sp.csr_matrix(A)
        f = PardisoFactor("definite")
        solve = f.factor(A.copy())
        assert f.mtype == mtype
        np.testing.assert_allclose(A @ solve(b), b, atol=1e-9 * np.abs(b).max() * abs(A).max())


def test_scene_run_with_one_newton_iteration_per_step_counts_one_factorisation_per_step(tmp_path):
    """[run] newton_fixed_iterations = 1 through the scene API: one Newton iteration, one linear solve per step."""
    scene = {"dim": 2, "run": {"integrator": "backward_euler", "dt": 0.02, "duration": 0.4, "fps": 10,
                               "newton_fixed_iterations": 1},
             "chain": [{"name": "r", "start": [0, 0], "end": [1, 0], "count": 8, "stiffness": 1000.0,
                        "damping": 2.0, "pinned": [0]}],
             "forces": [{"type": "gravity"}]}
    inertia.run(scene, out=tmp_path)
    import json
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["newton_iterations"] == summary["linear_solves"] == summary["steps"] == 20


def test_the_residual_sums_its_forces_through_system_force_in_the_systems_order():
    """System.force sums a subset of the forces in the system's order (adding into ``out`` with
    ``accumulate``), and the implicit residual's F is that sum: the explicitly treated forces (tree gravity) held
    at the predictor, then the others at u, added one by one, bit for bit."""
    from inertia.solve.problem import Residual
    from inertia.stats import StepStats
    rng = np.random.default_rng(3)
    s = inertia.System(dim=3)
    s.add_particles(rng.normal(size=(40, 3)), rng.normal(size=(40, 3)), mass=rng.uniform(0.5, 2.0, 40))
    forces = [s.add_force(inertia.Gravity()), s.add_force(inertia.MutualGravity(softening=0.1, method="tree")),
              s.add_force(inertia.Springs([[i, i + 1] for i in range(39)], K=50.0, damping=0.3)),
              s.add_force(inertia.Drag(0.2))]
    s.finalize()
    assert s.fused is None and [f.treated_explicitly for f in forces] == [False, True, False, False]
    x, v = s.x0, s.v0

    def by_hand(fs, x, v, start=None):
        out = np.zeros_like(x) if start is None else start.copy()
        for f in fs:
            f.add_forces(x, v, 0.0, out)
        return out

    subset = [forces[0], forces[2]]
    assert np.array_equal(s.force(x, v, 0.0, forces=subset), by_hand(subset, x, v))
    start = rng.normal(size=x.shape)
    got = s.force(x, v, 0.0, out=start.copy(), forces=subset, accumulate=True)
    assert np.array_equal(got, by_hand(subset, x, v, start))
    assert np.array_equal(s.force(x, v, 0.0, out=start.copy()), by_hand(forces, x, v))

    residual = Residual(s, StepStats())
    p = ImplicitProblem(u_base=v, c=1e-2, x_base=x, alpha=1e-2, t=0.0)
    u = v + 0.1 * rng.normal(size=v.shape)
    calls = []
    real = s.force
    s.force = lambda *a, **k: calls.append(k.get("forces")) or real(*a, **k)
    F = residual.forces(p, u)
    held = by_hand([forces[1]], p.position(v), v)
    assert np.array_equal(F, by_hand([forces[0], forces[2], forces[3]], p.position(u), u, held))
    assert calls == [[forces[1]], [forces[0], forces[2], forces[3]]]   # the held part, then the rest
