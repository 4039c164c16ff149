"""Aerodynamic drag (forces/aero.py): the law against hand-computed forces, F = -dP/dv, the Jacobians against
finite differences, a sheet moving with the wind feels nothing, and refining a cloth leaves its motion in air
converged where per-particle drag scales with the particle count."""
import numpy as np
import pytest

import inertia
from inertia.forces import AeroDrag, FORCE_TYPES
from inertia.scene import load_scene
from inertia.solve import SolveSettings

from helpers import _run

CN, CT = 1.3, 0.4


def _triangle(normal_drag=CN, tangent_drag=CT, wind=None):
    """One triangle (0,0,0), (2,0,0), (0,3,0): area 3, normal +-z."""
    s = inertia.System(3)
    s.add_particles([[0, 0, 0], [2, 0, 0], [0, 3, 0]], name="t")
    f = s.add_force(AeroDrag(normal_drag, tangent_drag, wind=wind, triangles=[[0, 1, 2]]))
    return s.finalize(), f


def _force(f, x, v, t=0.0):
    out = np.zeros_like(x)
    f.add_forces(x, v, t, out)
    return out


def _perturbed(dim, seed=3):
    """A 3 x 3 grid (3-D, 8 triangles) or a 5-particle chain (2-D, 4 segments), moved off its start."""
    rng = np.random.default_rng(seed)
    s = inertia.System(dim)
    if dim == 3:
        inertia.add_grid(s, "c", [0, 0, 0], [1, 1], [3, 3])
        f = s.add_force(AeroDrag(CN, CT, wind=[0.3, -0.2, 0.5], group="c"))
    else:
        inertia.add_chain(s, "c", [0, 0], [1, 0.3], 5)
        f = s.add_force(AeroDrag(CN, CT, wind=[0.3, -0.2], group="c"))
    s.finalize()
    return s, f, s.x0 + 0.1 * rng.normal(size=s.x0.shape), rng.normal(size=s.x0.shape)


def test_a_wind_normal_to_a_triangle_pushes_with_cn_times_area():
    """Wind 5 along the normal of a still triangle of area 3: F = 3 C_n 5 along the wind, a third per vertex."""
    s, f = _triangle(wind=[0.0, 0.0, 5.0])
    F = _force(f, s.x0, np.zeros((3, 3)))
    np.testing.assert_allclose(F, np.tile([0.0, 0.0, 5.0 * CN], (3, 1)), rtol=1e-14)


def test_a_wind_in_the_plane_of_a_triangle_pulls_with_ct_times_area():
    """Wind (4, 0, 0) in the triangle's plane: F = 3 C_t 4 along x; the normal coefficient plays no part."""
    s, f = _triangle(wind=[4.0, 0.0, 0.0])
    F = _force(f, s.x0, np.zeros((3, 3)))
    np.testing.assert_allclose(F, np.tile([4.0 * CT, 0.0, 0.0], (3, 1)), rtol=1e-14)
    s, f = _triangle(normal_drag=50.0, wind=[4.0, 0.0, 0.0])
    np.testing.assert_allclose(_force(f, s.x0, np.zeros((3, 3))).sum(0), [12.0 * CT, 0.0, 0.0], rtol=1e-14)


def test_the_relative_velocity_is_the_mean_of_the_vertices():
    """Vertices moving at 0, 0 and 6 along z in still air: the face moves at 2, F = -3 C_n 2 z, split evenly."""
    s, f = _triangle()
    v = np.array([[0.0, 0, 0], [0, 0, 0], [0, 0, 6.0]])
    np.testing.assert_allclose(_force(f, s.x0, v), np.tile([0.0, 0.0, -2.0 * CN], (3, 1)), rtol=1e-14)


def test_a_segment_in_2d_pushes_with_its_length():
    """2-D: a segment of length 2 along x in wind (0, 3): F = 2 C_n 3 along y, half per end."""
    s = inertia.System(2)
    inertia.add_chain(s, "r", [0, 0], [2, 0], 2)
    f = s.add_force(AeroDrag(CN, CT, wind=[0.0, 3.0], group="r"))
    s.finalize()
    np.testing.assert_allclose(_force(f, s.x0, np.zeros((2, 2))), [[0, 3 * CN], [0, 3 * CN]], rtol=1e-14)


