"""What the collision stage says: a mesh with inconsistent winding is repaired (MeshWarning) or refused, and
particles that start inside a collider or outrun MAX_PASSES impacts in a step are named (ContactWarning),
once per run per kind and collider; the CLI shows both."""
import warnings

import numpy as np
import pytest

import inertia
from inertia import cli
from inertia.colliders import Box, Mesh, MeshWarning, Plane, Sphere
from inertia.contact import MAX_PASSES, ContactWarning
from inertia.events import COLLISION
from inertia.simulation import Simulation
from inertia.trajectory import MemoryRecorder

SCENE = """name = "cube"
dim = 3
run = { integrator = "symplectic_euler", dt = 0.01, duration = 0.2, fps = 100 }
[[particles]]
name = "p"
x = [[0.0, 0.3, 0.05], [1.0, 0.0, 0.0]]
v = [[1000.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
mass = 1.0
[[colliders]]
type = "mesh"
path = "cube.obj"
restitution = 0.3
"""


def _cube(tmp_path, flipped=("-x", "+y"), side=1.0, center=(1.5, 0.0, 0.0)):
    """An OBJ cube whose sides named in ``flipped`` (two triangles each) are wound inward."""
    import trimesh
    box = trimesh.creation.box([side] * 3)
    box.apply_translation(center)
    faces = box.faces.copy()
    sel = np.zeros(len(faces), dtype=bool)
    for name in flipped:
        axis = "xyz".index(name[1])
        sel |= box.face_normals[:, axis] * (1 if name[0] == "+" else -1) > 0.5
    faces[sel] = faces[sel][:, ::-1]
    path = tmp_path / "cube.obj"
    trimesh.Trimesh(box.vertices, faces, process=False).export(path)
    return path


def _run(system, integ, dt, duration, fps=30.0):
    sim = Simulation(system, integ, dt, duration, fps)
    rec = MemoryRecorder(sim.system, {}, {})
    result = sim.run(rec, progress=False)
    return rec.trajectory(), sim, result


# ---- mesh winding ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("integ", ["symplectic_euler", "rk4", "backward_euler"])
def test_a_cube_with_two_flipped_sides_is_repaired_and_stops_a_fast_particle(integ, tmp_path):
    """The file's winding disagrees (the winding number reads the whole cube as outside); after the repair a
    1000 m/s particle stops at the near face at every step, as at the thin wall of tests/test_contact.py."""
    import trimesh
    path = _cube(tmp_path)
    assert not trimesh.load(path, force="mesh", process=True).is_winding_consistent
    with pytest.warns(MeshWarning, match=r"repaired: 4 of 12 triangles were flipped"):
        cube = Mesh(path, restitution=0.3)
    phi, _ = cube.distance(np.array([[1.5, 0.0, 0.0], [1.1, 0.4, -0.4], [0.9, 0.0, 0.0]]), 0.0)
    np.testing.assert_allclose(phi, [-0.5, -0.1, 0.1], atol=1e-12)
    s = inertia.System(3)
    s.add_particles([[0.0, 0.3, 0.1]], [[1000.0, 0.0, 3.0]], mass=1.0)
    s.add_force(inertia.Gravity())
    s.add_collider(cube)
    traj, _, _ = _run(s, integ, 1e-2, 0.2, fps=100)
    assert np.all(traj.x[:, 0, 0] <= 1.0 + 1e-9)
    assert (traj.contacts["kind"] == COLLISION).sum() >= 1
    assert traj.x[-1, 0, 0] < 0.5  # it came back


def test_inertia_check_and_run_report_the_repair_and_the_start_inside(tmp_path, capsys):
    _cube(tmp_path, center=(1.0, 0.0, 0.0), side=0.2)
    scene = tmp_path / "cube.toml"
    scene.write_text(SCENE)
    assert cli.main(["check", str(scene)]) == cli.EXIT_OK
    out, err = capsys.readouterr()
    assert "cube: ok" in out
    assert "inertia: warning: mesh " in err and "cube.obj" in err and "repaired: 4 of 12 triangles" in err
    assert cli.main(["run", str(scene), "-q", "--no-movie", "--no-preview", "-o", str(tmp_path / "out")]) \
        == cli.EXIT_OK
    _, err = capsys.readouterr()  # (the repair's warning, the same as check's, Python shows once a process)
    assert "inertia: warning: particle 1: inside collider 0 (mesh) at the start (up to 0.1 m" in err


