"""Exact checkpoint and resume: a run continued from any recorded frame repeats the uninterrupted run bit for
bit (states, counters, contact events), for every integrator, with colliders (resting contact, static friction,
a keyframed moving collider) and for every implicit-solver variant; and from the files of an interrupted run."""
import json

import numpy as np
import pytest

import inertia
from inertia.colliders import Box, Plane, Sphere
from inertia.integrators import INTEGRATORS
from inertia.simulation import Simulation
from inertia.solve import has_pardiso
from inertia.trajectory import H5Recorder, MemoryRecorder

SPECS = sorted(INTEGRATORS) + [{"name": "newmark", "beta": 0.3, "gamma": 0.6}]


def _contact_scene(colliders=True):
    """A ball bouncing, a particle sliding to rest with friction, a damped bob on an anchor hitting a sphere,
    and a box moving on keyframes through their paths (without colliders: the same particles and forces)."""
    s = inertia.System(3)
    s.add_particles([[0.0, 0.6, 0.0]], [[0.8, 0.0, 0.2]], mass=1.0, name="ball")
    s.add_particles([[0.5, 0.0, 0.3]], [[1.5, 0.0, 0.0]], mass=0.5, name="slider")
    bob = s.add_particles([[1.0, 0.7, 0.0], [1.2, 0.8, 0.0]], mass=0.3, name="bob")
    s.add_force(inertia.Gravity())
    s.add_force(inertia.Anchor(bob, K=30.0, target=[1.0, 1.2, 0.0], damping=0.3))
    s.add_force(inertia.Drag(0.05))
    if not colliders:
        return s.finalize()
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], restitution=0.5, friction=0.4))
    s.add_collider(Sphere([1.1, 0.3, 0.0], 0.2, restitution=0.8, friction=0.1))
    s.add_collider(Box([0.3, 0.3, 0.0], [0.05, 0.05, 0.05], restitution=0.3,
                       keyframes=[[0.0, 0.3, 0.3, 0.0], [0.5, 0.9, 0.2, 0.0], [1.0, 0.3, 0.3, 0.0]]))
    return s.finalize()


def _full(system, spec, dt, duration, solve=None):
    sim = Simulation(system, spec, dt, duration, 30, solve=solve)
    rec = MemoryRecorder(system, {}, {}, checkpoint_every=1)
    return sim.run(rec, progress=False), rec


def _resumed(system, spec, dt, duration, checkpoint, solve=None):
    sim = Simulation(system, spec, dt, duration, 30, solve=solve)
    rec = MemoryRecorder(system, {}, {})
    return sim.run(rec, progress=False, resume=checkpoint), rec


def _assert_same(full, rec_full, resumed, rec, frame):
    np.testing.assert_array_equal(np.array(rec.x), np.array(rec_full.x[frame + 1:]))
    np.testing.assert_array_equal(np.array(rec.v), np.array(rec_full.v[frame + 1:]))
    assert rec.t == rec_full.t[frame + 1:]
    assert resumed.statistics() == full.statistics()
    assert resumed.steps == full.steps
    for a, b in zip(rec.events, rec_full.events[frame + 1:]):
        for key, value in a.as_dict().items():
            np.testing.assert_array_equal(value, b.as_dict()[key])


@pytest.mark.parametrize("colliders", [True, False], ids=["colliders", "free"])
@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s if isinstance(s, str) else "newmark_0.3_0.6")
def test_resume_repeats_the_run_bit_for_bit(spec, colliders):
    s = _contact_scene(colliders)
    full, rec_full = _full(s, spec, 2e-3, 1.0)
    assert full.contact is None or (full.contact["collisions"] > 0 and full.contact["contacts"] > 0)
    for frame in (1, 8, 29):
        resumed, rec = _resumed(s, spec, 2e-3, 1.0, rec_full.checkpoints[frame])
        _assert_same(full, rec_full, resumed, rec, frame)


@pytest.mark.parametrize("solve", [{}, {"newton_fixed_iterations": 1}, {"nonlinear_solver": "local_global"},
                                   {"linear_solver": "lu"}, {"linear_solver": "cg"}],
                         ids=["newton", "one_iteration", "local_global", "lu_gmres_reuse", "cg"])
