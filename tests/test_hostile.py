"""Hostile and malformed input (issue 14, items 4 and 5): no code from a scene without consent, and every
malformed scene ends in a SceneError / exit 2 with a message, never a traceback."""
import sys

import numpy as np
import pytest

import inertia
from inertia.cli import main

BASE = "dim = 2\nrun = { dt = 0.01, duration = 0.05, fps = 20 }\n"
PARTICLE = """[[particles]]
name = "p"
x = [[0.0, 0.0]]
"""
PYTHON_SCENE = BASE + PARTICLE + '[[forces]]\ntype = "python"\nclass = "trap:Lift"\n'

TRAP = """import pathlib
pathlib.Path(__file__).with_name("imported.marker").write_text("ran")
import inertia
class Lift(inertia.Force):
    type_name = "lift"
    def add_forces(self, x, v, t, out):
        out[:, 1] += 1.0
"""


@pytest.fixture
def trap(tmp_path, monkeypatch):
    monkeypatch.delitem(sys.modules, "trap", raising=False)  # each test imports it afresh
    (tmp_path / "trap.py").write_text(TRAP)
    scene = tmp_path / "scene.toml"
    scene.write_text(PYTHON_SCENE)
    return scene, tmp_path / "imported.marker"


@pytest.mark.parametrize("command", [["check"], ["run", "--no-movie", "--no-preview", "-q"], ["advise"]])
def test_a_python_force_is_not_imported_without_consent(trap, tmp_path, capsys, command):
    scene, marker = trap
    argv = [command[0], str(scene), *command[1:]] + (["-o", str(tmp_path / "out")] if command[0] == "run" else [])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "forces[0].type" in err and "--allow-python" in err and "allow_python=True" in err
    assert "Traceback" not in err
    assert not marker.exists()
    assert not (tmp_path / "out").exists()


def test_a_python_force_is_not_imported_by_the_api_without_consent(trap):
    scene, marker = trap
    for call in (inertia.load_scene, inertia.run):
        with pytest.raises(inertia.SceneError, match="allow_python=True") as exc:
            call(str(scene))
        assert exc.value.key == "forces[0].type" and exc.value.line == 7
    assert not marker.exists()


def test_a_python_force_loads_with_consent(trap, tmp_path, capsys):
    scene, marker = trap
    assert main(["check", str(scene), "--allow-python"]) == 0
    assert marker.exists()
    traj = inertia.run(str(scene), allow_python=True)
    assert traj.x[-1, 0, 1] > 0
    assert main(["run", str(scene), "--allow-python", "-q", "--no-movie", "--no-preview",
                 "-o", str(tmp_path / "out")]) == 0


