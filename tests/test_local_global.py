"""Local/global iterations (nonlinear_solver = "local_global"): the forces' Hessian bounds, the iteration's
fixed point (Newton's answer), its descent of the incremental potential, and the scene settings."""
import json

import numpy as np
import pytest

import inertia
from inertia.solve import ImplicitProblem, ImplicitSolver, SolveSettings
from inertia.forces.base import blocks_to_csr

from helpers import _cloth, _hang_cloth, _run, assert_same_method_on_the_test_equations, chain_orders


def _local_global(spec, iterations=10, history=5, rtol=1e-8, smoothing=0):
    return inertia.make_integrator(spec).with_solve(SolveSettings(
        nonlinear_solver="local_global", local_global_iterations=iterations, local_global_history=history,
        newton_rtol=rtol, local_global_smoothing=smoothing))


def _bound_matrices(force, n, dim):
    """W_x (x) I and W_v (x) I of force.hessian_bound() as dense (n dim, n dim) matrices."""
    rows, cols, wx, wv = force.hessian_bound()
    out = []
    for w in (wx, wv):
        W = np.zeros((n, n))
        if w is not None:
            np.add.at(W, (rows, cols), np.broadcast_to(w, np.shape(rows)))
        out.append(np.kron(W, np.eye(dim)))
    return out


def _spring_cases():
    """Springs stretched, compressed, nearly collapsed and of zero rest length, both dampings; anchors."""
    pairs = [[0, 1], [1, 2], [2, 3], [0, 3], [1, 3]]
    yield inertia.Springs(pairs, K=[300.0, 50.0, 80.0, 10.0, 120.0], rest_length=[1.0, 2.0, 0.05, 0.0, 0.7],
                          damping=[0.3, 1.0, 0.2, 0.5, 2.0])
    yield inertia.Springs(pairs, K=40.0, rest_length=1.5, damping=0.8, damping_model="simple")
    yield inertia.Anchor([0, 2], K=[30.0, 70.0], target=[[0.0, 0.5, 0.0], [1.0, 1.0, 1.0]], rest_length=[0.0, 0.4],
                         damping=[0.4, 0.9])
    yield inertia.Drag(0.7, cross_section=[1.0, 2.0, 0.5, 3.0])


@pytest.mark.parametrize("case", range(4))
def test_hessian_bounds_bound_the_jacobian_at_every_state(case):
    """-dF/dx <= W_x (x) I and -dF/dv <= W_v (x) I (the symmetric Jacobian: damping's position derivative
    left out) at random states, stretched and
    compressed, and tight: the difference is singular (the axial direction of a spring, the whole bound of
    a zero-rest-length spring and of drag)."""
    force = list(_spring_cases())[case]
    rng = np.random.default_rng(case)
    s = inertia.System(3)
    s.add_particles(rng.uniform(0, 1, (4, 3)), mass=1.0)
    s.add_force(force)
    s.finalize()
    Wx, Wv = _bound_matrices(force, 4, 3)
    for _ in range(20):
        x, v = rng.normal(size=(4, 3)) * rng.choice([0.05, 1.0, 3.0]), rng.normal(size=(4, 3))
        rows, cols, jx, jv = force.jacobian_blocks(x, v, 0.0, "symmetric")
        for W, J in ((Wx, jx), (Wv, jv)):
            if J is None:
                continue
            J = -blocks_to_csr(rows, cols, J, 4, 3).toarray()
            gap = np.linalg.eigvalsh(W - 0.5 * (J + J.T))
            scale = np.abs(W).max()
            assert gap.min() >= -1e-9 * scale
            assert abs(gap.min()) <= 1e-9 * scale  # tight
    assert inertia.Gravity().hessian_bound()[2:] == (None, None)


def test_a_force_without_a_bound_is_a_clear_error():
    s = inertia.System(3)
    s.add_particles([[1.0, 0.0, 0.0]], mass=1.0)
    s.add_force(inertia.PointGravity([0.0, 0.0, 0.0], GM=1.0))
    s.finalize()
    with pytest.raises(inertia.SceneError, match="PointGravity has no constant Hessian bound.*\"newton\""):
        ImplicitSolver(s, SolveSettings(nonlinear_solver="local_global"))