def test_resume_carries_the_implicit_solvers_warm_starts(solve):
    """Backward Euler on the stiff hang cloth falling onto the ground at frame steps, where the warm starts
    matter: SuperLU's factorisation reused by GMRES, local/global's factorised bounds per step length (frames
    shorten steps), the step halvings' controller."""
    s = inertia.System(3)
    inertia.add_grid(s, "c", [0, 0.3, 0], [1, 1], [6, 6], plane="xz", mass=0.5,
                     stiffness={"structural": 2000, "shear": 2000, "bending": 200}, damping=0.5,
                     pinned=[[0, 0], [5, 0]])
    s.add_force(inertia.Gravity())
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], friction=0.3))
    s.finalize()
    full, rec_full = _full(s, "backward_euler", 1 / 70, 0.5, solve)
    for frame in (2, 9):
        resumed, rec = _resumed(s, "backward_euler", 1 / 70, 0.5, rec_full.checkpoints[frame], solve)
        _assert_same(full, rec_full, resumed, rec, frame)


def test_halved_steps_resume_where_the_controller_was():
    """Newton capped at 3 iterations halves the cloth's steps; a resume inside the grow-back keeps the
    controller's step and count (the same halvings and states as the uninterrupted run)."""
    from helpers import _cloth
    s = _cloth(6)
    solve = {"newton_max_iterations": 3}
    full, rec_full = _full(s, "backward_euler", 0.05, 0.5, solve)
    assert full.halved_steps > 0
    for frame in (1, 4, 10):
        resumed, rec = _resumed(s, "backward_euler", 0.05, 0.5, rec_full.checkpoints[frame], solve)
        _assert_same(full, rec_full, resumed, rec, frame)


def _interrupt_at(monkeypatch, frame):
    real = H5Recorder.append

    def append(self, state, kinetic, potential):
        if self.frames == frame:
            raise KeyboardInterrupt
        real(self, state, kinetic, potential)

    monkeypatch.setattr(H5Recorder, "append", append)


def test_an_interrupted_run_resumes_from_its_part_file(tmp_path, monkeypatch):
    """A run stopped at frame 7 leaves trajectory.h5.part beside the previous outputs; inertia.resume
    continues it to the same files, frames and contact events as the uninterrupted run."""
    ref = inertia.run("drape", out=tmp_path / "ref", duration=0.5)
    out = tmp_path / "run"
    with monkeypatch.context() as m:
        _interrupt_at(m, 7)
        with pytest.raises(KeyboardInterrupt):
            inertia.run("drape", out=out, duration=0.5)
    assert (out / "trajectory.h5.part").is_file() and not (out / "trajectory.h5").exists()
    back = inertia.resume(out)
    assert not (out / "trajectory.h5.part").exists()
    np.testing.assert_array_equal(back.x, ref.x)
    np.testing.assert_array_equal(back.v, ref.v)
    for key, value in ref.contacts.items():
        np.testing.assert_array_equal(back.contacts[key], value)
    a = json.loads((out / "summary.json").read_text())
    b = json.loads((tmp_path / "ref" / "summary.json").read_text())
    assert a["steps"] == b["steps"] and a["contact"] == b["contact"] and a["resumed_at"] > 0


def test_a_finished_run_is_extended_until_a_later_time(tmp_path):
    """A 0.2 s run continued until 0.4 s is the 0.4 s run (0.2 s is a frame time)."""
    ref = inertia.run("rope", out=tmp_path / "ref", duration=0.4)
    inertia.run("rope", out=tmp_path / "run", duration=0.2)
    back = inertia.resume(tmp_path / "run", until=0.4)
    np.testing.assert_array_equal(back.x, ref.x)
    np.testing.assert_array_equal(back.t, ref.t)


def test_resume_refuses_what_it_cannot_continue(tmp_path):
    inertia.run("rope", out=tmp_path, duration=0.1)
    with pytest.raises(inertia.InertiaError, match="complete at t = 0.1 s"):
        inertia.resume(tmp_path)
    with pytest.raises(inertia.InertiaError, match="no trajectory.h5"):
        inertia.resume(tmp_path / "nothing")
    import h5py
    with h5py.File(tmp_path / "trajectory.h5", "r+") as f:
        settings = json.loads(f.attrs["settings"])
        f.attrs["settings"] = json.dumps({**settings, "inertia_version": "0.0.1"})
    with pytest.raises(inertia.InertiaError, match="written by inertia 0.0.1"):
        inertia.resume(tmp_path, until=0.2)


