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
