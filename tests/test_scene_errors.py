"""Scene errors point at the line of their key and come all at once; damping_ratio; group names in the Python
constructors (issue 19)."""
import math

import numpy as np
import pytest

import inertia
from inertia.cli import main

HEAD = """dim = 3
[run]
dt = 0.001
duration = 0.01
[[particles]]
name = "ball"
x = [[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]
"""


def error_of(tmp_path, text) -> inertia.SceneError:
    path = tmp_path / "scene.toml"
    path.write_text(text)
    with pytest.raises(inertia.SceneError) as exc:
        inertia.load_scene(str(path))
    assert exc.value.file == str(path)
    return exc.value


def line_of(text: str, needle: str) -> int:
    """The 1-based line of the only line of ``text`` containing ``needle``."""
    hits = [k + 1 for k, row in enumerate(text.splitlines()) if needle in row]
    assert len(hits) == 1, needle
    return hits[0]


# ---- line numbers -------------------------------------------------------------------------------------------
LINES = [
    ("bad group in an anchor's particles", HEAD + """[[forces]]
type = "gravity"
[[forces]]
type = "anchor"
K = 1.0
target = [0.0, 0.0, 0.0]
particles = [["ball", 0], "rope"]
""", "forces[1].particles[1]", 'particles = [["ball", 0]'),
    ("bad group in a multi-line array", HEAD + """[[forces]]
type = "anchor"
K = 1.0
target = [0.0, 0.0, 0.0]
particles = [
    ["ball", 0],
    ["ball", 9],   # out of range
]
""", "forces[0].particles[1]", '["ball", 9]'),
    ("bad group in a spring", HEAD + """[[forces]]
type = "springs"
K = 1.0
pairs = [
  ["ball", 0, "ball", 1],
  ["ball", 0, "rope", 1],
]
""", "forces[0].pairs[1]", '"rope", 1]'),
    ("misspelt array of tables", HEAD + """[[collider]]
type = "sphere"
""", "collider", "[[collider]]"),
    ("unknown top-level key", HEAD.replace("[run]", 'colour = "red"\n[run]'), "colour", "colour"),
    ("unknown key in an inline table", HEAD + """[[grid]]
name = "cloth"
origin = [0.0, 2.0, 0.0]
size = 1.0
resolution = 3
stiffness = { structural = 10.0, shaer = 5.0 }
""", "grid[0].stiffness.shaer", "shaer"),
    ("unknown key in a sub-table of an array of tables", HEAD + """[[grid]]
name = "cloth"
origin = [0.0, 2.0, 0.0]
size = 1.0
resolution = 3
[grid.stiffness]
structural = 10.0
shaer = 5.0
""", "grid[0].stiffness.shaer", "shaer"),
    ("dotted key", HEAD + """[[grid]]
name = "cloth"
origin = [0.0, 2.0, 0.0]
size = 1.0
resolution = 3
stiffness.shaer = 5.0
""", "grid[0].stiffness.shaer", "shaer"),
    ("non-finite element of a multi-line array", HEAD.replace(
        "x = [[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]", "x = [\n  [0.0, 1.0, 0.0],\n  [1.0, nan, 0.0],\n]"),
     "particles[0].x[1][1]", "nan"),
    ("missing key: its table", HEAD + """# a comment
[[forces]]   # springs need K
type = "springs"
pairs = [["ball", 0, "ball", 1]]
""", "forces[0].K", "[[forces]]"),
    ("quoted keys and strings with brackets", HEAD.replace('name = "ball"', 'name = "ball [1] # not a comment"')
     + """[[forces]]
"type" = 'anchor'
K = 1.0
target = [0.0, 0.0, 0.0]
particles = [ "ball [1] # not a comment", "b" ]
""", "forces[0].particles[1]", '"b" ]'),
    ("an anchor's window that ends before it starts", HEAD + """[[forces]]
type = "anchor"
particles = ["ball"]
K = 1.0
keyframes = [[0.0, 0.0, 0.0, 0.0]]
between = [0.5, 0.2]
""", "forces[0].between", "between"),
    ("interpolation of an anchor's fixed target", HEAD + """[[forces]]
type = "anchor"
particles = ["ball"]
K = 1.0
target = [0.0, 0.0, 0.0]
interpolation = "step"
""", "forces[0].interpolation", "interpolation"),
]