def test_the_checkpoints_take_two_slots_whatever_the_run_length(tmp_path):
    """Checkpoints alternate between two slots: the file does not grow with them."""
    import h5py
    inertia.run("rope", out=tmp_path, duration=0.5)
    with h5py.File(tmp_path / "trajectory.h5", "r") as f:
        assert sorted(f["checkpoint"]) == ["a", "b"]
        frames = sorted(int(f[f"checkpoint/{k}"].attrs["frame"]) for k in "ab")
    assert frames == [14, 15]


def test_inertia_resume_on_the_command_line(tmp_path, capsys):
    from inertia.cli import main
    ref = inertia.run("rope", out=tmp_path / "ref", duration=0.3)
    assert main(["run", "rope", "--duration", "0.1", "-o", str(tmp_path / "run"), "--no-movie", "-q"]) == 0
    assert main(["resume", str(tmp_path / "run"), "--until", "0.3"]) == 0
    assert "resumed at t = 0.1 s and ran to t = 0.3 s" in capsys.readouterr().out
    np.testing.assert_array_equal(inertia.read_trajectory(tmp_path / "run" / "trajectory.h5").x, ref.x)
    assert main(["resume", str(tmp_path / "run")]) == 2
    assert "the run is complete at t = 0.3 s" in capsys.readouterr().err


def test_checkpoints_add_the_same_few_bytes_whatever_the_run_length(tmp_path):
    """Each slot is rewritten in place, so a checkpoint at every frame costs the file a constant overhead."""
    scene = inertia.load_scene("rope")
    overhead = []
    for duration in (2.0, 4.0):
        sizes = []
        for every in (0, 1):
            path = tmp_path / f"{duration}_{every}" / "trajectory.h5"
            path.parent.mkdir()
            sim = Simulation(scene.system, "staggered_symplectic_euler", 2e-4, duration, 30)
            rec = H5Recorder(path, scene.system, scene.data, {}, checkpoint_every=every)
            sim.run(rec, progress=False)
            rec.finish()
            sizes.append(path.stat().st_size)
        overhead.append(sizes[1] - sizes[0])
    assert overhead[0] == overhead[1] < 64_000


def test_sparser_checkpoints_resume_from_the_last_one_before_the_interruption(tmp_path, monkeypatch):
    """With a checkpoint every 4 frames, a run stopped at frame 10 continues from frame 8: its frames 9 and 10
    are recomputed, to the same bits."""
    scene = inertia.load_scene("drape", {"duration": 0.5})
    ref, _, _ = inertia.simulate(scene, tmp_path / "ref", preview=False)
    with monkeypatch.context() as m:
        _interrupt_at(m, 11)
        with pytest.raises(KeyboardInterrupt):
            inertia.simulate(inertia.load_scene("drape", {"duration": 0.5}), tmp_path / "run", preview=False,
                             checkpoint_every=4)
    back = inertia.resume(tmp_path / "run", preview=False)
    assert back.summary["resumed_at"] == pytest.approx(8 / 30)
    np.testing.assert_array_equal(back.x, ref.x)


def test_a_branch_starts_the_changed_scene_from_a_recorded_frame(tmp_path):
    """inertia.branch: the rope from its frame at t = 0.4 s with a stiffer chain is the run of that scene from
    that frame's x and v; the recorded run is untouched."""
    inertia.run("rope", out=tmp_path / "src", duration=1.0)
    before = (tmp_path / "src" / "trajectory.h5").read_bytes()
    b = inertia.branch(tmp_path / "src", 0.4, {"chain[0].stiffness": 900.0}, tmp_path / "b", preview=False)
    src = inertia.read_trajectory(tmp_path / "src" / "trajectory.h5")
    k = int(np.argmin(np.abs(src.t - 0.4)))
    changed = inertia.load_scene("rope", {"duration": 1.0})
    changed.data["chain"][0]["stiffness"] = 900.0
    scene = inertia.load_scene(changed.data)
    sim = Simulation(scene.system, "staggered_symplectic_euler", 2e-4, 1.0, 30)
    rec = MemoryRecorder(scene.system, {}, {})
    sim.run(rec, progress=False, state=inertia.State(src.t[k], src.x[k].copy(), src.v[k].copy()))
    np.testing.assert_array_equal(b.x, np.array(rec.x))
    assert b.t[0] == src.t[k] and b.t[-1] == 1.0
    assert not np.array_equal(b.x[-1], src.x[-1])  # the stiffer chain moves otherwise
    assert (tmp_path / "src" / "trajectory.h5").read_bytes() == before


