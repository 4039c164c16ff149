"""Mutual gravity by direct summation and by the Barnes-Hut tree: accuracy, conservation, determinism across
thread counts, the compiled energy, and the implicit methods' explicit treatment of the tree."""
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import inertia
from inertia.errors import SceneError
from inertia.forces.gravity import TREE_FROM
from inertia.scene import load_scene
from inertia.solve.assembly import Assembler


def ball(n, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    return u * rng.uniform(0.0, 1.0, n)[:, None] ** (1.0 / 3.0)


def gravity_system(x, m, dim=3, **kwargs):
    system = inertia.System(dim=dim)
    system.add_particles(x, mass=m)
    force = system.add_force(inertia.MutualGravity(**kwargs))
    system.finalize()
    return system, force


def forces(force, x):
    out = np.zeros_like(x)
    force.add_forces(x, np.zeros_like(x), 0.0, out)
    return out


def scalar_gather(x, m, G, eps2):
    """The direct sum as the scalar gather computes it, one target at a time, sources in index order."""
    n, dim = x.shape
    out = np.zeros_like(x)
    for i in range(n):
        acc = [0.0, 0.0, 0.0]
        for j in range(n):
            if j == i:
                continue
            d = [x[i, k] - x[j, k] for k in range(dim)] + [0.0] * (3 - dim)
            s2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2] + eps2
            w = m[j] / (s2 * math.sqrt(s2))
            acc = [acc[k] + w * d[k] for k in range(3)]
        for k in range(dim):
            out[i, k] += -G * m[i] * acc[k]
    return out


@pytest.mark.parametrize("dim", [2, 3])
def test_direct_forces_equal_the_scalar_gather_bit_for_bit(dim):
    rng = np.random.default_rng(3)
    n = 150  # more than two tiles, the last one partial
    x = rng.standard_normal((n, dim))
    m = rng.uniform(0.5, 2.0, n)
    _, force = gravity_system(x, m, dim, G=1.3, softening=0.05, method="direct")
    assert np.array_equal(forces(force, x), scalar_gather(x, m, 1.3, 0.05 ** 2))


def test_direct_energy_equals_the_pair_sum():
    rng = np.random.default_rng(4)
    x = rng.standard_normal((60, 3))
    m = rng.uniform(0.5, 2.0, 60)
    _, force = gravity_system(x, m, G=0.7, softening=0.1, method="direct")
    expected = 0.0
    for a in range(59):
        r = x[a + 1:] - x[a]
        expected -= 0.7 * m[a] * float(np.sum(m[a + 1:] / np.sqrt(np.einsum("ij,ij->i", r, r) + 0.01)))
    assert force.energy(x, 0.0) == pytest.approx(expected, rel=1e-13)


def test_direct_energy_gradient_is_minus_the_force():
    rng = np.random.default_rng(5)
    x = rng.standard_normal((12, 3))
    m = rng.uniform(0.5, 2.0, 12)
    _, force = gravity_system(x, m, softening=0.2, method="direct")
    h = 1e-6
    grad = np.zeros_like(x)
    for i in range(12):
        for k in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, k] += h
            xm[i, k] -= h
            grad[i, k] = (force.energy(xp, 0.0) - force.energy(xm, 0.0)) / (2 * h)
    assert np.allclose(-grad, forces(force, x), rtol=1e-6, atol=1e-8)


def test_direct_sum_agrees_with_pytreegrav_brute_force():
    pytreegrav = pytest.importorskip("pytreegrav")
    x = ball(500, seed=6)
    m = np.random.default_rng(6).uniform(0.5, 1.5, 500)
    _, force = gravity_system(x, m, G=1.0, softening=0.0, method="direct")
    theirs = pytreegrav.Accel(x, m, None, method="bruteforce", G=1.0)
    assert np.allclose(forces(force, x) / m[:, None], theirs, rtol=1e-10, atol=0.0)


def rms_error(approx, exact):
    return float(np.sqrt(np.mean(np.sum((approx - exact) ** 2, axis=1) / np.sum(exact ** 2, axis=1))))


#: RMS relative force errors of a monopole Barnes-Hut tree on a uniform ball (pytreegrav at N = 16,000, in
#: line with Hernquist 1987's figures for the monopole): the quadrupole tree must do at least as well
MONOPOLE_RMS = {0.3: 0.001, 0.5: 0.0031, 0.7: 0.0065}


