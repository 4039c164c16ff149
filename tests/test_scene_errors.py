"""Scene errors point at the line of their key and come all at once (issue 19)."""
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