@pytest.mark.parametrize("spec", ["backward_euler", "trapezoidal", "implicit_compromise",
                                  {"name": "newmark", "preset": "linear_acceleration"}])
def test_one_iteration_is_the_converged_method_on_the_test_equations(spec):
    """On a = -K x and a = -D v the bound is the exact Jacobian: one iteration is Newton's step from any
    guess, so the step map and the lab's limits are the converged method's."""
    assert_same_method_on_the_test_equations(lambda: _local_global(spec, 1), spec)


@pytest.mark.parametrize("history", [0, 5])
@pytest.mark.parametrize("spec", ["backward_euler", "implicit_compromise"])
def test_iterated_to_the_tolerance_it_is_newtons_answer(spec, history):
    """The fixed point of u <- u - A^-1 R(u) (and of its L-BFGS form) is R(u) = 0: on a damped cloth with
    drag, nonlinear in x and v, enough iterations give Newton's states."""
    s = _cloth(6)
    _, newton = _run(s, spec, 0.02, 10, rtol=1e-12)
    integ = _local_global(spec, 8000, history, rtol=1e-12).bind(s)
    state = integ.start(s.initial_state())
    for _ in range(10):
        state = integ.step(state, 0.02)
    np.testing.assert_allclose(state.x, newton.x, rtol=0, atol=1e-7)
    np.testing.assert_allclose(state.v, newton.v, rtol=0, atol=1e-5)
    assert integ.stats.newton_iterations == 0 and integ.stats.factorizations == 1
    assert integ.stats.local_global_iterations < 10 * 8000  # it stopped at the tolerance


def _potential(s, u, ub, c, xb, alpha):
    """Backward Euler's incremental potential for conservative forces and drag F = -d u:
    1/2 |u - u_b|^2_M + (c / alpha) E(x_b + alpha u) + c/2 sum d |u|^2."""
    drag = sum(0.5 * float(np.sum(f.coeff[:, None] * u[f.idx] ** 2)) for f in s.forces
               if isinstance(f, inertia.Drag))
    du = (u - ub)[s.free]
    inertial = 0.5 * float(np.sum(s.mass[s.free, None] * du * du))
    return inertial + c / alpha * s.potential_energy(xb + alpha * u, 0.0) + c * drag


def test_plain_iterations_lower_the_incremental_potential():
    """A bounds the Hessian (majorisation), so every plain iteration lowers the potential; here on the hang
    cloth (springs without damping: R is then exactly the potential's gradient) buckled by a random kick, at
    h = 1/30, springs compressed and stretched."""
    s = inertia.System(3)
    inertia.add_grid(s, "c", [0, 1, 0], [1, 1], [10, 10], plane="xz", mass=0.5,
                     stiffness={"structural": 2000, "shear": 2000, "bending": 200}, damping=0.0,
                     pinned=[[0, 0], [9, 0]])
    s.add_force(inertia.Gravity())
    s.add_force(inertia.Drag(0.1, mass_proportional=True))
    s.finalize()
    rng = np.random.default_rng(3)
    xb = s.x0 + 0.03 * rng.normal(size=s.x0.shape) * s.free[:, None]
    ub = rng.normal(size=s.x0.shape) * s.free[:, None]
    h = 1 / 30
    values = []
    for k in range(1, 16):
        solver = ImplicitSolver(s, SolveSettings(nonlinear_solver="local_global", local_global_iterations=k,
                                                 local_global_history=0))
        u = solver.solve(ImplicitProblem(u_base=ub, c=h, x_base=xb, alpha=h, t=0.0), guess=ub)
        values.append(_potential(s, u, ub, h, xb, h))
    start = _potential(s, ub, ub, h, xb, h)
    assert values[0] < start and np.all(np.diff(values) < 0), values