@pytest.mark.parametrize("label,text,key,needle", LINES, ids=[c[0] for c in LINES])
def test_an_error_points_at_the_line_of_its_key(label, text, key, needle, tmp_path):
    err = error_of(tmp_path, text)
    assert err.key == key
    assert err.line == line_of(text, needle)
    assert str(err).startswith(f"{tmp_path / 'scene.toml'}:{err.line}: {key}: ")


# ---- several mistakes at once -------------------------------------------------------------------------------
SEVERAL = """dim = 3
[[forces]]
type = "springs"
pairs = [["ball", 0, "ball", 1]]
K = "stiff"
[run]
dt = -0.001
[[particles]]
name = "ball"
x = [[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]
colour = "red"
[[colider]]
type = "plane"
"""


def test_every_schema_mistake_is_reported_at_once_sorted_by_line(tmp_path, capsys):
    err = error_of(tmp_path, SEVERAL)
    path = tmp_path / "scene.toml"
    expect = [(5, "forces[0].K", 'got "stiff"; expected a number >= 0 or an array'),
              (7, "run.dt", 'got -0.001; expected a number > 0 or "auto"'),
              (11, "particles[0].colour", "unknown key; known keys here: mass, name, pinned, v, x"),
              (12, "colider", "unknown key; known keys here: chain, cloud, colliders, description, dim, forces, "
                              "grid, name, particles, run")]
    assert [(e.line, e.key, e.message) for e in err.errors] == expect
    assert (err.key, err.line) == ("forces[0].K", 5)
    assert str(err) == "4 mistakes in the scene:\n" + "\n".join(
        f"  {path}:{line}: {key}: {message}" for line, key, message in expect)
    assert main(["check", str(path)]) == 2
    out = capsys.readouterr().err
    assert out == f"inertia: error: {err}\n" and "Traceback" not in out


def test_several_mistakes_in_a_dict_come_in_the_order_of_its_keys():
    scene = {"particles": [{"name": "a", "x": [[0.0, 0.0, 0.0]], "mass": -1.0, "foo": 1}],
             "run": {"dt": float("nan")}}
    with pytest.raises(inertia.SceneError) as exc:
        inertia.load_scene(scene)
    assert [e.key for e in exc.value.errors] == ["particles[0].mass", "particles[0].foo", "run.dt"]
    assert exc.value.key == "particles[0].mass" and exc.value.file is None


def test_one_mistake_is_one_plain_error(tmp_path):
    err = error_of(tmp_path, HEAD.replace("dt = 0.001", "dt = 0.0"))
    assert err.errors == ()
    assert str(err) == f"{tmp_path / 'scene.toml'}:3: run.dt: got 0.0; expected a number > 0 or \"auto\""


CONSTRUCTION = HEAD.replace("[run]", '[run]\nintegrator = "eulr"') + """pinned = [1]
[[grid]]
name = "cloth"
origin = [0.0, 2.0, 0.0]
size = 1.0
resolution = 3
pinned = [[5, 5]]
[[forces]]
type = "anchor"
K = 1.0
target = [0.0, 0.0, 0.0]
particles = [["rope", 0]]
[[forces]]
type = "springs"
K = 1.0
pairs = [["cloth", 0, "cloth", 99]]
[[forces]]
type = "springs"
K = 1.0
pairs = [["ball", 0, "ball", 7]]
[[forces]]
type = "python"
class = "mine:Force"
[[colliders]]
type = "mesh"
path = "nothere.obj"
"""


def test_every_construction_mistake_is_reported_at_once_and_one_that_follows_from_another_is_not(tmp_path,
                                                                                                 capsys):
    """Mistakes the schema cannot see, in separate tables (an unknown integrator, a pin outside the grid, a
    group that does not exist, an index out of range, a python force without consent, a missing mesh) come
    together, each at its line; the springs on the grid that failed are not reported again."""
    err = error_of(tmp_path, CONSTRUCTION)
    path = tmp_path / "scene.toml"
    got = [(e.line, e.key) for e in err.errors]
    assert got == [(line_of(CONSTRUCTION, "eulr"), "run.integrator"),
                   (line_of(CONSTRUCTION, "[[5, 5]]"), "grid[0].pinned"),
                   (line_of(CONSTRUCTION, '"rope"'), "forces[0].particles[0]"),
                   (line_of(CONSTRUCTION, '"ball", 7'), "forces[2].pairs[0]"),
                   (line_of(CONSTRUCTION, '"python"'), "forces[3].type"),
                   (line_of(CONSTRUCTION, "nothere"), "colliders[0].path")]
    assert "unknown integrator 'eulr'" in err.errors[0].message
    assert "no particle group named 'rope'" in err.errors[2].message
    assert "--allow-python" in err.errors[4].message and "mesh file not found" in err.errors[5].message
    assert str(err).splitlines()[0] == "6 mistakes in the scene:"
    assert all(row.startswith(f"  {path}:{line}: {key}: ") for row, (line, key) in
               zip(str(err).splitlines()[1:], got))
    assert main(["check", str(path)]) == 2
    out = capsys.readouterr().err
    assert out == f"inertia: error: {err}\n" and "Traceback" not in out


