"""The command line's edges (issue 19): advise on scenes without springs or damping, --dt auto, --integrator
with parameters and aliases, scenes --show, a closed stdout, -o naming the wrong kind of path, folder modes."""
import json
import math
import os
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import inertia
from inertia.cli import main
from inertia.integrators.base import ALIASES
from inertia.scene import builtin_scenes


def _cli(*args):
    return main([str(a) for a in args])


SPRINGS_NO_DAMPING = """
dim = 2
run = { integrator = "symplectic_euler", dt = 0.001, duration = 0.02, fps = 100 }
chain = [{ name = "rope", start = [0.0, 0.0], end = [1.0, 0.0], count = 5, stiffness = 100.0, pinned = [0] }]
forces = [{ type = "gravity" }]
"""

FALLING = """
dim = 2
run = { dt = 0.001, duration = 0.02, fps = 100 }
particles = [{ name = "ball", x = [[0.0, 1.0]] }]
forces = [{ type = "gravity" }]
"""


def _scene(tmp_path, text, name="scene.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def trajectory(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rope")
    assert _cli("run", "rope", "-o", out, "--duration", 0.05, "-q", "--no-movie", "--no-preview") == 0
    return out / "trajectory.h5"


# ---- advise ------------------------------------------------------------------------------------------------
def _advise(scene, capsys) -> list[str]:
    assert _cli("advise", scene) == 0
    lines = capsys.readouterr().out.splitlines()
    for name in inertia.INTEGRATORS:  # the table is printed in full
        assert any(line.startswith(name + " ") for line in lines), name
    return lines


def test_advise_on_kepler_which_has_no_damping(capsys):
    head = _advise("kepler", capsys)[0]
    assert head.startswith("kepler: omega_max = 1 rad/s") and "no damping" in head
    assert "resolving it takes dt ~ 0.1 s" in head


def test_advise_on_springs_without_damping(tmp_path, capsys):
    head = _advise(_scene(tmp_path, SPRINGS_NO_DAMPING), capsys)[0]
    assert "omega_max = " in head and "no damping" in head and "resolving it takes" in head


def test_advise_on_a_scene_without_springs_or_damping(tmp_path, capsys):
    head = _advise(_scene(tmp_path, FALLING), capsys)[0]
    assert "no springs" in head and "no damping" in head and "resolving" not in head


# ---- run options -------------------------------------------------------------------------------------------
def test_run_accepts_dt_auto_as_the_scene_does(tmp_path):
    scene = _scene(tmp_path, SPRINGS_NO_DAMPING)
    assert _cli("run", scene, "-o", tmp_path / "o", "--dt", "auto", "-q", "--no-movie", "--no-preview") == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    in_scene = inertia.run(_scene(tmp_path, SPRINGS_NO_DAMPING.replace("dt = 0.001", 'dt = "auto"'), "auto.toml"))
    assert summary["dt"] == in_scene.settings["dt"] != 0.001


@pytest.mark.parametrize("option,value", [("--dt", "-1"), ("--dt", "fast"), ("--duration", "0"),
                                          ("--fps", "nan")])
def test_bad_run_option_values_are_blamed_on_the_option(option, value, capsys):
    with pytest.raises(SystemExit) as exc:
        _cli("run", "rope", option, value, "-q")
    assert exc.value.code == 2 and f"argument {option}" in capsys.readouterr().err


def test_integrator_with_parameters(tmp_path):
    out = tmp_path / "o"
    assert _cli("run", "rope", "-o", out, "--integrator", "newmark:beta=0.3,gamma=0.6", "--duration", 0.02,
                "-q", "--no-movie", "--no-preview") == 0
    traj = inertia.read_trajectory(out / "trajectory.h5")
    assert traj.settings["integrator"] == "newmark"
    assert traj.settings["integrator_params"] == {"beta": 0.3, "gamma": 0.6}
    # a bare word is a string: Newmark's presets
    assert _cli("run", "rope", "-o", out, "--integrator", "newmark:preset=fox_goodwin", "--duration", 0.02,
                "-q", "--no-movie", "--no-preview") == 0
    params = inertia.read_trajectory(out / "trajectory.h5").settings["integrator_params"]
    assert params == {"beta": pytest.approx(1 / 12), "gamma": 0.5}