@pytest.mark.parametrize("h, history, lowest", [(1 / 30, 5, 0.2), (1 / 60, 0, 0.25)])
def test_a_few_iterations_hold_the_stiff_cloth_at_frame_steps(h, history, lowest):
    """The hang-1s cloth (12 x 12) at frame steps, 50-100 times the explicit limit, 10 iterations per step:
    no blow-up, stretched under 7 %, energy never above the start, and it swings down from y = 1 (less far
    than converged Newton, whose cloth reaches y < 0.1: the unconverged iterations damp the soft bending
    modes; plain iterations at h = 1/30 reach only y = 0.65)."""
    s = _hang_cloth(12)
    springs = next(f for f in s.forces if isinstance(f, inertia.Springs))
    integ = _local_global("backward_euler", 10, history).bind(s)
    state = integ.start(s.initial_state())
    e0, low = sum(s.energy(state)), 1.0
    for _ in range(round(1 / h)):
        state = integ.step(state, h)
        assert sum(s.energy(state)) <= e0
        low = min(low, state.x[:, 1].min())
    assert np.abs(springs.strain(state.x)).max() < 0.07
    assert low < lowest
    assert integ.stats.local_global_iterations <= 10 * round(1 / h) and integ.stats.factorizations == 1


def test_the_mixed_methods_keep_their_one_linear_solve():
    """alpha = 0 and forces linear in v: R is affine, so the exact single solve stays."""
    s = _cloth(6)
    integ = _local_global("central_differencing", rtol=1e-12).bind(s)
    _, ref = _run(s, "central_differencing", 1e-3, 20)
    state = integ.start(s.initial_state())
    for _ in range(20):
        state = integ.step(state, 1e-3)
    np.testing.assert_allclose(state.x, ref.x, atol=1e-12)
    assert integ.stats.local_global_iterations == 0


@pytest.mark.parametrize("key, bad, text", [("local_global_iterations", 0, "positive integer"),
                                            ("local_global_iterations", 2.5, "positive integer"),
                                            ("local_global_iterations", True, "positive integer"),
                                            ("local_global_history", -1, "integer >= 0"),
                                            ("local_global_history", "5", "integer >= 0"),
                                            ("local_global_smoothing", -1, "integer >= 0"),
                                            ("nonlinear_solver", "gauss_seidel", "unknown nonlinear solver")])
def test_bad_settings_are_clear_errors(key, bad, text):
    with pytest.raises(inertia.SceneError, match=text) as info:
        inertia.Simulation(_cloth(3), "backward_euler", 0.01, 0.1, 10, solve={key: bad})
    assert info.value.key == f"run.{key}"