@pytest.mark.parametrize("dim", [3, 2])
def test_force_is_minus_the_gradient_of_the_rayleigh_function(dim):
    """F = -dP/dv, P = 1/2 sum_e A (C_n (w.n)^2 + C_t |w - (w.n) n|^2), w = mean v - wind; P >= 0 so the
    power F . v in still air is -2P <= 0 (dissipative, no potential)."""
    s, f, x, v = _perturbed(dim)
    def P(v, wind=f.wind.value(0.0)):
        total = 0.0
        for e in f.elements:
            p = x[e]
            if dim == 3:
                N = 0.5 * np.cross(p[1] - p[0], p[2] - p[0])
            else:
                N = np.array([-(p[1] - p[0])[1], (p[1] - p[0])[0]])
            A = np.linalg.norm(N)
            n = N / A
            w = v[e].mean(0) - wind
            wn = w @ n
            total += 0.5 * A * (CN * wn**2 + CT * np.sum((w - wn * n) ** 2))
        return total

    h = 1e-6
    grad = np.zeros_like(v)
    for i in range(v.shape[0]):
        for a in range(dim):
            d = np.zeros_like(v)
            d[i, a] = h
            grad[i, a] = (P(v + d) - P(v - d)) / (2 * h)
    F = _force(f, x, v)
    np.testing.assert_allclose(F, -grad, atol=1e-8 * np.abs(F).max())
    assert f.energy(x, 0.0) is None
    f.wind = inertia.Keyframes([0.0], np.zeros((1, dim)))  # still air: the power is -2 P <= 0
    assert float(np.sum(_force(f, x, v) * v)) == pytest.approx(-2.0 * P(v, np.zeros(dim)), rel=1e-12)


@pytest.mark.parametrize("dim", [3, 2])
def test_jacobians_match_central_differences(dim):
    """dF/dv and dF/dx (the area and normal's dependence on positions) against central differences."""
    s, f, x, v = _perturbed(dim)
    jx, jv = (m.toarray() for m in f.jacobians(x, v, 0.3))
    size, h = x.size, 1e-6
    nx, nv = np.zeros((size, size)), np.zeros((size, size))
    for c in range(size):
        d = np.zeros(size)
        d[c] = h
        d = d.reshape(x.shape)
        nx[:, c] = (_force(f, x + d, v, 0.3) - _force(f, x - d, v, 0.3)).ravel() / (2 * h)
        nv[:, c] = (_force(f, x, v + d, 0.3) - _force(f, x, v - d, 0.3)).ravel() / (2 * h)
    assert np.abs(nx).max() > 0.05 and np.abs(nv).max() > 0.05
    np.testing.assert_allclose(jx, nx, atol=1e-8)
    np.testing.assert_allclose(jv, nv, atol=1e-8)


def test_the_symmetric_modes_keep_dfdv_and_leave_out_the_position_derivative():
    """dF/dx is the position derivative of a damping law: the symmetric and definite Jacobians leave it out;
    dF/dv is symmetric and -dF/dv positive semi-definite in every mode, with the same pattern."""
    s, f, x, v = _perturbed(3)
    rows, cols, bx, bv = f.jacobian_blocks(x, v, 0.0, "exact")
    assert bx is not None
    for mode in ("symmetric", "definite", "velocity"):
        r, c, bx_m, bv_m = f.jacobian_blocks(x, v, 0.0, mode)
        assert bx_m is None
        np.testing.assert_array_equal(r, rows)
        np.testing.assert_array_equal(c, cols)
        np.testing.assert_array_equal(bv_m, bv)
    jv = f.jacobians(x, v, 0.0)[1].toarray()
    np.testing.assert_allclose(jv, jv.T, atol=1e-15)
    assert np.linalg.eigvalsh(-jv).min() > -1e-12


