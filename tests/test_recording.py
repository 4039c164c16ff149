"""Atomic writes, the recorders and what they record: outputs are replaced only by a run that completed or
diverged, grids record their quads, and preview.png is drawn as the movie is."""
import json

import h5py
import numpy as np
import pytest

import inertia
from inertia.bodies import grid_quads
from inertia.output._atomic import atomic_path
from inertia.output.drawing import Scenery
from inertia.simulation import StabilityWarning
from inertia.trajectory import DEFAULT_FPS, H5Recorder, Trajectory

ROPE = {"dim": 2, "run": {"integrator": "symplectic_euler", "dt": 0.001, "duration": 0.2, "fps": 20},
        "chain": [{"name": "rope", "start": [0.0, 0.0], "end": [1.0, 0.0], "count": 8, "stiffness": 100.0,
                   "pinned": [0]}],
        "forces": [{"type": "gravity"}]}
#: a small cloth (4 x 3) and a rope beside it, over a sphere and the ground
CLOTH = {"dim": 3, "run": {"integrator": "symplectic_euler", "dt": 0.001, "duration": 0.1, "fps": 30},
         "grid": [{"name": "cloth", "origin": [0.0, 1.0, 0.0], "size": [1.0, 1.0], "resolution": [4, 3],
                   "plane": "xz", "stiffness": {"structural": 100.0, "shear": 100.0}}],
         "chain": [{"name": "rope", "start": [0.0, 1.5, 0.0], "end": [1.0, 1.5, 0.0], "count": 5}],
         "forces": [{"type": "gravity"}],
         "colliders": [{"type": "sphere", "center": [0.5, 0.3, 0.5], "radius": 0.3}, {"type": "ground"}]}


def _files(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def test_atomic_path_replaces_the_file_only_when_the_write_succeeds(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")
    for exc in (ValueError("failed"), KeyboardInterrupt()):
        with pytest.raises(type(exc)):
            with atomic_path(target) as tmp:
                tmp.write_text("half")
                raise exc
        assert _files(tmp_path) == {"out.json": b"old"}  # the old file, and no temporary left
    with atomic_path(target) as tmp:
        assert tmp == tmp_path / "out.json.part"
        tmp.write_text("new")
        assert target.read_text() == "old"
    assert _files(tmp_path) == {"out.json": b"new"}
    assert atomic_path(tmp_path / "movie.mp4", keep_suffix=True).part == tmp_path / "movie.part.mp4"


def test_an_interrupted_run_leaves_the_earlier_outputs_untouched(tmp_path, monkeypatch):
    inertia.simulate(inertia.load_scene(ROPE), tmp_path)
    before = _files(tmp_path)
    assert set(before) == {"trajectory.h5", "summary.json", "preview.png"}
    append = H5Recorder.append

    def interrupt(self, state, kinetic, potential):  # Ctrl-C at the fourth frame, inside the loop
        if self.frames == 3:
            raise KeyboardInterrupt
        append(self, state, kinetic, potential)

    monkeypatch.setattr(H5Recorder, "append", interrupt)
    with pytest.raises(KeyboardInterrupt):
        inertia.simulate(inertia.load_scene(ROPE, {"duration": 0.4}), tmp_path)
    after = _files(tmp_path)
    # the earlier outputs are byte for byte as they were; the interrupted run's frames stay in its .part,
    # from which inertia.resume continues it
    assert {k: after[k] for k in before} == before and set(after) - set(before) == {"trajectory.h5.part"}
    monkeypatch.undo()
    # a diverged run does replace them, saying so
    stiff = {**ROPE, "run": {**ROPE["run"], "dt": 0.05, "duration": 5.0}}
    stiff["chain"] = [{**ROPE["chain"][0], "stiffness": 1e4}]
    with pytest.warns(StabilityWarning):
        _, summary, failure = inertia.simulate(inertia.load_scene(stiff), tmp_path, preview=False)
    assert failure is not None
    assert json.loads((tmp_path / "summary.json").read_text())["diverged"] is True
    assert inertia.read_trajectory(tmp_path / "trajectory.h5").frames == summary["frames"]
    assert sorted(_files(tmp_path)) == ["preview.png", "summary.json", "trajectory.h5"]


def test_grids_record_their_quads_and_files_without_them_draw_the_same(tmp_path):
    scene = inertia.load_scene(CLOTH)
    quads = grid_quads(4, 3)
    np.testing.assert_array_equal(scene.system.faces, quads)  # the cloth's particles come first
    traj, _, _ = inertia.simulate(scene, tmp_path, preview=False)
    np.testing.assert_array_equal(traj.faces, quads)
    memory = inertia.run(CLOTH)
    np.testing.assert_array_equal(memory.faces, quads)
    drawn = Scenery(traj)
    np.testing.assert_array_equal(drawn.quads, quads)
    assert len(drawn.segments) == 4  # the rope's springs; the cloth's are its surface
    with h5py.File(tmp_path / "trajectory.h5", "a") as f:  # a file written before faces were recorded
        del f["topology/faces"]
    old = inertia.read_trajectory(tmp_path / "trajectory.h5")
    np.testing.assert_array_equal(old.faces, quads)
    np.testing.assert_array_equal(Scenery(old).segments, drawn.segments)


def test_fps_is_the_runs_setting_else_the_spacing_of_its_frames():
    t = np.arange(5) / 8.0
    x = np.zeros((5, 1, 2))
    assert Trajectory(t, x, x).fps == 8.0
    assert Trajectory(t, x, x, settings={"fps": 24}).fps == 24.0
    assert Trajectory(t[:1], x[:1], x[:1]).fps == DEFAULT_FPS


def test_preview_shows_the_cloth_surface_and_the_colliders(tmp_path):
    from PIL import Image
    inertia.simulate(inertia.load_scene(CLOTH), tmp_path)
    img = np.asarray(Image.open(tmp_path / "preview.png").convert("RGB")).astype(int)
    frame = img[:, : img.shape[1] // 2]  # the left half: the last frame
    cloth = np.abs(frame - [217, 83, 79]).sum(axis=2) < 60  # the movie's cloth red
    collider = np.abs(frame - [219, 223, 226]).sum(axis=2) < 15  # its translucent grey over white
    assert cloth.sum() > 200 and collider.sum() > 2000