def test_a_report_of_many_mistakes_lists_the_first_twenty_and_counts_the_rest(tmp_path):
    text = HEAD + "".join(f"extra{k:02d} = 1\n" for k in range(25))
    err = error_of(tmp_path, text)
    assert len(err.errors) == 25
    rows = str(err).splitlines()
    assert rows[0] == "25 mistakes in the scene:" and rows[-1] == "  ... and 5 more" and len(rows) == 22
    assert rows[1].startswith(f"  {tmp_path / 'scene.toml'}:{line_of(text, 'extra00')}: particles[0].extra00: ")


def test_the_forces_of_a_python_system_report_their_mistakes_together():
    s = inertia.System(3)
    s.add_particles([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], name="a")
    s.add_force(inertia.Anchor("rope", K=1.0, target=[0.0, 0.0, 0.0]), key="forces[0]")
    s.add_force(inertia.Springs([["a", 0, "a", 5]], K=1.0), key="forces[1]")
    with pytest.raises(inertia.SceneError) as exc:
        s.finalize()
    assert [e.key.split(".")[0] for e in exc.value.errors] == ["forces[0]", "forces[1]"]


# ---- damping_ratio ------------------------------------------------------------------------------------------
M, K, L, Y0 = 0.3, 50.0, 0.5, 0.1  # two equal masses on one spring, stretched by Y0


def two_masses(model: str, ratio: float) -> dict:
    return {"dim": 3, "particles": [{"name": "p", "x": [[0.0, 0.0, 0.0], [L + Y0, 0.0, 0.0]], "mass": M}],
            "forces": [{"type": "springs", "pairs": [["p", 0, "p", 1]], "K": K, "rest_length": L,
                        "damping_ratio": ratio, "damping_model": model}]}


def stretch(system, t_end=0.4, dt=1e-4):
    """Times and the stretch y = gap - L of the two-mass spring, by RK4."""
    integ = inertia.make_integrator("rk4").bind(system)
    state = integ.start(system.initial_state())
    ts, ys = [0.0], [Y0]
    for k in range(int(round(t_end / dt))):
        state = integ.step(state, dt)
        ts.append((k + 1) * dt)
        ys.append(state.x[1, 0] - state.x[0, 0] - L)
    return np.array(ts), np.array(ys)


@pytest.mark.parametrize("model", ["along", "simple"])
def test_damping_ratio_one_is_the_critically_damped_oscillator(model):
    """mu y'' = -k y - c y' with c = 2 sqrt(k mu): y = y0 (1 + w t) exp(-w t), no overshoot."""
    scene = inertia.load_scene(two_masses(model, 1.0))
    spring = scene.system.forces[0]
    assert spring.D[0] == inertia.critical_damping(K, L, M, M, damping_model=model)
    mu, k = M / 2, K / L
    c = spring.D[0] / L if model == "along" else spring.D[0]
    assert c == pytest.approx(2 * math.sqrt(k * mu), rel=1e-14)
    t, y = stretch(scene.system)
    w = math.sqrt(k / mu)
    np.testing.assert_allclose(y, Y0 * (1 + w * t) * np.exp(-w * t), atol=1e-9)
    assert y.min() > 0


@pytest.mark.parametrize("model", ["along", "simple"])
def test_damping_ratio_a_tenth_overshoots_as_the_underdamped_oscillator(model):
    zeta = 0.1
    scene = inertia.load_scene(two_masses(model, zeta))
    assert scene.system.forces[0].D[0] == zeta * inertia.critical_damping(K, L, M, M, damping_model=model)
    t, y = stretch(scene.system)
    mu, k = M / 2, K / L
    w = math.sqrt(k / mu)
    wd = w * math.sqrt(1 - zeta ** 2)
    exact = Y0 * np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    np.testing.assert_allclose(y, exact, atol=1e-9)
    assert y.min() == pytest.approx(-Y0 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)), rel=1e-3)