def test_branch_on_the_command_line_and_its_errors(tmp_path, capsys):
    from inertia.cli import main
    inertia.run("rope", out=tmp_path / "src", duration=0.5)
    assert main(["branch", str(tmp_path / "src"), "--at", "0.2", "--set", "chain[0].stiffness=50",
                 "-o", str(tmp_path / "b"), "--no-preview"]) == 0
    assert "branched at t = 0.2 s with 1 change(s)" in capsys.readouterr().out
    assert inertia.read_trajectory(tmp_path / "b" / "trajectory.h5").t[0] == pytest.approx(0.2)
    assert main(["branch", str(tmp_path / "src"), "--at", "0.21", "-o", str(tmp_path / "c")]) == 2
    assert "no frame at t = 0.21 s (the nearest is at t = 0.2 s)" in capsys.readouterr().err
    assert main(["branch", str(tmp_path / "src"), "--at", "0.2", "--set", "forces[9].K=1",
                 "-o", str(tmp_path / "d")]) == 2
    assert "forces" in capsys.readouterr().err and not (tmp_path / "d" / "trajectory.h5").exists()


def test_a_system_runs_into_a_folder_but_is_neither_resumed_nor_branched(tmp_path):
    """inertia.run of a System built in code writes the folder a scene's run writes (its frames exact: rk4 on
    a free fall), with the scene defaults for the run keys not given; with no scene recorded to rebuild it
    from, resume and branch say so."""
    from inertia.scene import RUN_DEFAULTS
    s = inertia.System(2)
    s.add_particles([[0.0, 1.0]], mass=1.0)
    s.add_force(inertia.Gravity([0.0, -9.81]))
    traj = inertia.run(s, tmp_path, integrator="rk4", dt=1e-2, duration=0.5, fps=10)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["preview.png", "summary.json", "trajectory.h5"]
    np.testing.assert_allclose(traj.x[:, 0, 1], 1.0 - 0.5 * 9.81 * traj.t ** 2, rtol=1e-12)
    back = inertia.read_trajectory(tmp_path / "trajectory.h5")
    np.testing.assert_array_equal(back.x, traj.x)
    assert back.summary["scene"] == "system" and back.settings["integrator"] == "rk4" and back.frames == 6
    with pytest.raises(inertia.InertiaError, match="no scene to resume from"):
        inertia.resume(tmp_path)
    with pytest.raises(inertia.InertiaError, match="no scene to branch from"):
        inertia.branch(tmp_path, 0.2, {}, tmp_path / "branch")
    assert not (tmp_path / "branch").exists()
    plain = inertia.run(s, duration=0.1)  # the other run keys: the scene defaults
    assert (plain.settings["integrator"], plain.settings["dt"], plain.settings["fps"]) == \
        (RUN_DEFAULTS["integrator"], RUN_DEFAULTS["dt"], RUN_DEFAULTS["fps"]) and plain.frames == 7


@pytest.mark.skipif(not has_pardiso(), reason="needs pypardiso")
def test_pardisos_analysed_matrix_is_stored_once_and_a_run_resumes_from_the_file_bit_for_bit(tmp_path):
    """Backward Euler through PARDISO with a checkpoint at every frame: the matrix its analysis read does not
    change, so the file holds it once, for both slots, and writes it once (its datasets are never rewritten);
    the last checkpoint read back from the file continues the run to the same bits as the in-memory one."""
    import h5py

    from helpers import _hang_cloth

    from inertia.checkpoint import latest
    s = _hang_cloth(8)
    solve = {"linear_solver": "pardiso"}
    full, rec_full = _full(s, "backward_euler", 1 / 30, 0.5, solve)
    path = tmp_path / "trajectory.h5"
    sim = Simulation(s, "backward_euler", 1 / 30, 0.5, 30, solve=solve)
    rec = H5Recorder(path, s, {}, {}, checkpoint_every=1)
    created, rewritten = [], []
    create, assign = h5py.Group.create_dataset, h5py.Dataset.__setitem__
    with pytest.MonkeyPatch.context() as m:
        m.setattr(h5py.Group, "create_dataset", lambda self, name, *a, **k: created.append(name) or
                  create(self, name, *a, **k))
        m.setattr(h5py.Dataset, "__setitem__", lambda self, key, value: rewritten.append(self.name) or
                  assign(self, key, value))
        sim.run(rec, progress=False)
    rec.finish()
    matrix = rec_full.checkpoints[15].solver
    assert {k for k, v in matrix.items() if isinstance(v, np.ndarray)} == \
        {"analysed_data", "analysed_indices", "analysed_indptr"}
    assert sum("kept/" in name for name in created) == 3  # each array written once in 15 checkpoints
    assert not [name for name in rewritten if "kept" in name or "solver" in name]
    with h5py.File(path, "r") as f:
        assert sorted(f["checkpoint"]) == ["a", "b", "kept"] and len(f["checkpoint/kept"]) == 3
        assert all("solver" not in f[f"checkpoint/{slot}"] for slot in "ab")  # no copy of their own
        cp = latest(f)
    assert cp.frame == 15
    for key, value in matrix.items():
        np.testing.assert_array_equal(cp.solver[key], value)
    mid = rec_full.checkpoints[9]
    resumed, back = _resumed(s, "backward_euler", 1 / 30, 0.5, mid, solve)
    _assert_same(full, rec_full, resumed, back, 9)