@pytest.mark.parametrize("value,says", [
    ("newmark:beta=0.9", "Newmark needs 0 <= beta <= 1/2"),
    ("newmark:beta=stiff", "must be a finite number"),
    ("newmark:zeta=1", "no parameter 'zeta'"),
    ("newmark:beta", "KEY=VALUE"),
    ("newmark:beta=0.1,beta=0.2", "given twice"),
    ("leapfrogg", "did you mean 'leapfrog'"),
    (":beta=1", "NAME"),
])
def test_a_bad_integrator_option_is_blamed_on_the_command_line(value, says, tmp_path, capsys):
    scene = _scene(tmp_path, SPRINGS_NO_DAMPING)
    assert _cli("run", scene, "-o", tmp_path / "o", "--integrator", value, "-q") == 2
    err = capsys.readouterr().err
    assert "--integrator: " in err and says in err
    assert str(scene) not in err and "run.integrator" not in err
    assert not (tmp_path / "o").exists()


def test_analyze_blames_its_argument_with_a_suggestion(capsys):
    assert _cli("analyze", "symplectic") == 2
    err = capsys.readouterr().err
    assert "analyze NAME: unknown integrator 'symplectic' (did you mean 'symplectic_euler'?)" in err
    assert "run.integrator" not in err


def test_analyze_takes_parameters_and_aliases(tmp_path, capsys):
    assert _cli("analyze", "newmark:beta=0.3,gamma=0.6", "-o", tmp_path, "--no-plots") == 0
    assert _cli("analyze", "leapfrog", "-o", tmp_path, "--no-plots") == 0
    out = capsys.readouterr().out
    assert "newmark(beta=0.3, gamma=0.6)" in out and "staggered_symplectic_euler" in out


# ---- aliases -----------------------------------------------------------------------------------------------
def test_aliases_name_registered_methods_and_stay_out_of_the_registry():
    assert ALIASES["leapfrog"] == ALIASES["velocity_verlet"] == "staggered_symplectic_euler"
    for alias, name in ALIASES.items():
        assert alias not in inertia.INTEGRATORS and name in inertia.INTEGRATORS
        assert type(inertia.make_integrator(alias)) is inertia.INTEGRATORS[name]
        assert type(inertia.make_integrator({"name": alias})) is inertia.INTEGRATORS[name]


def _kepler_system():
    system = inertia.System(3)
    system.add_particles([[1.0, 0.0, 0.0]], [[0.0, math.sqrt(1.5), 0.0]], mass=1.0)
    system.add_force(inertia.PointGravity([0.0, 0.0, 0.0], GM=1.0))
    return system.finalize()


def _steps(system, name, h, n):
    stepper = inertia.make_integrator(name).bind(system)
    state = stepper.start(system.initial_state())
    out = []
    for _ in range(n):
        state = stepper.step(state, h)
        s = stepper.synchronize(state)
        out.append((s.x.copy(), s.v.copy()))
    return out