def test_scene_run_counts_the_iterations_and_one_factorisation(tmp_path):
    """[run] nonlinear_solver = "local_global" through the scene API: at most local_global_iterations per
    step, one factorisation (the steps that land on frames reuse dt's)."""
    scene = {"dim": 2, "run": {"integrator": "backward_euler", "dt": 0.02, "duration": 0.4, "fps": 30,
                               "nonlinear_solver": "local_global", "local_global_iterations": 6},
             "chain": [{"name": "r", "start": [0, 0], "end": [1, 0], "count": 8, "stiffness": 1000.0,
                        "damping": 2.0, "pinned": [0]}],
             "forces": [{"type": "gravity"}]}
    inertia.run(scene, out=tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["steps"] > 20  # frames at 1/30 cut steps of 1/50
    assert summary["newton_iterations"] == 0 and summary["factorizations"] <= 3
    assert summary["steps"] < summary["local_global_iterations"] <= 6 * summary["steps"]


def test_swinging_chain_is_first_order_with_a_fixed_count():
    """With a fixed count the step is backward Euler's up to the unconverged residual: on the nonlinear
    chain the method still converges at order 1 (the bound's error shrinks with h)."""
    for integ in chain_orders(lambda: _local_global("backward_euler", 4, 0), 0.2):
        assert integ.stats.newton_iterations == 0

def test_lbfgs_needs_far_fewer_iterations_than_the_plain_step():
    """To the same tolerance on the damped cloth, L-BFGS (history 5) needs under a tenth of the plain
    iterations (measured: 3291 against 58509 over 10 steps): the plain step barely moves the soft modes."""
    counts = []
    for history in (0, 5):
        s = _cloth(6)
        integ = _local_global("backward_euler", 20000, history, rtol=1e-12).bind(s)
        state = integ.start(s.initial_state())
        for _ in range(10):
            state = integ.step(state, 0.02)
        counts.append(integ.stats.local_global_iterations)
    assert counts[1] < 0.1 * counts[0], counts


def test_drape_with_local_global_stays_outside_the_sphere_and_above_the_ground():
    """The drape scene (8 x 8) with backward Euler by local/global iterations: the contact stage after each
    step keeps every particle out of the sphere and above the ground, and the cloth lies on the sphere."""
    from inertia.scene import load_scene
    data = inertia.load_scene("drape").data
    data["grid"][0]["resolution"] = [8, 8]
    scene = load_scene(data, {"integrator": "backward_euler", "dt": 1 / 240, "duration": 0.8, "fps": 10,
                              "nonlinear_solver": "local_global", "local_global_iterations": 10})
    traj, summary, failure = inertia.simulate(scene)
    assert failure is None
    x = traj.x
    depth = np.linalg.norm(x - np.array([0.5, 0.3, 0.5]), axis=2) - 0.3
    assert depth.min() >= -1e-3 and x[..., 1].min() >= -1e-3
    assert summary["contact"]["contacts"] > 0 and np.abs(depth[-1]).min() < 1e-9
    assert 0 < summary["local_global_iterations"] <= 10 * summary["steps"]


def test_smoothing_reaches_newtons_answer_in_fewer_iterations_and_every_sweep_lowers_the_residual():
    """With block-Jacobi sweeps after each global step the fixed point is still R(u) = 0 (Newton's states on
    the damped cloth with drag); to the same tolerance it needs under a third of the iterations (measured:
    660 with one sweep against 3291, 1337 force evaluations against 3312); each kept sweep lowers |R|, and
    the solve reports |R| after every update."""
    s = _cloth(6)
    _, newton = _run(s, "backward_euler", 0.02, 10, rtol=1e-12)
    counts = {}
    for smoothing in (0, 1):
        integ = _local_global("backward_euler", 20000, rtol=1e-12, smoothing=smoothing).bind(s)
        lg = integ.solver.local_global
        state, sweeps = integ.start(s.initial_state()), 0
        for _ in range(10):
            state = integ.step(state, 0.02)
            norms, kinds = lg.last_residuals, lg.last_kinds
            assert len(norms) == len(kinds) and kinds[0] == "start"
            assert kinds.count("global") <= integ.stats.local_global_iterations
            for before, after, kind in zip(norms, norms[1:], kinds[1:]):
                if kind == "sweep":
                    sweeps += 1
                    assert after < before
        np.testing.assert_allclose(state.x, newton.x, rtol=0, atol=1e-7)
        np.testing.assert_allclose(state.v, newton.v, rtol=0, atol=1e-5)
        assert (sweeps > 0) == (smoothing > 0)
        counts[smoothing] = integ.stats.local_global_iterations, integ.stats.force_evaluations
    assert counts[1][0] < counts[0][0] / 3 and counts[1][1] < counts[0][1] / 2, counts


def test_the_smoother_is_the_inverse_of_the_definite_jacobians_diagonal_blocks():
    """inverse_diagonal_blocks against the assembled definite Jacobian's diagonal blocks, on a cloth (springs
    stretched and compressed) with drag and anchors."""
    from inertia.solve.assembly import Assembler
    from inertia.solve.local_global import inverse_diagonal_blocks
    s = inertia.System(3)
    inertia.add_grid(s, "c", [0, 1, 0], [1, 1], [5, 5], mass=0.5, stiffness={"structural": 200, "shear": 200,
                     "bending": 20}, damping=0.5, pinned=[[0, 0]])
    s.add_force(inertia.Drag(0.1, mass_proportional=True))
    s.add_force(inertia.Anchor([3, 7], K=30.0, target=[[0.0, 0.5, 0.0], [1.0, 1.0, 1.0]], damping=0.4))
    s.finalize()
    rng = np.random.default_rng(5)
    x, u = s.x0 + 0.05 * rng.normal(size=s.x0.shape), rng.normal(size=s.x0.shape)
    h = 0.01
    p = ImplicitProblem(u_base=u, c=h, x_base=x - h * u, alpha=h, t=0.0)
    J = Assembler(s).jacobian(x, u, 0.0, h, h, "definite").toarray()
    free = np.flatnonzero(s.free)
    blocks = np.array([J[3 * k:3 * k + 3, 3 * k:3 * k + 3] for k in range(len(free))])
    np.testing.assert_allclose(inverse_diagonal_blocks(s, p, u, free) @ blocks,
                               np.broadcast_to(np.eye(3), blocks.shape), atol=1e-9)