@pytest.fixture(scope="module")
def uniform_ball():
    n = 3000
    x = ball(n, seed=1)
    m = np.full(n, 1.0 / n)
    _, direct = gravity_system(x, m, softening=0.01, method="direct")
    return x, m, forces(direct, x), direct.energy(x, 0.0)


@pytest.mark.parametrize("theta", sorted(MONOPOLE_RMS))
def test_tree_force_error_within_barnes_hut_figures(uniform_ball, theta):
    x, m, exact, _ = uniform_ball
    _, tree = gravity_system(x, m, softening=0.01, method="tree", theta=theta)
    assert rms_error(forces(tree, x), exact) <= MONOPOLE_RMS[theta]


def test_tree_error_falls_with_theta_and_its_energy_approaches_the_direct_one(uniform_ball):
    x, m, exact, e_direct = uniform_ball
    errors, energy_errors = [], []
    for theta in (0.9, 0.6, 0.3):
        _, tree = gravity_system(x, m, softening=0.01, method="tree", theta=theta)
        errors.append(rms_error(forces(tree, x), exact))
        energy_errors.append(abs(tree.energy(x, 0.0) / e_direct - 1.0))
    assert errors[0] > errors[1] > errors[2] > 0.0
    assert max(energy_errors) < 1e-3 and energy_errors[2] < 1e-5


def test_tree_agrees_with_pytreegrav_on_an_unsoftened_clustered_cloud():
    pytreegrav = pytest.importorskip("pytreegrav")
    rng = np.random.default_rng(7)
    x = np.concatenate([0.05 * rng.standard_normal((800, 3)) + c for c in ([0, 0, 0], [1, 0.3, 0], [0, 2, 1])])
    m = rng.uniform(0.5, 1.5, len(x))
    _, tree = gravity_system(x, m, softening=0.0, method="tree", theta=0.5)
    exact = pytreegrav.Accel(x, m, None, method="bruteforce", G=1.0)
    theirs = pytreegrav.Accel(x, m, None, method="tree", theta=0.5, G=1.0)
    ours = rms_error(forces(tree, x) / m[:, None], exact)
    assert ours <= rms_error(theirs, exact) and ours < 3e-3


def test_tree_momentum_drift_is_bounded():
    """The tree's forces are not exactly equal and opposite: the total stays a small fraction of the forces'
    magnitudes, and the momentum of a collapsing ball drifts by a small fraction of the momenta present."""
    n = 2500
    x = ball(n, seed=2)
    m = np.full(n, 1.0 / n)
    system, tree = gravity_system(x, m, softening=0.05, method="tree", theta=0.7)
    f = forces(tree, x)
    assert np.linalg.norm(f.sum(axis=0)) < 1e-3 * np.abs(f).sum(axis=0).max()
    stepper = inertia.make_integrator("staggered_symplectic_euler").bind(system)
    state = stepper.start(system.initial_state())
    for _ in range(40):
        state = stepper.step(state, 5e-3)
    state = stepper.synchronize(state) if hasattr(stepper, "synchronize") else state
    momentum = np.linalg.norm((m[:, None] * state.v).sum(axis=0))
    assert momentum < 1e-3 * float(np.sum(m * np.linalg.norm(state.v, axis=1)))


DETERMINISM = """
import hashlib, sys
import numpy as np
import inertia
rng = np.random.default_rng(0)
x = rng.standard_normal((6000, 3))
m = rng.uniform(0.5, 1.5, 6000)
digest = hashlib.sha256()
for method in ("tree", "direct"):
    system = inertia.System(dim=3)
    system.add_particles(x, mass=m)
    force = system.add_force(inertia.MutualGravity(softening=0.02, method=method, theta=0.6))
    system.finalize()
    out = np.zeros_like(x)
    force.add_forces(x, np.zeros_like(x), 0.0, out)
    digest.update(out.tobytes())
    digest.update(np.float64(force.energy(x, 0.0)).tobytes())
print(digest.hexdigest())
"""