def test_consistent_meshes_load_without_a_warning_and_inside_out_ones_are_turned(tmp_path):
    import trimesh
    box = trimesh.creation.box([1.0, 1.0, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error", MeshWarning)
        for faces in (box.faces, box.faces[:, ::-1]):
            phi, _ = Mesh(vertices=box.vertices, faces=faces).distance(np.array([[0.0, 0.0, 0.0]]), 0.0)
            assert phi[0] == pytest.approx(-0.5)


def test_each_body_of_a_mesh_is_repaired_on_its_own(tmp_path):
    """A good cube and, 3 m away, a cube with two sides flipped, in one mesh: both solid after the repair."""
    import trimesh
    good = trimesh.creation.box([1.0, 1.0, 1.0])
    bad = trimesh.load(_cube(tmp_path, center=(3.0, 0.0, 0.0)), force="mesh", process=True)
    bodies = trimesh.util.concatenate([good, bad])
    with pytest.warns(MeshWarning, match="4 of 24"):
        mesh = Mesh(vertices=bodies.vertices, faces=bodies.faces)
    phi, _ = mesh.distance(np.array([[0.0, 0.0, 0.0], [3.0, 0.2, 0.0], [1.5, 0.0, 0.0]]), 0.0)
    np.testing.assert_allclose(phi, [-0.5, -0.3, 1.0], atol=1e-12)


def test_a_one_sided_closed_mesh_is_refused_with_the_reason():
    """A closed Klein bottle (figure-8 immersion): every edge has two faces, but no winding agrees."""
    nu, nv = 24, 12
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    u, v = 2 * np.pi * i / nu, 2 * np.pi * (j + 0.5) / nv  # v off 0 and pi, where the immersion crosses itself
    w = 2.0 + np.cos(u / 2) * np.sin(v) - np.sin(u / 2) * np.sin(2 * v)
    vertices = np.stack([w * np.cos(u), w * np.sin(u), np.sin(u / 2) * np.sin(v) + np.cos(u / 2) * np.sin(2 * v)],
                        axis=-1).reshape(-1, 3)

    def vertex(a, b):  # going once round in u comes back with v reversed
        b %= nv
        return nv - 1 - b if a == nu else a * nv + b

    faces = []
    for a in range(nu):
        for b in range(nv):
            q = (vertex(a, b), vertex(a + 1, b), vertex(a + 1, b + 1), vertex(a, b + 1))
            faces += [(q[0], q[1], q[2]), (q[0], q[2], q[3])]
    with pytest.raises(inertia.SceneError, match="one-sided") as err:
        Mesh(vertices=vertices, faces=np.array(faces))
    assert err.value.key == "path"


# ---- particles that start inside -------------------------------------------------------------------------
def test_particles_starting_inside_are_named_with_their_collider():
    s = inertia.System(3)
    inside = [[0.5, 0.3 + 0.01 * k, 0.5] for k in range(1, 13)]  # pushed up onto the top, they rest there
    # a pinned particle inside (the last) is not moved, so not named
    s.add_particles(inside + [[3.0, 0.5, 0.0], [0.5, 0.31, 0.5]], mass=1.0, pinned=[13])
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], detection="none"))
    s.add_collider(Sphere([0.5, 0.3, 0.5], 0.2, name="ball"))
    s.add_force(inertia.Gravity())
    sim = Simulation(s, "symplectic_euler", 1e-3, 0.1, 30)
    with pytest.warns(ContactWarning) as record:
        sim.run(MemoryRecorder(sim.system, {}, {}), progress=False)
    messages = [str(w.message) for w in record if w.category is ContactWarning]
    assert messages == ["particles 0, 1, 2, 3, 4, ... (12 in all): inside collider 1 (sphere 'ball') at the start "
                        "(up to 0.19 m within its surface); the first step moves them onto that surface"]
    with pytest.warns(ContactWarning):  # check_start starts the run's warnings afresh
        assert sim.contact_stage.check_start(sim.system.initial_state()) == messages


def test_particles_within_the_thickness_are_named_and_those_outside_are_not():
    s = inertia.System(2)
    s.add_particles([[0.0, 0.005], [1.0, 0.02]], mass=1.0)
    s.add_collider(Plane([0, 0], [0, 1], thickness=0.01))
    stage = Simulation(s, "symplectic_euler", 1e-3, 0.1, 30).contact_stage
    with pytest.warns(ContactWarning, match=r"^particle 0: inside collider 0 \(plane\) at the start \(up to 0.005 m"
                                            r" within its surface offset by its thickness 0.01\)"):
        assert len(stage.check_start(s.initial_state())) == 1


# ---- impacts beyond MAX_PASSES -------------------------------------------------------------------------
def _slot():
    """Two particles bouncing elastically at 100 m/s in a 1 cm slot between two lines: about 100 impacts per
    step of 0.01 s."""
    s = inertia.System(2)
    s.add_particles([[0.0, 0.005], [0.1, 0.004]], [[1.0, 100.0], [0.0, -80.0]], mass=1.0)
    s.add_collider(Plane([0, 0], [0, 1], restitution=1.0))
    s.add_collider(Plane([0, 0.01], [0, -1], restitution=1.0, name="lid"))
    return s