def test_a_sheet_moving_with_the_wind_feels_no_force():
    """A cloth carried by the wind (any direction, any tilt) has zero relative velocity: zero force."""
    s = inertia.System(3)
    inertia.add_grid(s, "c", [0, 0, 0], [1, 2], [4, 5], plane="xy")
    wind = np.array([0.7, -1.1, 2.3])
    f = s.add_force(AeroDrag(CN, CT, wind=wind, group="c"))
    s.finalize()
    x = s.x0 + 0.05 * np.random.default_rng(0).normal(size=s.x0.shape)
    assert np.abs(_force(f, x, np.tile(wind, (s.n, 1)))).max() == 0.0
    assert np.abs(_force(f, x, np.zeros_like(x))).max() > 0.1


def test_keyframed_wind_is_followed():
    """Wind keyed from 0 to (0, 0, 2) over 1 s: at t = 0.5 a still triangle feels wind 1."""
    s, f = _triangle(wind=inertia.Keyframes([0.0, 1.0], [[0, 0, 0], [0, 0, 2.0]]))
    np.testing.assert_allclose(_force(f, s.x0, np.zeros((3, 3)), 0.5).sum(0), [0, 0, 3.0 * CN], rtol=1e-14)


def _cloth_scene(n, force, mass=0.05, bending=1000.0, gravity=True):
    data = {"grid": [{"name": "cloth", "origin": [0, 0, 0], "size": [1, 1], "resolution": [n, n], "plane": "xz",
                      "mass": mass, "stiffness": {"structural": 1000, "shear": 1000, "bending": bending},
                      "damping": 0.5}],
            "forces": ([{"type": "gravity"}] if gravity else []) + [force]}
    return load_scene(data).system


def _mean_velocity(system, v):
    return (system.mass[:, None] * v).sum(0) / system.mass.sum()