def test_damping_ratio_in_every_table_converts_per_spring():
    scene = inertia.load_scene({
        "dim": 3,
        "particles": [{"name": "p", "x": [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]], "mass": [0.5, 2.0]}],
        "grid": [{"name": "cloth", "origin": [0.0, 2.0, 0.0], "size": [1.0, 2.0], "resolution": [3, 4],
                  "mass": 1.2, "stiffness": {"structural": 100.0, "bending": 10.0}, "damping_ratio": 0.5,
                  "pinned": [[0, 0]]}],
        "chain": [{"name": "rope", "start": [0.0, 5.0, 0.0], "end": [1.0, 5.0, 0.0], "count": 4, "mass": 0.4,
                   "stiffness": 30.0, "damping_ratio": 1.0, "damping_model": "simple"}],
        "forces": [{"type": "anchor", "particles": ["p", ["rope", 3]], "K": [3.0, 4.0, 5.0],
                    "target": [0.0, 0.0, 0.0], "rest_length": [0.0, 0.5, 0.0], "damping_ratio": [1.0, 0.2, 2.0]}],
    })
    system = scene.system
    mass = np.where(system.pinned, np.inf, system.mass)
    ratios = {"grid[0]": 0.5, "chain[0]": 1.0, "forces[0]": np.array([1.0, 0.2, 2.0])}
    for index, f in enumerate(system.forces):
        ratio = np.broadcast_to(ratios[system.provenance[index]], f.count)
        if isinstance(f, inertia.Anchor):  # the particle's mass alone: the target does not move
            m1, m2 = mass[f.particles], np.full(f.count, np.inf)
        else:
            a, b = mass[f.pairs[:, 0]], mass[f.pairs[:, 1]]
            m1, m2 = np.minimum(a, b), np.maximum(a, b)
        expect = [r * inertia.critical_damping(k, l, p, q, damping_model=f.damping_model) if np.isfinite(p)
                  else 0.0 for r, k, l, p, q in zip(ratio, f.K, f.L, m1, m2)]
        np.testing.assert_array_equal(f.D, expect)
    # the springs at the grid's pinned corner take the free end's mass alone
    grid = system.forces[0]
    at_pin = system.pinned[grid.pairs].any(axis=1)
    assert at_pin.sum() == 4 and np.all(grid.D[at_pin] > 0)
    assert system.forces[2].D[0] == inertia.critical_damping(3.0, 0.0, 0.5)


@pytest.mark.parametrize("table", ["grid", "chain", "springs", "anchor"])
def test_damping_and_damping_ratio_together_is_an_error(table, tmp_path):
    body = {"grid": '[[grid]]\nname = "c"\norigin = [0.0, 2.0, 0.0]\nsize = 1.0\nresolution = 3\n'
                    'stiffness = { structural = 10.0 }\n',
            "chain": '[[chain]]\nname = "c"\nstart = [0.0, 2.0, 0.0]\nend = [1.0, 2.0, 0.0]\ncount = 3\n',
            "springs": '[[forces]]\ntype = "springs"\npairs = [["ball", 0, "ball", 1]]\nK = 1.0\n',
            "anchor": '[[forces]]\ntype = "anchor"\nparticles = ["ball"]\nK = 1.0\ntarget = [0.0, 0.0, 0.0]\n'}
    text = HEAD + body[table] + "damping = 0.1\ndamping_ratio = 0.5\n"
    err = error_of(tmp_path, text)
    prefix = {"grid": "grid[0]", "chain": "chain[0]"}.get(table, "forces[0]")
    assert err.key == f"{prefix}.damping_ratio" and err.message == "give damping or damping_ratio, not both"
    assert err.line == line_of(text, "damping_ratio")


def test_critical_damping_takes_arrays_and_both_models():
    Ks, Ls = np.array([50.0, 8.0]), np.array([0.5, 0.0])
    along = inertia.critical_damping(Ks, Ls, 0.3, np.array([0.3, np.inf]))
    assert along.tolist() == [inertia.critical_damping(50.0, 0.5, 0.3, 0.3), inertia.critical_damping(8.0, 0.0, 0.3)]
    simple = inertia.critical_damping(Ks, Ls, 0.3, np.array([0.3, np.inf]), damping_model="simple")
    np.testing.assert_allclose(simple, along / np.array([0.5, 1.0]), rtol=1e-15)
    with pytest.raises(inertia.SceneError):
        inertia.critical_damping(0.0, 1.0, 1.0)


