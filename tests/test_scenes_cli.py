"""Scene files, the CLI end to end, the trajectory store, frames and divergence."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

import inertia
from inertia.cli import main
from inertia.scene import builtin_scenes
from inertia.simulation import frame_count

BUILTINS = sorted(builtin_scenes())


def _cli(*args):
    return main([str(a) for a in args])


@pytest.mark.parametrize("name", BUILTINS)
def test_every_builtin_scene_runs_and_reads_back(name, tmp_path):
    rc = _cli("run", name, "-o", tmp_path, "--duration", 0.2, "-q")
    assert rc == 0
    traj = inertia.read_trajectory(tmp_path / "trajectory.h5")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert (tmp_path / "preview.png").stat().st_size > 10_000
    assert traj.frames == summary["frames"] == frame_count(0.2, traj.settings["fps"])
    assert summary["diverged"] is False and summary["steps"] > 0
    # the built-in scenes are explicit or mixed: no Newton; a mixed method does one linear solve per step
    family = inertia.make_integrator(traj.settings["integrator"]).family
    assert summary["newton_iterations"] == 0
    assert summary["linear_solves"] == (summary["steps"] if family == "mixed" else 0)
    assert np.all(np.isfinite(traj.x)) and traj.x.shape[1:] == (summary["particles"], traj.scene["dim"])
    # the resolved scene is embedded and can be run again to the same result
    again = inertia.run(traj.scene, duration=0.2)
    np.testing.assert_array_equal(again.x, traj.x)


def test_frames_at_exact_multiples_of_one_over_fps():
    scene = {"dim": 2, "run": {"dt": 0.003, "duration": 0.5, "fps": 24},
             "particles": [{"name": "p", "x": [[0.0, 0.0]], "v": [[1.0, 2.0]]}],
             "forces": [{"type": "gravity"}]}
    traj = inertia.run(scene)
    k = np.arange(traj.frames)
    assert traj.frames == 13
    np.testing.assert_array_equal(traj.t, k / 24.0)
    # staggered symplectic Euler is exact on the parabola, also through the shortened steps
    exact = np.array([0.0, 0.0]) + np.outer(traj.t, [1.0, 2.0]) + 0.5 * np.outer(traj.t ** 2, [0.0, -9.81])
    np.testing.assert_allclose(traj.x[:, 0], exact, atol=1e-12)


def test_default_scene_is_the_cloth(tmp_path):
    assert _cli("run", "-o", tmp_path, "--duration", 0.1, "-q", "--no-preview") == 0
    traj = inertia.read_trajectory(tmp_path / "trajectory.h5")
    assert traj.scene["name"] == "cloth" and len(traj.springs) > 1000
    assert not (tmp_path / "preview.png").exists()


def test_console_script_runs(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "inertia", "run", "rope", "-o", str(tmp_path),
                           "--duration", "0.05", "-q"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    proc = subprocess.run([sys.executable, "-m", "inertia", "integrators"], capture_output=True, text=True)
    assert proc.returncode == 0 and "staggered_symplectic_euler" in proc.stdout and "2.83" in proc.stdout


def test_scenes_and_schema_commands(capsys):
    assert _cli("scenes") == 0
    out = capsys.readouterr().out
    assert all(name in out for name in BUILTINS) and "(default)" in out
    assert _cli("schema") == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["title"] == "inertia scene"


def test_docs_schema_is_current():
    from pathlib import Path

    from inertia.schema import SCENE_SCHEMA
    path = Path(__file__).resolve().parents[1] / "docs" / "scene.schema.json"
    assert json.loads(path.read_text()) == SCENE_SCHEMA, "regenerate: inertia schema > docs/scene.schema.json"


BASE = """
dim = 3
[run]
dt = 0.001
duration = 0.01
fps = 100
[[particles]]
name = "ball"
x = [[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]
mass = 1.0
[[forces]]
type = "gravity"
[[forces]]
type = "springs"
pairs = [["ball", 0, "ball", 1]]
K = 10.0
"""

BAD = [
    ("unknown key", BASE.replace('type = "gravity"', 'type = "gravity"\ncolour = "red"'), "forces[0].colour", 13),
    ("wrong type", BASE.replace("K = 10.0", 'K = "stiff"'), "forces[1].K", 16),
    ("negative mass", BASE.replace("mass = 1.0", "mass = -1.0"), "particles[0].mass", 10),
    ("zero mass", BASE.replace("mass = 1.0", "mass = [1.0, 0.0]"), "particles[0].mass", 10),
    ("nan", BASE.replace("K = 10.0", "K = nan"), "forces[1].K", 16),
    ("inf position", BASE.replace("[1.0, 1.0, 0.0]]", "[inf, 1.0, 0.0]]"), "particles[0].x[1][0]", None),
    ("unknown integrator", BASE.replace("dt = 0.001", 'integrator = "leapfrogg"\ndt = 0.001'),
     "run.integrator", None),
    ("missing group", BASE.replace('["ball", 0, "ball", 1]', '["ball", 0, "rope", 1]'), "forces[1].pairs[0]", None),
    ("index out of range", BASE.replace('["ball", 0, "ball", 1]', '["ball", 0, "ball", 7]'),
     "forces[1].pairs[0]", None),
    ("negative dt", BASE.replace("dt = 0.001", "dt = -0.001"), "run.dt", 4),
    ("wrong vector length", BASE.replace('type = "gravity"', 'type = "gravity"\ng = [0.0, -9.81]'),
     "forces[0].g", None),
    ("unknown force type", BASE.replace('type = "gravity"', 'type = "antigravity"'), "forces[0].type", None),
    ("missing required", BASE.replace("K = 10.0", ""), "forces[1].K", None),
]


@pytest.mark.parametrize("label,text,key,line", BAD, ids=[b[0] for b in BAD])
def test_bad_scene_exit_2_names_key_and_destroys_nothing(label, text, key, line, tmp_path, capsys):
    scene = tmp_path / "scene.toml"
    scene.write_text(text)
    out = tmp_path / "out"
    out.mkdir()
    keep = out / "trajectory.h5"
    keep.write_bytes(b"earlier result")
    rc = _cli("run", scene, "-o", out, "-q")
    err = capsys.readouterr().err
    assert rc == 2
    assert key in err and str(scene) in err and "Traceback" not in err
    if line is not None:
        assert f"{scene}:{line}" in err
    assert keep.read_bytes() == b"earlier result" and sorted(p.name for p in out.iterdir()) == ["trajectory.h5"]
    if label == "wrong type":
        assert "expected a number >= 0 or an array" in err
    if label == "unknown integrator":
        assert "symplectic_euler" in err


def test_toml_syntax_error_names_the_line(tmp_path, capsys):
    scene = tmp_path / "broken.toml"
    scene.write_text("dim = 3\n[run]\ndt = = 0.1\n")
    assert _cli("run", scene, "-q") == 2
    err = capsys.readouterr().err
    assert f"{scene}:3" in err and "TOML" in err


def test_missing_scene_file_is_bad_input(capsys):
    assert _cli("run", "no/such/scene.toml") == 2
    assert "built-in scenes" in capsys.readouterr().err


def test_unknown_cli_option_is_bad_input():
    with pytest.raises(SystemExit) as exc:
        _cli("run", "--dtt", "1")
    assert exc.value.code == 2


def test_divergence_exit_3_names_step_integrator_and_limit(tmp_path, capsys):
    scene = tmp_path / "stiff.toml"
    scene.write_text("""
dim = 2
[run]
integrator = "symplectic_euler"
dt = 0.01
duration = 2.0
fps = 10
[[chain]]
name = "rope"
start = [0.0, 0.0]
end = [1.0, 0.0]
count = 10
mass = 0.1
stiffness = 1000.0
pinned = [0]
[[forces]]
type = "gravity"
""")
    rc = _cli("run", scene, "-o", tmp_path / "o", "-q")
    err = capsys.readouterr().err
    assert rc == 3
    assert "diverged at step" in err and "symplectic_euler" in err and "The stiffest spring has omega = sqrt(k/m)" in err
    # omega = sqrt(sum k / m): an inner particle has two springs of k = K/L = 1000 * 9, m = 0.01
    omega = math.sqrt(2 * 9000 / 0.01)
    assert f"{omega:.4g}" in err and f"dt <= {2 / omega:.3g}" in err
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["diverged"] is True and summary["steps"] > 0
    with pytest.raises(inertia.DivergenceError) as exc:
        inertia.run(scene)
    assert exc.value.integrator == "symplectic_euler" and exc.value.step > 0


def test_api_accepts_dict_and_path_and_overrides(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(BASE)
    a = inertia.run(scene)
    import tomllib
    b = inertia.run(tomllib.loads(BASE))
    np.testing.assert_array_equal(a.x, b.x)
    c = inertia.run(scene, integrator="rk4", duration=0.02, fps=50)
    assert c.settings["integrator"] == "rk4" and c.frames == 2


def test_trajectory_streams_and_corrupt_file_is_reported(tmp_path):
    bad = tmp_path / "trajectory.h5"
    bad.write_bytes(b"not hdf5")
    with pytest.raises(inertia.InertiaError, match="corrupt|unreadable"):
        inertia.read_trajectory(bad)
    with pytest.raises(inertia.InertiaError, match="no such"):
        inertia.read_trajectory(tmp_path / "missing.h5")


def test_python_force_from_scene(tmp_path):
    (tmp_path / "myforces.py").write_text(
        "import inertia\n"
        "class Lift(inertia.Force):\n"
        "    type_name = 'lift'\n"
        "    def __init__(self, a=1.0):\n"
        "        self.a = a\n"
        "    def add_forces(self, x, v, t, out):\n"
        "        out[:, 1] += self.a * self.system.mass\n")
    scene = tmp_path / "s.toml"
    scene.write_text("""
dim = 2
[run]
dt = 0.01
duration = 1.0
fps = 10
[[particles]]
name = "p"
x = [[0.0, 0.0]]
mass = 2.0
[[forces]]
type = "python"
class = "myforces:Lift"
params = { a = 3.0 }
""")
    traj = inertia.run(scene, allow_python=True)
    assert traj.x[-1, 0, 1] == pytest.approx(1.5, rel=1e-12)


def test_grid_chain_cloud_generators_from_scene():
    scene = {"dim": 3, "run": {"duration": 0.01, "fps": 100, "dt": 0.001},
             "grid": [{"name": "c", "origin": [0, 1, 0], "size": [1, 2], "resolution": [3, 4], "mass": 1.2,
                       "pinned": [[0, 0], [2, 3]], "stiffness": {"structural": 10}}],
             "chain": [{"name": "r", "start": [0, 0, 0], "end": [0, 1, 0], "count": 5, "pinned": [0]}],
             "cloud": [{"name": "s", "count": 50, "ball": {"center": [5, 5, 5], "radius": 0.5}, "seed": 1}]}
    sc = inertia.load_scene(scene)
    s = sc.system
    assert s.n == 12 + 5 + 50
    assert np.allclose(s.mass[s.group("c")], 0.1)
    assert s.pinned[s.group("c")].tolist() == [True] + [False] * 10 + [True]
    cloud = s.x0[s.group("s")]
    assert np.all(np.linalg.norm(cloud - 5.0, axis=1) <= 0.5)
    corner = s.x0[s.group("c")[-1]]
    np.testing.assert_allclose(corner, [1.0, 1.0, 2.0])


def test_a_failed_implicit_solve_ends_the_run_as_a_divergence(tmp_path, capsys):
    """Newton giving up is reported like a blow-up (exit 3, frames so far kept), not as bad input."""
    scene = tmp_path / "stiff.toml"
    text = (inertia.scene.builtin_scenes()["rope"].read_text()
            .replace('[run]', '[run]\nnewton_max_iterations = 1\nnewton_rtol = 1e-14'))
    scene.write_text(text)
    rc = main(["run", str(scene), "-o", str(tmp_path / "out"), "--integrator", "backward_euler", "--dt", "0.01",
               "-q", "--no-movie", "--no-preview"])
    assert rc == 3
    assert "implicit solve failed" in capsys.readouterr().err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["diverged"] is True