def test_velocity_verlet_is_the_seeds_leapfrog_step_for_step():
    """An independent velocity Verlet loop (half kick, drift, half kick) gives the same x and v at every step."""
    system, h = _kepler_system(), 0.05
    x, v = system.x0.copy(), system.v0.copy()
    a = system.acceleration(x, v, 0.0)
    for k, (xs, vs) in enumerate(_steps(system, "velocity_verlet", h, 400)):
        v_half = v + 0.5 * h * a
        x = x + h * v_half
        a = system.acceleration(x, v_half, (k + 1) * h)
        v = v_half + 0.5 * h * a
        np.testing.assert_allclose(xs, x, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(vs, v, rtol=1e-12, atol=1e-13)


def test_euler_cromer_is_symplectic_euler():
    system, h = _kepler_system(), 0.05
    x, v = system.x0.copy(), system.v0.copy()
    for k, (xs, vs) in enumerate(_steps(system, "euler_cromer", h, 400)):
        v = v + h * system.acceleration(x, v, k * h)
        x = x + h * v
        np.testing.assert_allclose(xs, x, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(vs, v, rtol=1e-12, atol=1e-13)


def test_a_scene_may_name_an_alias(tmp_path):
    lf = inertia.run(_scene(tmp_path, SPRINGS_NO_DAMPING.replace("symplectic_euler", "leapfrog")))
    canonical = inertia.run(_scene(tmp_path, SPRINGS_NO_DAMPING, "b.toml"), integrator="staggered_symplectic_euler")
    assert lf.settings["integrator"] == "staggered_symplectic_euler"
    np.testing.assert_array_equal(lf.x, canonical.x)


def test_a_misspelt_integrator_in_a_scene_gets_a_suggestion(tmp_path, capsys):
    scene = _scene(tmp_path, SPRINGS_NO_DAMPING.replace('"symplectic_euler"', '"leap_frog"'))
    assert _cli("run", scene, "-q") == 2
    err = capsys.readouterr().err
    assert f"{scene}:3: run.integrator: unknown integrator 'leap_frog' (did you mean 'leapfrog'?)" in err


def test_integrators_lists_the_aliases(capsys):
    assert _cli("integrators") == 0
    out = capsys.readouterr().out
    assert "leapfrog, velocity_verlet = staggered_symplectic_euler" in out.splitlines()[-1]
    assert _cli("integrators", "--json") == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert sorted(rows) == sorted(inertia.INTEGRATORS)
    assert rows["staggered_symplectic_euler"]["aliases"] == ["leapfrog", "velocity_verlet"]
    assert rows["rk4"]["aliases"] == []


# ---- scenes --show -----------------------------------------------------------------------------------------
def test_scenes_show_prints_the_toml(capsys):
    assert _cli("scenes", "--show", "kepler") == 0
    out = capsys.readouterr().out
    assert out == builtin_scenes()["kepler"].read_text()
    assert tomllib.loads(out)["name"] == "kepler"


def test_scenes_show_unknown_name(capsys):
    assert _cli("scenes", "--show", "keplr") == 2
    err = capsys.readouterr().err
    assert "did you mean 'kepler'" in err and all(name in err for name in builtin_scenes())


# ---- a reader that stops early -----------------------------------------------------------------------------
@pytest.mark.parametrize("command", ["schema", "integrators"])
def test_a_closed_stdout_ends_quietly(command):
    """The reader closes the pipe before inertia writes (deterministic, unlike head's race)."""
    proc = subprocess.Popen([sys.executable, "-m", "inertia", command], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141 and err == ""


def test_schema_piped_into_head():
    proc = subprocess.run(f"{shlex.quote(sys.executable)} -m inertia schema | head -1", shell=True,
                          capture_output=True, text=True, timeout=120)
    assert proc.stdout == "{\n" and "Traceback" not in proc.stderr and "Broken pipe" not in proc.stderr


# ---- -o naming the wrong kind of path ----------------------------------------------------------------------
def _listing(folder: Path) -> dict:
    return {p.relative_to(folder): p.read_bytes() if p.is_file() else None for p in sorted(folder.rglob("*"))}


def test_run_into_a_file(tmp_path, capsys):
    target = tmp_path / "results"
    target.write_text("mine")
    before = _listing(tmp_path)
    assert _cli("run", "rope", "-o", target, "-q") == 2
    assert f"-o: {target} is a file, not a folder" in capsys.readouterr().err
    assert _cli("run", "rope", "-o", target / "sub", "-q") == 2
    assert f"-o: {target} is a file, not a folder (in {target / 'sub'})" in capsys.readouterr().err
    assert _listing(tmp_path) == before


@pytest.mark.parametrize("fmt", ["vtk", "ply"])
def test_folder_export_into_a_file(fmt, trajectory, tmp_path, capsys):
    target = tmp_path / "frames"
    target.write_text("mine")
    before = _listing(tmp_path)
    assert _cli("export", trajectory, "--format", fmt, "-o", target) == 2
    assert f"-o: {target} is a file, not a folder" in capsys.readouterr().err
    assert _listing(tmp_path) == before


@pytest.mark.parametrize("command", [["render"], ["view"], ["plot"], ["export", "--format", "csv"],
                                     ["export", "--format", "usd"]])
def test_file_output_into_a_folder(command, trajectory, tmp_path, capsys):
    target = tmp_path / ("out.usda" if "usd" in command else "out")
    target.mkdir()
    (target / "keep.txt").write_text("mine")
    before = _listing(tmp_path)
    assert _cli(command[0], trajectory, *command[1:], "-o", target) == 2
    err = capsys.readouterr().err
    assert f"-o: {target} is a folder, not a file" in err and "Traceback" not in err
    assert _listing(tmp_path) == before


# ---- folder modes ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", ["vtk", "ply"])
def test_exported_folder_gets_the_users_mode(fmt, trajectory, tmp_path):
    old = os.umask(0o027)
    try:
        assert _cli("export", trajectory, "--format", fmt, "-o", tmp_path / fmt) == 0
    finally:
        os.umask(old)
    assert os.stat(tmp_path / fmt).st_mode & 0o777 == 0o750
    assert [p.name for p in tmp_path.iterdir()] == [fmt]  # no temporary folder left behind


def test_cli_source_lines_fit_120_columns():
    for path in Path(inertia.cli.__file__).parent.glob("*.py"):
        source = path.read_text().splitlines()
        assert [k + 1 for k, line in enumerate(source) if len(line) > 120] == [], path.name


def test_check_warns_of_a_particle_that_starts_inside_a_collider(tmp_path, capsys):
    path = _scene(tmp_path, """
dim = 2
run = { dt = 0.001, duration = 0.02, fps = 100 }
particles = [{ name = "ball", x = [[0.0, -0.5]] }]
forces = [{ type = "gravity" }]
colliders = [{ type = "ground" }]
""")
    assert _cli("check", path) == 0
    err = capsys.readouterr().err
    assert "particle 0: inside collider 0 (plane) at the start" in err