def _checkpoint(frame, solver):
    from inertia.checkpoint import Checkpoint
    state = inertia.State(frame / 30, np.full((2, 3), float(frame)), np.zeros((2, 3)))
    return Checkpoint(frame, state, {"dt": 0.01}, frame, {}, None, (0.0, 1.0), solver)


def _frozen(a):
    a.flags.writeable = False
    return a


def test_a_changed_solver_array_replaces_the_kept_one_once_no_complete_slot_names_it(tmp_path):
    """The kept (frozen) arrays follow their contents: a new matrix is written beside the old one, which stays while
    the other slot names it and goes when neither does; a slot whose write was interrupted leaves the other
    slot and every array it names as they were."""
    import h5py

    from inertia.checkpoint import latest
    first = {"m": _frozen(np.arange(6.0)), "order": 3}
    second = {"m": _frozen(np.arange(6.0) + 1.0), "order": 4}
    with h5py.File(tmp_path / "t.h5", "w") as f:
        slots = [f.require_group(f"checkpoint/{name}") for name in "ab"]
        _checkpoint(1, first).write(slots[0])
        _checkpoint(2, first).write(slots[1])
        assert len(f["checkpoint/kept"]) == 1
        _checkpoint(3, second).write(slots[0])
        assert len(f["checkpoint/kept"]) == 2  # slot b still names the first
        assert latest(f).solver["order"] == 4
        _checkpoint(4, second).write(slots[1])
        assert len(f["checkpoint/kept"]) == 1
        np.testing.assert_array_equal(latest(f).solver["m"], second["m"])
        with pytest.MonkeyPatch.context() as m:
            def crash(self):
                raise KeyboardInterrupt
            m.setattr(h5py.File, "flush", crash)
            with pytest.raises(KeyboardInterrupt):
                _checkpoint(5, {"m": _frozen(np.zeros(9)), "order": 5}).write(slots[0])
        cp = latest(f)
        assert cp.frame == 4 and cp.solver["order"] == 4
        np.testing.assert_array_equal(cp.solver["m"], second["m"])
        np.testing.assert_array_equal(cp.state.x, np.full((2, 3), 4.0))
        assert len(f["checkpoint/kept"]) == 2  # the interrupted write's array, which no complete slot names
        _checkpoint(6, second).write(slots[0])  # the next complete write deletes it
        assert len(f["checkpoint/kept"]) == 1 and latest(f).frame == 6


def test_a_checkpoint_of_another_layout_is_named_not_called_missing(tmp_path):
    """A file whose complete checkpoints are of an older layout: resume says which layout, not that there is none."""
    import h5py
    inertia.run("rope", tmp_path, duration=0.1)
    with h5py.File(tmp_path / "trajectory.h5", "r+") as f:
        for slot in ("a", "b"):
            if slot in f["checkpoint"]:
                f[f"checkpoint/{slot}"].attrs["version"] = 1
    with pytest.raises(inertia.InertiaError, match="layout 1, which this inertia does not read"):
        inertia.resume(tmp_path, until=0.2)


def test_a_system_run_of_absurdly_many_steps_is_refused_before_it_starts(monkeypatch):
    """inertia.run of a System checks the step count as a scene's run table is checked (the limit lowered to
    100 so that a run that is not refused ends quickly and fails here)."""
    monkeypatch.setattr("inertia.scene.MAX_STEPS", 100)
    s = inertia.System(2)
    s.add_particles([[0.0, 1.0]], mass=1.0)
    with pytest.raises(inertia.SceneError, match="about 1e\\+03 steps, more than 1e\\+02"):
        inertia.run(s, dt=1e-3, duration=1.0, fps=10)
    assert inertia.run(s, dt=0.02, duration=1.0, fps=10).frames == 11