def test_refining_a_cloth_keeps_its_push_from_the_wind_where_drag_scales_with_particles():
    """The motivation: a 1 m^2 cloth of 0.05 kg at rest in a 2 m/s wind along its normal. The aerodynamic
    force totals A C_n 2 at 5 x 5, 10 x 10 and 20 x 20 (the same acceleration, 2 A C_n / m); per-particle drag
    with the same D totals N D 2, 16 times more at 20 x 20 than at 5 x 5."""
    aero = {"type": "aerodynamic", "normal_drag": CN, "group": "cloth", "wind": [0.0, 2.0, 0.0]}
    drag = {"type": "drag", "D": 0.1, "wind": [0.0, 2.0, 0.0]}
    totals = {}
    for n in (5, 10, 20):
        for name, spec in (("aero", aero), ("drag", drag)):
            s = _cloth_scene(n, spec, gravity=False)
            totals[name, n] = s.force(s.x0, s.v0, 0.0).sum(0)
    for n in (5, 10, 20):
        np.testing.assert_allclose(totals["aero", n] / 0.05, [0.0, 2.0 * CN / 0.05, 0.0], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(totals["drag", n], [0.0, n * n * 0.1 * 2.0, 0.0], rtol=1e-12)
    assert totals["drag", 20][1] / totals["drag", 5][1] == pytest.approx(16.0, rel=1e-12)


def test_refining_a_falling_cloth_keeps_its_terminal_velocity():
    """A flat 1 m^2 cloth of 0.05 kg falls from rest (backward Euler, 0.4 s, 8 time constants m/(A C_n)):
    its mean velocity nears m g/(A C_n) = 0.4905 m/s at 5 x 5, 10 x 10 and 20 x 20 alike (a few % faster as
    its edges, which carry more mass per area, droop). Per-particle drag tuned to match at 5 x 5 falls 16
    times slower at 20 x 20: its terminal velocity is m g/(N D)."""
    g, m, h, steps = 9.81, 0.05, 1 / 200, 80
    speeds = {}
    for n, spec in [(n, {"type": "aerodynamic", "normal_drag": 1.0, "group": "cloth"}) for n in (5, 10, 20)] \
            + [(n, {"type": "drag", "D": 1.0 / 25}) for n in (5, 20)]:
        s = _cloth_scene(n, spec, mass=m)
        _, state = _run(s, "backward_euler", h, steps, rtol=1e-8)
        speeds[spec["type"], n] = -_mean_velocity(s, state.v)[1]
    terminal = m * g / 1.0
    for n in (5, 10, 20):
        assert speeds["aerodynamic", n] == pytest.approx(terminal, rel=0.05)
    aero = [speeds["aerodynamic", n] for n in (5, 10, 20)]
    assert max(aero) / min(aero) < 1.04
    assert speeds["drag", 5] == pytest.approx(terminal, rel=0.01)
    assert speeds["drag", 5] / speeds["drag", 20] == pytest.approx(16.0, rel=0.01)


@pytest.mark.parametrize("n", [3, 7])
def test_an_area_lumped_sheet_relaxes_to_an_oblique_wind_exactly(n):
    """With masses lumped by area (m_i = rho x its triangles' area / 3) every particle of a flat sheet gets
    the same acceleration -(C_n w_n + C_t w_t)/rho, so the sheet moves rigidly and backward Euler gives the
    closed form v_k = w (1 - (1 + h C/rho)^-k) per component, at every resolution."""
    rho, h, steps = 0.2, 0.01, 30
    s = inertia.System(3)
    probe = inertia.System(3)
    for system in (probe, s):
        inertia.add_grid(system, "c", [0, 0, 0], [1, 1], [n, n], plane="xz")
    tri = AeroDrag(1.0, 1.0, group="c")
    probe.add_force(tri)
    probe.finalize()
    lumped = tri.per_particle_rates(probe.n)[1] * rho  # sum of A_e / 3 times rho
    s2 = inertia.System(3)
    s2.add_particles(probe.x0, mass=lumped, name="c")
    s2.add_faces(probe.faces)
    wind = np.array([0.5, 2.0, -1.0])  # normal (y) 2, in-plane (0.5, 0, -1)
    s2.add_force(AeroDrag(CN, CT, wind=wind, group="c"))
    s2.finalize()
    _, state = _run(s2, "backward_euler", h, steps, rtol=1e-13)
    expect_n = 2.0 * (1 - (1 + h * CN / rho) ** -steps)
    expect_t = np.array([0.5, -1.0]) * (1 - (1 + h * CT / rho) ** -steps)
    np.testing.assert_allclose(state.v[:, 1], expect_n, rtol=1e-9)
    np.testing.assert_allclose(state.v[:, [0, 2]], np.tile(expect_t, (s2.n, 1)), rtol=1e-9)


def _swaying_cloth(force):
    """A soft 6 x 6 cloth pinned at two corners, under gravity and ``force``."""
    s = inertia.System(3)
    inertia.add_grid(s, "c", [0, 1, 0], [1, 1], [6, 6], mass=0.5, damping=0.5, pinned=[[0, 0], [5, 0]],
                     stiffness={"structural": 200, "shear": 200, "bending": 20})
    s.add_force(inertia.Gravity())
    s.add_force(force)
    return s.finalize()


def test_implicit_and_mixed_methods_run_a_cloth_in_wind():
    """A pinned cloth in wind, 0.2 s: backward Euler (Newton with the exact Jacobian: a few iterations per step)
    and staggered_implicit_explicit (linear in v: one linear solve per step, no Newton) agree with RK4 to their
    first-order errors (the mixed method's velocity update is backward Euler on damping)."""
    make = lambda: AeroDrag(2.0, 0.2, wind=[0.0, 0.0, 3.0], group="c")  # noqa: E731
    _, ref = _run(_swaying_cloth(make()), "rk4", 1e-3, 200)
    integ, mixed = _run(_swaying_cloth(make()), "staggered_implicit_explicit", 1e-3, 200)
    assert integ.stats.newton_iterations == 0 and integ.stats.linear_solves == 200
    np.testing.assert_allclose(mixed.x, ref.x, atol=1e-3)
    integ, be = _run(_swaying_cloth(make()), "backward_euler", 2e-3, 100)
    assert 0 < integ.stats.newton_iterations <= 3 * 100
    np.testing.assert_allclose(be.x, ref.x, atol=2e-3)
    assert np.abs(ref.x - _swaying_cloth(make()).x0).max() > 0.05  # the wind moved it


def test_local_global_refuses_it_for_lack_of_a_constant_bound():
    s = _swaying_cloth(AeroDrag(1.0, group="c"))
    integ = inertia.make_integrator("backward_euler").with_solve(SolveSettings(nonlinear_solver="local_global"))
    with pytest.raises(inertia.SceneError, match="AeroDrag"):
        integ.bind(s).start(s.initial_state())


def test_stability_rates_are_the_sheet_damping():
    """per_particle_rates: no stiffness; damping A_e max(C_n, C_t)/3 per vertex, summing to A max(C)."""
    s = inertia.System(3)
    inertia.add_grid(s, "c", [0, 0, 0], [2, 1], [5, 4])
    f = s.add_force(AeroDrag(CN, 3.0, group="c"))
    s.finalize()
    k, c = f.per_particle_rates(s.n)
    assert np.all(k == 0)
    assert c.sum() == pytest.approx(2.0 * 3.0, rel=1e-12)


def test_scene_tables_build_it():
    data = {"grid": [{"name": "cloth", "origin": [0, 1, 0], "size": [1, 1], "resolution": [4, 4]}],
            "particles": [{"name": "kite", "x": [[0, 0, 0], [1, 0, 0], [0, 1, 0]]}],
            "forces": [{"type": "aerodynamic", "normal_drag": 2.0, "tangent_drag": 0.1, "group": "cloth",
                        "wind": [[0, 0, 0, 0], [1, 0, 0, 3]]},
                       {"type": "aerodynamic", "normal_drag": 1.0, "group": "kite", "triangles": [[0, 1, 2]]}]}
    s = load_scene(data).system
    cloth, kite = s.forces[-2:]
    assert FORCE_TYPES["aerodynamic"] is AeroDrag
    assert len(cloth.elements) == 2 * 3 * 3 and cloth.tangent_drag == 0.1
    np.testing.assert_allclose(cloth.wind.value(0.5), [0, 0, 1.5])
    np.testing.assert_array_equal(kite.elements, [s.group("kite")])
    assert np.all(np.isin(cloth.elements, s.group("cloth")))
    chain = {"dim": 2, "chain": [{"name": "rope", "start": [0, 0], "end": [1, 0], "count": 4}],
             "forces": [{"type": "aerodynamic", "normal_drag": 1.0, "group": "rope"}]}
    assert load_scene(chain).system.forces[-1].elements.tolist() == [[0, 1], [1, 2], [2, 3]]


@pytest.mark.parametrize("table,dim,match", [
    ({"normal_drag": 1.0}, 2, "name a chain's group"),
    ({"normal_drag": 1.0, "group": "ball"}, 3, "group 'ball' has no faces"),
    ({"normal_drag": 1.0, "triangles": [[0, 1, 2]]}, 2, "triangles are for 3-D"),
    ({"normal_drag": 1.0, "group": "ball", "triangles": [[0, 1, 5]]}, 3, "out of range for 3 particles"),
    ({"normal_drag": 1.0, "group": "ball", "triangles": [[0, 1, 1]]}, 3, "repeats a particle"),
    ({"normal_drag": 1.0, "group": "line", "triangles": [[0, 1, 2]]}, 3, "zero area"),
    ({"normal_drag": -1.0, "group": "ball"}, 3, "normal_drag"),
])
def test_bad_tables_are_refused_with_where(table, dim, match):
    pts = [[0, 0, 0], [1, 0, 0], [0, 1, 0]] if dim == 3 else [[0, 0], [1, 0], [0, 1]]
    data = {"dim": dim, "particles": [{"name": "ball", "x": pts},
                                      {"name": "line", "x": [p[:dim] for p in [[0, 0, 0], [1, 0, 0], [2, 0, 0]]]}],
            "forces": [{"type": "aerodynamic", **table}]}
    with pytest.raises(inertia.SceneError, match=match) as err:
        load_scene(data)
    assert "forces[0]" in str(err.value)