def check_and_run(tmp_path, capsys, text: str | bytes) -> str:
    """The stderr of `inertia check` and of `inertia run` on a scene file, both exit 2 with no traceback."""
    path = tmp_path / "scene.toml"
    (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
    errs = []
    for argv in (["check", str(path)], ["run", str(path), "-q", "--no-movie", "-o", str(tmp_path / "out")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("inertia: error: ") and "Traceback" not in err
        errs.append(err)
    assert errs[0] == errs[1]
    assert not (tmp_path / "out").exists()
    return errs[0]


def test_a_scene_file_that_is_not_utf8(tmp_path, capsys):
    raw = bytearray((BASE + PARTICLE).encode())
    at = raw.index(b'"p"') + 1
    raw[at] ^= 0x80
    err = check_and_run(tmp_path, capsys, bytes(raw))
    assert f"scene.toml:4: not UTF-8 text: byte 0xf0 at position {at}" in err


@pytest.mark.parametrize("key, text", [
    ("grid[0].resolution", '[[grid]]\nname = "g"\norigin = [0, 0]\nsize = 1\nresolution = 1180591620717411303424\n'),
    ("grid[0].resolution[1]",
     '[[grid]]\nname = "g"\norigin = [0, 0]\nsize = 1\nresolution = [2, 1180591620717411303424]\n'),
    ("particles[0].mass", PARTICLE + "mass = 1180591620717411303424\n"),
    ("particles[0].pinned[0]", PARTICLE + "pinned = [-1180591620717411303424]\n"),
    ("chain[0].count", '[[chain]]\nname = "c"\nstart = [0, 0]\nend = [1, 0]\ncount = 1180591620717411303424\n'),
])
def test_integers_beyond_64_bits(tmp_path, capsys, key, text):
    err = check_and_run(tmp_path, capsys, BASE + text)
    assert f"{key}: integer beyond 64 bits" in err


@pytest.mark.parametrize("text", [
    '[[grid]]\nname = "g"\norigin = [0, 0]\nsize = 1\nresolution = 100000\n',
    '[[chain]]\nname = "c"\nstart = [0, 0]\nend = [1, 0]\ncount = 10000000000000\n',
    '[[chain]]\nname = "c"\nstart = [0, 0]\nend = [1, 0]\ncount = 9223372036854775807\n',
    '[[cloud]]\nname = "c"\ncount = 1000000000\nbox = { min = [0, 0], max = [1, 1] }\n',
])
def test_a_scene_larger_than_the_machine_is_refused_before_memory_is_taken(tmp_path, capsys, text):
    err = check_and_run(tmp_path, capsys, BASE + text)
    assert "particles need about" in err and "of this machine's" in err


def test_the_memory_rule_uses_the_machines_memory(monkeypatch):
    """A 4000 x 4000 grid (16 million particles) fits a machine with a lot of memory, not one of 64 GiB."""
    from inertia import scene as scene_mod
    grid = {"dim": 3, "grid": [{"name": "g", "origin": [0, 0, 0], "size": 1, "resolution": 4000}]}
    monkeypatch.setattr(scene_mod, "physical_memory", lambda: 64 * 2**30)
    with pytest.raises(inertia.SceneError, match=r"16,000,000 particles need about 122 GiB") as exc:
        scene_mod.resolve(grid)
    assert exc.value.key == "grid[0].resolution"
    implicit = {**grid, "run": {"integrator": "backward_euler"},
                "grid": [{**grid["grid"][0], "resolution": 1500}]}
    with pytest.raises(inertia.SceneError, match=r"2,250,000 particles need about 68.7 GiB \(32 KiB per particle "
                                                 r"with implicit"):
        scene_mod.resolve(implicit, "s")
    monkeypatch.setattr(scene_mod, "physical_memory", lambda: 2**50)
    scene_mod.resolve(grid)  # validated only: nothing is built


@pytest.mark.parametrize("run, key", [("dt = 1e-12\nduration = 1000.0\n", "run.dt"),
                                      ("dt = 1e-300\nduration = 1e300\n", "run.dt"),
                                      ("dt = 0.1\nduration = 1e6\nfps = 1e6\n", "run.fps")])
def test_an_absurd_step_count(tmp_path, capsys, run, key):
    err = check_and_run(tmp_path, capsys, "dim = 2\n[run]\n" + run + PARTICLE)
    assert f"{key}: duration" in err and "steps, more than 1e+09" in err


@pytest.mark.parametrize("seed", ["1.5", "1.0", "true", '"1"'])
def test_a_seed_that_is_not_an_integer(tmp_path, capsys, seed):
    text = BASE + f'[[cloud]]\nname = "c"\ncount = 3\nseed = {seed}\nbox = {{ min = [0, 0], max = [1, 1] }}\n'
    assert "cloud[0].seed: must be of type integer" in check_and_run(tmp_path, capsys, text)
    data = {"dim": 2, "cloud": [{"name": "c", "count": 3, "seed": 2.0, "box": {"min": [0, 0], "max": [1, 1]}}]}
    with pytest.raises(inertia.SceneError, match="must be of type integer"):
        inertia.load_scene(data)


@pytest.mark.parametrize("name", ["<b>g</b>", "a/b", "/", ".", "..", "", "tab\there", "nul\x00"])
def test_names_that_would_break_a_file_format_are_rejected(tmp_path, capsys, name):
    text = BASE + PARTICLE.replace('"p"', f'"{name}"'.replace("\t", "\\t").replace("\x00", "\\u0000"))
    err = check_and_run(tmp_path, capsys, text)
    assert "particles[0].name: got" in err and "no '/' or control characters" in err
    with pytest.raises(inertia.SceneError, match="no '/'"):
        inertia.load_scene({"name": name, "dim": 2, "particles": [{"name": "p", "x": [[0, 0]]}]})


def test_unicode_and_odd_names_that_are_safe_are_kept(tmp_path):
    name = "tätig ☃ #1 (a\\b)"
    data = {"dim": 2, "run": {"duration": 0.02, "fps": 50},
            "particles": [{"name": name, "x": [[0, 0]]}], "forces": [{"type": "gravity", "group": name}]}
    inertia.run(data, tmp_path / "out")
    traj = inertia.read_trajectory(tmp_path / "out" / "trajectory.h5")
    assert list(traj.groups) == [name]
    for argv in (["view", str(tmp_path / "out" / "trajectory.h5"), "-o", str(tmp_path / "v.html")],
                 ["export", str(tmp_path / "out" / "trajectory.h5"), "--format", "csv", "-o", str(tmp_path / "x.csv")]):
        assert main(argv) == 0


def test_a_particle_at_a_point_gravity_centre(tmp_path, capsys):
    """The stability estimate falls back to the per-particle one (no LinAlgError); the run itself meets an
    infinite force and ends as a divergence (exit 3), and with softening it runs."""
    from inertia.stability import eigen_rates
    text = BASE + '[[particles]]\nname = "p"\nx = [[0.0, 0.0], [1.0, 0.0]]\n' \
        '[[forces]]\ntype = "point_gravity"\ncenter = [0.0, 0.0]\nGM = 1.0\n'
    path = tmp_path / "scene.toml"
    path.write_text(text)
    assert eigen_rates(inertia.load_scene(str(path)).system) == (0.0, 0.0)
    assert main(["advise", str(path)]) == 0
    for dt in ("0.01", "auto"):
        assert main(["run", str(path), "-q", "--no-movie", "--no-preview", "--dt", dt,
                     "-o", str(tmp_path / "out")]) == 3
    assert "Traceback" not in capsys.readouterr().err
    path.write_text(text + "softening = 0.1\n")
    assert main(["run", str(path), "-q", "--no-movie", "--no-preview", "-o", str(tmp_path / "out")]) == 0


@pytest.mark.parametrize("damping", [{}, {"damping": 0.5}, {"damping": 0.5, "damping_model": "simple"}])
@pytest.mark.parametrize("integrator", ["backward_euler", "implicit_compromise", "trapezoidal"])
def test_a_zero_length_spring_whose_extension_underflows(damping, integrator):
    """An anchor at omega h = 100 decays by about 1e-4 a step: after 100 steps |x| has gone below the
    smallest float64 (through the subnormals), and the law -K d never needed the direction d/|d|."""
    import warnings
    scene = {"dim": 2, "run": {"integrator": integrator, "dt": 0.01, "duration": 1.0, "fps": 10},
             "particles": [{"name": "p", "x": [[1.0, 0.5]]}],
             "forces": [{"type": "anchor", "particles": ["p"], "K": 1e8, "target": [0.0, 0.0], **damping}]}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        traj = inertia.run(scene)
    assert traj.summary["steps"] >= 100 and np.all(np.isfinite(traj.x)) and np.all(np.isfinite(traj.v))
    if integrator == "backward_euler":
        assert np.all(np.abs(traj.x[-1]) < 1e-150)


# ---- property-based: generated and mutated scenes end in success or a SceneError / exit 2, never another
# exception. Values come from small sets that reach every check (huge, empty, non-finite, wrong types, path
# and control characters) while keeping every case cheap: a count either is small or fails the memory rule.
import contextlib  # noqa: E402
import io  # noqa: E402
import os  # noqa: E402
import tempfile  # noqa: E402
import tomllib  # noqa: E402
from pathlib import Path  # noqa: E402

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from inertia.scene import builtin_scenes  # noqa: E402

# a fixed, bounded run in the suite; INERTIA_EXPLORE=N runs N random examples instead, to hunt for new cases
_EXPLORE = int(os.environ.get("INERTIA_EXPLORE", "0"))
PROPERTY = settings(max_examples=_EXPLORE or 150, deadline=None, derandomize=not _EXPLORE, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

TEMPLATES = [tomllib.loads(p.read_text()) for p in builtin_scenes().values()] + [
    {"dim": 2, "particles": [{"name": "a", "x": [[0, 0], [1, 0]], "v": [[0, 1], [0, 0]], "mass": [1, 2],
                              "pinned": [1]}],
     "chain": [{"name": "c", "start": [0, 1], "end": [1, 1], "count": 4, "pinned": [0]}],
     "forces": [{"type": "springs", "pairs": [["a", 0, "c", 3]], "K": 10, "damping_ratio": 0.5},
                {"type": "anchor", "particles": [["a", 0], "c"], "K": 5, "target": [0, 0]},
                {"type": "point_gravity", "center": [0, -1], "GM": 1, "softening": 0.1},
                {"type": "repulsion", "collider": 0, "K": 100}],
     "colliders": [{"type": "line", "point": [0, -2], "normal": [0, 1]},
                   {"type": "circle", "center": [3, 0], "radius": 0.5}]},
    {"dim": 3, "run": {"integrator": {"name": "newmark", "beta": 0.3}, "dt": "auto"},
     "cloud": [{"name": "s", "count": 5, "seed": 3, "box": {"min": [0, 0, 0], "max": [1, 1, 1]}}],
     "grid": [{"name": "g", "origin": [0, 2, 0], "size": [1, 1], "resolution": [3, 2], "pinned": [0, [2, 1]]}],
     "forces": [{"type": "aerodynamic", "normal_drag": 1, "group": "g", "wind": [[0, 1, 0, 0], [1, 2, 0, 0]]},
                {"type": "mutual_gravity", "G": 1e-3, "group": "s"}],
     "colliders": [{"type": "box", "center": [0, -1, 0], "half_extents": [1, 1, 1], "rotation": [0, 0.1, 0]},
                   {"type": "capsule", "a": [2, 0, 0], "b": [2, 1, 0], "radius": 0.2, "velocity": [0, 1, 0]}]},
]
NUMBERS = st.sampled_from([0, 1, 2, 3, -1, 7, 0.5, -0.0, 1e-300, 1e300, -2.5, 2**31, 2**63 - 1, 2**63, 2**70,
                           -2**70, float("nan"), float("inf"), float("-inf")])
TEXTS = st.one_of(st.sampled_from(["", "a", "cloth", "g", "s", "c", "a/b", "..", ".", "\x00", "tab\t", "é☃",
                                   "../../etc/passwd", "C:\\\\x", "newmark", "auto", "initial", "python",
                                   "mesh", "x" * 300]),
                  st.text(max_size=12))
LEAVES = st.one_of(NUMBERS, TEXTS, st.booleans(), st.none())
# huge arrays only of leaves or of one vector: nested ones would grow as 500^depth
VALUES = st.one_of(
    st.recursive(LEAVES, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                 st.dictionaries(TEXTS, inner, max_size=3)), max_leaves=12),
    st.builds(lambda z, k: [z] * k, st.one_of(LEAVES, st.lists(NUMBERS, min_size=2, max_size=3)),
              st.sampled_from([0, 1000])))


def _paths(obj, path=()):
    yield path
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, path + (k,))
    elif isinstance(obj, list):
        for k, v in enumerate(obj):
            yield from _paths(v, path + (k,))


@st.composite
def mutated_scenes(draw):
    import copy
    data = copy.deepcopy(draw(st.sampled_from(TEMPLATES)))
    for _ in range(draw(st.integers(1, 4))):
        paths = list(_paths(data))
        path = draw(st.sampled_from(paths))
        parent = data
        for part in path[:-1]:
            parent = parent[part]
        action = draw(st.sampled_from(["replace", "delete", "add", "number"]))
        if not path:
            if action == "add":
                data[draw(TEXTS)] = draw(VALUES)
            continue
        key = path[-1]
        if action == "delete":
            del parent[key]
        elif action == "add" and isinstance(parent[key], dict):
            parent[key][draw(TEXTS)] = draw(VALUES)
        elif action == "add" and isinstance(parent[key], list):
            parent[key].append(draw(VALUES))
        else:
            parent[key] = draw(NUMBERS if action == "number" else VALUES)
        data = copy.deepcopy(data)  # no shared lists: a later mutation changes one place, not 1000
    return data


def _loads_or_scene_error(source):
    try:
        inertia.load_scene(source)
    except inertia.SceneError as exc:
        assert str(exc) and "Traceback" not in str(exc)


@PROPERTY
@given(mutated_scenes())
def test_mutated_scene_dicts_load_or_raise_a_scene_error(data):
    _loads_or_scene_error(data)


def _check_exit(path: Path) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["check", str(path)])
    return code, err.getvalue()


def _to_toml(obj) -> str | None:
    """TOML text of a scene dict (None where TOML cannot say it: None values, mixed keys)."""
    import json

    def value(z):
        if z is None:
            raise TypeError
        if isinstance(z, bool):
            return "true" if z else "false"
        if isinstance(z, float):
            return {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(repr(z), repr(z))
        if isinstance(z, int):
            return str(z)
        if isinstance(z, str):
            return json.dumps(z)
        if isinstance(z, list):
            return "[" + ", ".join(value(e) for e in z) + "]"
        return "{" + ", ".join(f"{json.dumps(str(k))} = {value(e)}" for k, e in z.items()) + "}"

    try:
        return "\n".join(f"{json.dumps(str(k))} = {value(v)}" for k, v in obj.items()) + "\n"
    except (TypeError, AttributeError):
        return None


@PROPERTY
@given(mutated_scenes())
def test_mutated_scene_files_check_with_exit_0_or_2(data):
    text = _to_toml(data)
    if text is None:
        return
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scene.toml"
        path.write_text(text)
        code, err = _check_exit(path)
    assert code in (0, 2), err
    assert "Traceback" not in err and (code == 0 or err.startswith("inertia: error: "))


@PROPERTY
@given(st.sampled_from(sorted(builtin_scenes())), st.lists(st.tuples(st.floats(0, 1), st.integers(0, 255)),
                                                           min_size=1, max_size=4),
       st.sampled_from(["flip", "set", "truncate", "insert"]))
def test_byte_flipped_scene_files_check_with_exit_0_or_2(name, edits, how):
    raw = bytearray(builtin_scenes()[name].read_bytes())
    for where, byte in edits:
        at = min(int(where * len(raw)), len(raw) - 1)
        if how == "flip":
            raw[at] ^= 1 << (byte % 8)
        elif how == "set":
            raw[at] = byte
        elif how == "truncate":
            del raw[at:]
            break
        else:
            raw[at:at] = bytes([byte])
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scene.toml"
        path.write_bytes(bytes(raw))
        code, err = _check_exit(path)
    assert code in (0, 2), err
    assert "Traceback" not in err and (code == 0 or err.startswith("inertia: error: "))


# ---- corrupt, truncated or foreign files given to the commands


@pytest.fixture(scope="module")
def good_trajectory(tmp_path_factory):
    out = tmp_path_factory.mktemp("traj")
    inertia.run("cloth", out, duration=0.05, fps=40)
    return (out / "trajectory.h5").read_bytes()


def _foreign(path: Path, kind: str, good: bytes) -> None:
    import h5py
    if kind == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif kind == "flipped":
        raw = bytearray(good)
        for at in range(0, len(raw), 997):
            raw[at] ^= 0xFF
        path.write_bytes(bytes(raw))
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "text":
        path.write_text("not hdf5 at all\n")
    else:
        path.write_bytes(good)
        with h5py.File(path, "r+") as f:
            if kind == "foreign":
                for key in list(f):
                    del f[key]
                f["data"] = np.arange(3)
                del f.attrs["format"]
            elif kind == "no_x":
                del f["x"]
            elif kind == "x_shape":
                del f["x"]
                f["x"] = np.zeros((2, 3))
            elif kind == "t_group":
                del f["t"]
                f.create_group("t")
            elif kind == "bad_json":
                f.attrs["scene"] = "{not json"
            elif kind == "bad_springs":
                del f["topology/springs"]
                f["topology/springs"] = np.array([[0, 10**6]])
            elif kind == "text_mass":
                del f["particles/mass"]
                f["particles/mass"] = np.array([b"a"] * f["x"].shape[1])


CORRUPTIONS = ["truncated", "flipped", "empty", "text", "foreign", "no_x", "x_shape", "t_group", "bad_json",
               "bad_springs", "text_mass"]


@pytest.mark.parametrize("kind", CORRUPTIONS)
def test_a_corrupt_or_foreign_trajectory_is_exit_2_for_every_command(tmp_path, capsys, good_trajectory, kind):
    path = tmp_path / "trajectory.h5"
    _foreign(path, kind, good_trajectory)
    with pytest.raises(inertia.InertiaError, match="trajectory"):
        inertia.read_trajectory(path)
    for argv in (["view", str(path), "-o", str(tmp_path / "v.html")],
                 ["render", str(path), "-o", str(tmp_path / "m.gif")],
                 ["plot", str(path), "-o", str(tmp_path / "p.png")],
                 ["export", str(path), "--format", "csv", "-o", str(tmp_path / "x.csv")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"inertia: error: {path}") and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trajectory.h5"]


def test_a_corrupt_summary_beside_a_trajectory(tmp_path, capsys, good_trajectory):
    (tmp_path / "trajectory.h5").write_bytes(good_trajectory)
    (tmp_path / "summary.json").write_text("{truncated")
    assert main(["view", str(tmp_path / "trajectory.h5")]) == 2
    assert "summary.json: unreadable or corrupt summary" in capsys.readouterr().err


MESH_SCENE = """[run]
duration = 0.01
[[particles]]
name = "p"
x = [[0.0, 3.0, 0.0]]
[[colliders]]
type = "mesh"
path = "{path}"
"""


@pytest.mark.parametrize("name, content", [
    ("m.stl", b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0\n"),
    ("m.stl", b"\x00" * 80 + b"\xff\xff\xff\x7f"),  # binary STL claiming 2^31 triangles
    ("m.stl", b""),
    ("m.obj", b"v 0 0 0\nv 1 0 0\nf 1 2 9\n"),
    ("m.obj", b"v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"),
    ("m.obj", "v é ☃\n".encode("utf-8") + b"\xff\xfe"),
    ("m.ply", b"ply\nformat ascii 1.0\nelement vertex 99999999999\nend_header\n"),
])
def test_a_corrupt_or_foreign_mesh_file_is_exit_2(tmp_path, capsys, name, content):
    (tmp_path / name).write_bytes(content)
    scene = tmp_path / "scene.toml"
    scene.write_text(MESH_SCENE.format(path=name))
    assert main(["check", str(scene)]) == 2
    err = capsys.readouterr().err
    assert "colliders[0].path" in err and "Traceback" not in err


@settings(PROPERTY, max_examples=_EXPLORE or 40)
@given(mutated_scenes())
def test_mutated_scenes_run_or_raise_an_inertia_error(data):
    """A short run of what loads: it completes, or ends in a SceneError or a DivergenceError (exit 2 or 3)."""
    import warnings
    run = data.get("run") if isinstance(data.get("run"), dict) else {}
    dt = run.get("dt", 1e-3)
    fast = {"duration": 0.01, "fps": 100.0, "dt": dt if isinstance(dt, float) and dt >= 1e-4 else None}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            inertia.simulate(inertia.load_scene(data, fast), preview=False, progress=False)
        except inertia.InertiaError as exc:
            assert str(exc)


def test_a_run_setting_that_is_not_a_table_with_command_line_overrides(tmp_path, capsys):
    path = tmp_path / "scene.toml"
    path.write_text("dim = 2\nrun = 0\n" + PARTICLE)
    assert main(["run", str(path), "--dt", "0.01", "-q", "--no-movie", "-o", str(tmp_path / "out")]) == 2
    assert "run: must be of type object" in capsys.readouterr().err