def test_results_do_not_depend_on_the_thread_count():
    digests = []
    for threads in ("1", "2"):
        env = {**os.environ, "NUMBA_NUM_THREADS": threads}
        run = subprocess.run([sys.executable, "-c", DETERMINISM], env=env, capture_output=True, text=True,
                             timeout=600)
        assert run.returncode == 0, run.stderr
        digests.append(run.stdout.strip())
    assert digests[0] == digests[1] and len(digests[0]) == 64


def test_auto_takes_the_tree_from_the_crossover_on():
    for n, tree in ((TREE_FROM - 1, False), (TREE_FROM, True)):
        _, force = gravity_system(ball(n), np.ones(n), softening=0.1)
        assert force.uses_tree is tree and force.treated_explicitly is tree
        assert force.describe()["method"] == ("tree" if tree else "direct")


def test_tree_in_2d_matches_direct_closely():
    rng = np.random.default_rng(8)
    x = rng.uniform(-1.0, 1.0, (3000, 2))
    m = np.ones(3000)
    _, direct = gravity_system(x, m, dim=2, softening=0.02, method="direct")
    _, tree = gravity_system(x, m, dim=2, softening=0.02, method="tree", theta=0.5)
    assert rms_error(forces(tree, x), forces(direct, x)) < 3e-3


def test_implicit_method_treats_tree_gravity_explicitly():
    """Backward Euler with tree gravity and linear drag -D v: gravity is held at the predictor x + h v, so
    M (v1 - v) = h (F_g(x + h v) - D v1), v1 = (M v + h F_g(x + h v)) / (M + h D)."""
    n, D, h = 2500, 0.3, 1e-2
    x = ball(n, seed=3)
    rng = np.random.default_rng(3)
    v = 0.1 * rng.standard_normal((n, 3))
    m = rng.uniform(0.5, 1.5, n) / n
    system = inertia.System(dim=3)
    system.add_particles(x, v, mass=m)
    tree = system.add_force(inertia.MutualGravity(softening=0.05, method="tree", theta=0.6))
    system.add_force(inertia.Drag(D=D))
    system.finalize()
    assert tree.treated_explicitly
    with pytest.raises(NotImplementedError):
        tree.jacobian_blocks(x, v, 0.0)
    assert Assembler(system).nnzb == n  # the diagonal alone: drag's blocks, none from gravity
    stepper = inertia.make_integrator("backward_euler").bind(system)
    state = stepper.step(stepper.start(system.initial_state()), h)
    held = forces(tree, x + h * v)
    expected = (m[:, None] * v + h * held) / (m[:, None] + h * D)
    assert np.allclose(state.v, expected, rtol=1e-6, atol=1e-9 * np.abs(expected).max())
    assert np.allclose(state.x, x + h * state.v)


def test_advise_says_tree_gravity_is_treated_explicitly(tmp_path, capsys):
    from inertia.cli import main
    scene = tmp_path / "stars.toml"
    scene.write_text(TREE_SCENE)
    assert main(["advise", str(scene)]) == 0
    assert "mutual_gravity (tree): treated explicitly by the implicit and mixed methods" in capsys.readouterr().out


TREE_SCENE = """name = "stars"
dim = 3
[run]
integrator = "backward_euler"
dt = 0.01
duration = 0.02
fps = 50
[[cloud]]
name = "stars"
count = 200
ball = { center = [0.0, 0.0, 0.0], radius = 1.0 }
mass = 1.0
seed = 0
[[forces]]
type = "mutual_gravity"
softening = 0.05
method = "tree"
theta = 0.6
"""


def test_scene_keys_build_the_tree_and_bad_values_name_key_and_line(tmp_path):
    scene = tmp_path / "stars.toml"
    scene.write_text(TREE_SCENE)
    force = load_scene(scene).system.forces[0]
    assert force.uses_tree and force.theta == 0.6
    for bad, key in (('method = "trees"', "forces[0].method"), ("theta = 1.5", "forces[0].theta"),
                     ("theta = 0", "forces[0].theta")):
        good = 'method = "tree"' if "method" in bad else "theta = 0.6"
        line = TREE_SCENE.splitlines().index(good) + 1
        scene.write_text(TREE_SCENE.replace(good, bad))
        with pytest.raises(SceneError) as info:
            load_scene(scene)
        assert key in str(info.value) and f"{scene}:{line}:" in str(info.value)
    with pytest.raises(SceneError, match="method"):
        inertia.MutualGravity(method="fmm")