def test_a_run_with_a_mesh_and_a_python_force_resumes_and_branches_from_another_folder(tmp_path, monkeypatch):
    """A mesh's path and a python force's module are looked up beside the scene file: resume and branch look
    there too, whatever the working folder (they had looked in it, and failed elsewhere)."""
    import sys

    import trimesh
    scene_dir, elsewhere = tmp_path / "scene", tmp_path / "elsewhere"
    scene_dir.mkdir()
    elsewhere.mkdir()
    trimesh.creation.box([1.0, 1.0, 1.0]).export(scene_dir / "cube.obj")
    (scene_dir / "qa_resume_well.py").write_text(
        "import inertia\n\n\nclass Well(inertia.Force):\n"
        "    def __init__(self, k):\n        self.k = float(k)\n\n"
        "    def add_forces(self, x, v, t, out):\n        out -= self.k * x\n")
    (scene_dir / "s.toml").write_text(
        'name = "s"\nrun = { integrator = "rk4", dt = 1e-3, duration = 0.2, fps = 10 }\n'
        '[[particles]]\nname = "p"\nx = [[0.0, 1.0, 0.0]]\nmass = 1.0\n'
        '[[forces]]\ntype = "gravity"\n'
        '[[forces]]\ntype = "python"\nclass = "qa_resume_well:Well"\nparams = { k = 1.0 }\n'
        '[[colliders]]\ntype = "mesh"\npath = "cube.obj"\n')
    ref = inertia.run(scene_dir / "s.toml", out=tmp_path / "ref", duration=0.4, allow_python=True)
    inertia.run(scene_dir / "s.toml", out=tmp_path / "run", allow_python=True)
    monkeypatch.delitem(sys.modules, "qa_resume_well")
    monkeypatch.chdir(elsewhere)
    back = inertia.resume(tmp_path / "run", until=0.4, preview=False, allow_python=True)
    np.testing.assert_array_equal(back.x, ref.x)
    monkeypatch.delitem(sys.modules, "qa_resume_well")
    b = inertia.branch(tmp_path / "run", 0.1, {}, tmp_path / "b", until=0.4, preview=False, allow_python=True)
    assert b.t[0] == pytest.approx(0.1) and b.t[-1] == pytest.approx(0.4)
    monkeypatch.delitem(sys.modules, "qa_resume_well")
    again = inertia.resume(tmp_path / "run", until=0.5, preview=False, allow_python=True)  # resumed once already
    assert again.t[-1] == pytest.approx(0.5)


def test_a_branch_into_the_folder_of_its_run_is_refused_and_the_run_kept(tmp_path, capsys):
    """The branch's outputs would replace the run it starts from: refused before anything is written."""
    from inertia.cli import main
    inertia.run("rope", out=tmp_path / "src", duration=0.2)
    before = {p.name: p.read_bytes() for p in (tmp_path / "src").iterdir()}
    with pytest.raises(inertia.InertiaError, match="replace the run it branches from"):
        inertia.branch(tmp_path / "src" / "trajectory.h5", 0.1, {}, tmp_path / "src" / ".")
    assert main(["branch", str(tmp_path / "src"), "--at", "0.1", "-o", str(tmp_path / "src")]) == 2
    assert "replace the run it branches from" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in (tmp_path / "src").iterdir()} == before


def test_a_branch_at_no_time_or_of_another_particle_count_is_refused(tmp_path, capsys):
    """--at nan or inf named no frame but started from the first; a changed particle count cannot start from
    the frame's x and v (a NumPy broadcasting traceback)."""
    from inertia.cli import main
    inertia.run("rope", out=tmp_path / "src", duration=0.2)
    for at in ("nan", "inf"):
        assert main(["branch", str(tmp_path / "src"), "--at", at, "-o", str(tmp_path / "b")]) == 2
        assert f"no frame at t = {at}" in capsys.readouterr().err
    assert main(["branch", str(tmp_path / "src"), "--at", "0.1", "--set", "chain[0].count=40",
                 "-o", str(tmp_path / "b")]) == 2
    assert "40 particles in 2-D, the frame at t = 0.1 s has 30 in 2-D" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()
