"""Hostile and malformed input (issue 14, items 4 and 5): no code from a scene without consent, and every
malformed scene ends in a SceneError / exit 2 with a message, never a traceback."""
import sys

import numpy as np
import pytest

import inertia
from inertia.cli import main

PYTHON_SCENE = """dim = 2
[run]
dt = 0.01
duration = 0.05
fps = 20
[[particles]]
name = "p"
x = [[0.0, 0.0]]
[[forces]]
type = "python"
class = "trap:Lift"
"""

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
        assert exc.value.key == "forces[0].type" and exc.value.line == 10
    assert not marker.exists()


def test_a_python_force_loads_with_consent(trap, tmp_path, capsys):
    scene, marker = trap
    assert main(["check", str(scene), "--allow-python"]) == 0
    assert marker.exists()
    traj = inertia.run(str(scene), allow_python=True)
    assert traj.x[-1, 0, 1] > 0
    assert main(["run", str(scene), "--allow-python", "-q", "--no-movie", "--no-preview",
                 "-o", str(tmp_path / "out")]) == 0


BASE = """dim = 2
[run]
dt = 0.01
duration = 0.05
fps = 20
"""
PARTICLE = """[[particles]]
name = "p"
x = [[0.0, 0.0]]
"""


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
    assert f"scene.toml:7: not UTF-8 text: byte 0xf0 at position {at}" in err


@pytest.mark.parametrize("key, text", [
    ("grid[0].resolution", '[[grid]]\nname = "g"\norigin = [0, 0]\nsize = 1\nresolution = 1180591620717411303424\n'),
    ("grid[0].resolution[1]", '[[grid]]\nname = "g"\norigin = [0, 0]\nsize = 1\nresolution = [2, 1180591620717411303424]\n'),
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
    with pytest.raises(inertia.SceneError, match=r"2,250,000 particles need about 68.7 GiB \(32 KiB per particle with implicit"):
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
