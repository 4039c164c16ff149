"""The scenes of examples/ (written from docs/scene-format.md alone, as a new user would) load and run without
a warning, each has its header comment, its picture and its line in examples/README.md, and the figure-eight
closes after one period."""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import inertia
from inertia.scene import load_scene

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENES = sorted(EXAMPLES.glob("*.toml"))
#: warnings an example is expected to give in its short run (name -> parts of the messages); none so far
EXPECTED_WARNINGS: dict[str, tuple[str, ...]] = {}
SHORT = 0.2  # s: every example runs this long here, so the suite stays fast


def test_there_are_the_six_examples():
    assert {p.stem for p in SCENES} == {"pendulum_chain", "bouncing_ball", "cloth_wind_sphere", "figure_eight",
                                        "spring_mouse", "grains_container"}


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_an_example_runs_without_a_warning(path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        traj = inertia.run(str(path), duration=SHORT)
    expected = EXPECTED_WARNINGS.get(path.stem, ())
    unexpected = [f"{w.category.__name__}: {w.message}" for w in caught
                  if not any(part in str(w.message) for part in expected)]
    assert not unexpected, "\n".join(unexpected)
    assert traj.t[-1] == pytest.approx(SHORT, abs=1e-12)  # the run ends where it was asked to
    assert np.all(np.isfinite(traj.x)) and np.all(np.isfinite(traj.energy))
    assert np.abs(traj.x[-1] - traj.x[0]).max() > 0  # something moves


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_an_example_has_a_header_a_picture_and_a_line_in_the_readme(path):
    assert path.read_text().startswith("# "), "a comment header says what the scene shows"
    picture = path.with_suffix(".png")
    assert picture.is_file() and picture.stat().st_size < 150_000
    readme = (EXAMPLES / "README.md").read_text()
    assert f"examples/{path.name}" in readme and f"({picture.name})" in readme


def test_the_figure_eight_closes_after_one_period():
    """One period T of the Chenciner-Montgomery orbit brings every body back where it started. The initial
    conditions and T are known to 8 decimals, which bounds how well the orbit can close whatever the step;
    rk4 at dt = 1e-3 adds far less than that, and 1e-7 allows a few times the bound."""
    scene = load_scene(str(EXAMPLES / "figure_eight.toml"))
    traj = inertia.run(str(EXAMPLES / "figure_eight.toml"))
    assert traj.t[-1] == pytest.approx(scene.run["duration"], abs=1e-12)  # the last frame is t = T
    assert np.abs(traj.x - traj.x[0]).max() > 1.0  # they went round the figure
    assert np.abs(traj.x[-1] - traj.x[0]).max() < 1e-7
    assert np.abs(traj.v[-1] - traj.v[0]).max() < 1e-7
    # one body's path is the others': at each frame the three lie on the same curve (a choreography)
    curve = traj.x[:, 0]
    for body in (1, 2):
        nearest = np.linalg.norm(traj.x[:, body, None] - curve[None], axis=2).min(axis=1)
        assert nearest.max() < 0.05