# ---- group names in the Python constructors -----------------------------------------------------------------
def groups_system():
    s = inertia.System(3)
    s.add_particles([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], name="p")
    s.add_particles([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [2.0, 1.0, 0.0]], name="q", mass=2.0)
    return s


def test_anchor_and_springs_take_group_names_like_scenes():
    s = groups_system()
    whole = s.add_force(inertia.Anchor("q", K=[1.0, 2.0, 3.0], target=[0.0, 0.0, 0.0]))
    refs = s.add_force(inertia.Anchor(["p", ("q", 2)], K=1.0, target=[0.0, 0.0, 0.0], damping_ratio=1.0))
    springs = s.add_force(inertia.Springs([["p", 1, "q", 0], ("q", 1, "q", 2)], K=4.0))
    s.finalize()
    assert whole.particles.tolist() == [2, 3, 4] and whole.K.tolist() == [1.0, 2.0, 3.0]
    assert refs.particles.tolist() == [0, 1, 4]
    assert refs.D.tolist() == [inertia.critical_damping(1.0, 0.0, m) for m in (1.0, 1.0, 2.0)]
    assert springs.pairs.tolist() == [[1, 2], [3, 4]]
    # the same forces by index give the same accelerations
    t = groups_system()
    t.add_force(inertia.Anchor([2, 3, 4], K=[1.0, 2.0, 3.0], target=[0.0, 0.0, 0.0]))
    t.add_force(inertia.Anchor([0, 1, 4], K=1.0, target=[0.0, 0.0, 0.0], damping=refs.D))
    t.add_force(inertia.Springs([[1, 2], [3, 4]], K=4.0))
    t.finalize()
    v = np.ones_like(s.x0)
    np.testing.assert_array_equal(s.acceleration(s.x0 * 1.1, v, 0.0), t.acceleration(t.x0 * 1.1, v, 0.0))


@pytest.mark.parametrize("make,key,words", [
    (lambda: inertia.Anchor("nope", K=1.0, target=[0.0, 0.0, 0.0]), "particles[0]", ["'nope'", "['p', 'q']"]),
    (lambda: inertia.Anchor(["p", ["q", 7]], K=1.0, target=[0.0, 0.0, 0.0]), "particles[1]", ["index 7"]),
    (lambda: inertia.Anchor("q", K=[1.0, 2.0], target=[0.0, 0.0, 0.0]), "K", ["one per spring (3)"]),
    (lambda: inertia.Springs([["p", 0, "r", 1]], K=1.0), "pairs[0]", ["'r'", "['p', 'q']"]),
    (lambda: inertia.Springs([["p", 0, "p", 0]], K=1.0), "pairs", ["itself"]),
])
def test_a_bad_group_name_in_python_is_a_scene_error_naming_the_argument(make, key, words):
    s = groups_system()
    s.add_force(make())
    with pytest.raises(inertia.SceneError) as exc:
        s.finalize()
    assert exc.value.key == key and all(w in exc.value.message for w in words)


@pytest.mark.parametrize("make,key", [
    (lambda: inertia.Anchor(["p", 0], K=1.0, target=[0.0, 0.0, 0.0]), "particles"),
    (lambda: inertia.Anchor([("p",)], K=1.0, target=[0.0, 0.0, 0.0]), "particles[0]"),
    (lambda: inertia.Springs([["p", 0, "q"]], K=1.0), "pairs[0]"),
    (lambda: inertia.Springs([[0, 1]], K=1.0, damping=0.2, damping_ratio=1.0), "damping_ratio"),
])
def test_malformed_references_fail_at_construction(make, key):
    with pytest.raises(inertia.SceneError) as exc:
        make()
    assert exc.value.key == key


def test_a_collider_refuses_a_stepping_path():
    # a collider's motion and surface velocity are linear between its keys
    from inertia.colliders import Sphere
    path = inertia.Keyframes([0.0, 1.0], [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], interpolation="step")
    with pytest.raises(inertia.SceneError, match="linearly") as exc:
        Sphere([0.0, 0.0, 0.0], 0.5, keyframes=path)
    assert exc.value.key == "keyframes"