def test_unresolved_impacts_warn_once_per_run_per_collider():
    sim = Simulation(_slot(), "symplectic_euler", 0.01, 0.2, 50)
    for _ in range(2):  # once per run: the second run warns again
        with warnings.catch_warnings(record=True) as record:
            warnings.simplefilter("always")
            result = sim.run(MemoryRecorder(sim.system, {}, {}), progress=False)
        messages = [str(w.message) for w in record if w.category is ContactWarning]
        assert len(messages) == 2  # one per collider although every step has them
        assert all(f"still in flight after {MAX_PASSES} impacts or grazing searches in the step ending at "
                   f"t = 0.01 s ({MAX_PASSES} impacts, 0 searches" in m for m in messages)
        assert {m.split(":")[0] for m in messages} == {"particle 0", "particle 1"}
        assert any("the last at collider 0 (plane))." in m for m in messages)
        assert any("the last at collider 1 (plane 'lid'))." in m for m in messages)
    assert result.contact["unresolved_impacts"] > 2 * len(messages)
    # the interference test kept them in the slot
    assert np.all((result.state.x[:, 1] >= 0.0) & (result.state.x[:, 1] <= 0.01))


def test_a_particle_grazing_a_sphere_is_told_apart_from_one_with_many_impacts():
    """Pushed out at a sphere's equator, a particle falls along the surface: the searches for its time of
    impact are cut short (split_paths), and the warning says so."""
    s = inertia.System(3)
    s.add_particles([[0.51, 0.3, 0.5]], mass=1.0)
    s.add_collider(Sphere([0.5, 0.3, 0.5], 0.2))
    s.add_force(inertia.Gravity())
    with pytest.warns(ContactWarning) as record:
        _, _, result = _run(s, "symplectic_euler", 1e-3, 0.01, 1000)
    grazing = [str(w.message) for w in record if "still in flight" in str(w.message)]
    assert len(grazing) == 1 and f"(0 impacts, {MAX_PASSES} searches for the time of impact cut short" in grazing[0]
    assert result.contact["split_paths"] >= MAX_PASSES


def test_a_scene_without_trouble_gives_no_contact_warning():
    s = inertia.System(3)
    s.add_particles([[0.0, 1.0, 0.0]], mass=1.0)
    s.add_force(inertia.Gravity())
    s.add_collider(Plane([0, 0, 0], [0, 1, 0], restitution=0.5))
    with warnings.catch_warnings():
        warnings.simplefilter("error", ContactWarning)
        _run(s, "rk4", 1e-3, 1.5)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("eps, fps, duration, apexes", [
    (0.0, 8, 1.5, {}),                          # lands at t = 0.5 s, the end of the 4th step of 1/8 s, and stays
    (0.5, 8, 1.0, {6: 1}),                      # bounces to eps^2 h0 at t = 0.75 s, lands again at a step end
    (0.25, 32, 0.8, {20: 1, 25: 2}),            # steps of 1/32 s: bounces at t = 0.5 and 0.75 s, step ends
])
def test_a_particle_landing_on_a_box_face_exactly_at_a_step_end_is_no_warning_and_rests_there(
        dim, eps, fps, duration, apexes):
    """Free fall (g = 8 m/s^2, exact under RK4) from 1 m above the offset top face of a box of thickness 0.1 (its
    time of impact found by conservative advancement) lands on the face exactly at a step's end. The impact is
    found where it is (the search looks at the path's end, so a bounce is not lost to contact in the next step),
    and the sliver of the step left after an impact found within round-off of its end is no grazing search: no
    ContactWarning, no search cut short. Frame k's apex (k: number of bounces) is eps^(2 k) h0 above the face;
    without restitution the particle rests on the face from the landing on."""
    face, h0, g = 1.1, 1.0, 8.0
    s = inertia.System(dim)
    x0 = np.zeros(dim)
    x0[1] = face + h0
    s.add_particles([x0], mass=1.0)
    s.add_force(inertia.Gravity([0.0, -g] + [0.0] * (dim - 2)))
    s.add_collider(Box(np.zeros(dim), np.ones(dim), restitution=eps, friction=0.3, thickness=0.1))
    with warnings.catch_warnings():
        warnings.simplefilter("error", ContactWarning)
        traj, _, result = _run(s, "rk4", 0.125, duration, fps=fps)
    y = traj.x[:, 0, 1]
    assert result.contact["unresolved_impacts"] == 0 and result.contact["split_paths"] == 0
    landed = int(0.5 * fps)
    assert y[landed] == pytest.approx(face, abs=1e-12) and np.all(y >= face - 1e-12)
    for frame, bounces in apexes.items():
        assert y[frame] == pytest.approx(face + eps ** (2 * bounces) * h0, abs=1e-12), frame
    if eps == 0.0:
        np.testing.assert_allclose(y[landed:], face, atol=1e-12)
        assert np.all(np.abs(traj.v[landed:]) < 1e-12)
