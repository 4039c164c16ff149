"""Movies, plots, the browser viewer (checked in a real headless Chromium) and the exports, read back."""
import csv
import json
import shutil
import subprocess

import numpy as np
import pytest

import inertia
from inertia.cli import main
from inertia.scene import builtin_scenes

BUILTINS = sorted(builtin_scenes())
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """One short run of every built-in scene, written by the CLI (movie included)."""
    out = {}
    for name in BUILTINS:
        folder = tmp_path_factory.mktemp(name)
        assert main(["run", name, "-o", str(folder), "--duration", "0.2", "-q", "--no-preview"]) == 0
        out[name] = folder
    return out


def _frames_and_size(path):
    import imageio_ffmpeg
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    frames = [np.frombuffer(f, np.uint8).reshape(meta["size"][1], meta["size"][0], 3) for f in reader]
    return frames, meta


@pytest.mark.parametrize("name", BUILTINS)
def test_run_writes_a_movie_that_decodes(name, runs):
    traj = inertia.read_trajectory(runs[name] / "trajectory.h5")
    frames, meta = _frames_and_size(runs[name] / "movie.mp4")
    assert meta["codec"].startswith("h264")
    assert len(frames) == traj.frames and tuple(meta["size"]) == (960, 720)
    # the picture shows the particles (blue dots) or the cloth (red), and it moves
    drawn = [np.sum(np.abs(frames[-1].astype(int) - c).sum(axis=2) < 60) for c in ([31, 119, 180], [217, 83, 79])]
    assert max(drawn) > 50
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).max() > 50


def test_render_gif_with_fps_and_size(runs, tmp_path):
    from PIL import Image
    traj_file = runs["drape"] / "trajectory.h5"
    out = tmp_path / "m.gif"
    assert main(["render", str(traj_file), "-o", str(out), "--fps", "20", "--size", "320x240"]) == 0
    img = Image.open(out)
    assert img.size == (320, 240)
    assert img.n_frames == 5  # t = 0 .. 0.2 s at 20 fps
    assert img.info["duration"] == 50


@pytest.mark.parametrize("name", BUILTINS)
@pytest.mark.parametrize("what", ["energy", "paths"])
def test_plot_every_scene(name, what, runs, tmp_path):
    out = tmp_path / f"{what}.png"
    assert main(["plot", str(runs[name] / "trajectory.h5"), "--what", what, "-o", str(out)]) == 0
    from PIL import Image
    assert Image.open(out).size == (900, 560)


@pytest.mark.parametrize("name", ["p.xyz", "plot"])
def test_a_plot_file_of_no_image_format_is_refused_before_drawing(name, runs, tmp_path, capsys):
    """matplotlib's formats come from the suffix: another suffix, or none, is a clear error, not a traceback."""
    assert main(["plot", str(runs["rope"] / "trajectory.h5"), "-o", str(tmp_path / name)]) == 2
    assert "image format" in capsys.readouterr().err and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("fps", ["0", "-1", "nan", "inf"])
def test_render_refuses_an_fps_that_is_not_a_positive_number(fps, runs, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["render", str(runs["rope"] / "trajectory.h5"), "-o", str(tmp_path / "m.gif"), "--fps", fps])
    assert exit_.value.code == 2 and "--fps" in capsys.readouterr().err and list(tmp_path.iterdir()) == []
    with pytest.raises(inertia.InertiaError, match="fps"):
        from inertia.output.movie import render
        render(inertia.read_trajectory(runs["rope"] / "trajectory.h5"), tmp_path / "m.gif", fps=float(fps))


def test_contact_plot_needs_colliders(runs, tmp_path, capsys):
    assert main(["plot", str(runs["drape"] / "trajectory.h5"), "--what", "contacts", "-o",
                 str(tmp_path / "c.png")]) == 0
    assert main(["plot", str(runs["rope"] / "trajectory.h5"), "--what", "contacts", "-o",
                 str(tmp_path / "d.png")]) == 2
    assert "no contact records" in capsys.readouterr().err


# ---- exports, read back by the tools they are for -------------------------------------------------------
@pytest.mark.parametrize("name", BUILTINS)
def test_usd_positions_at_every_time_sample(name, runs, tmp_path):
    pxr = pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom
    traj = inertia.read_trajectory(runs[name] / "trajectory.h5")
    path = tmp_path / "run.usda"
    assert main(["export", str(runs[name] / "trajectory.h5"), "--format", "usd", "-o", str(path)]) == 0
    stage = Usd.Stage.Open(str(path))
    assert stage.GetTimeCodesPerSecond() == traj.settings["fps"]
    assert stage.GetEndTimeCode() == traj.frames - 1
    pts = UsdGeom.Points(stage.GetPrimAtPath("/Run/particles"))
    times = pts.GetPointsAttr().GetTimeSamples()
    assert times == list(range(traj.frames))
    d = traj.dim
    for k in times:
        f32 = np.array(pts.GetPointsAttr().Get(k))[:, :d]
        np.testing.assert_allclose(f32, traj.x[int(k)], rtol=2 ** -23, atol=1e-7)  # float storage
        f64 = np.array(pts.GetPrim().GetAttribute("primvars:inertia:positions").Get(k))[:, :d]
        assert np.abs(f64 - traj.x[int(k)]).max() <= 1e-12
    if len(traj.springs) and not traj.scene.get("grid"):
        curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Run/springs"))
        assert len(curves.GetCurveVertexCountsAttr().Get()) == len(traj.springs)
    if traj.scene.get("grid"):
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Run/cloth"))
        res = traj.scene["grid"][0]["resolution"]
        assert len(mesh.GetFaceVertexCountsAttr().Get()) == (res[0] - 1) * (res[1] - 1)


@pytest.mark.parametrize("name", BUILTINS)
def test_vtk_and_ply_read_back_with_meshio(name, runs, tmp_path):
    import meshio
    traj = inertia.read_trajectory(runs[name] / "trajectory.h5")
    h5 = str(runs[name] / "trajectory.h5")
    assert main(["export", h5, "--format", "vtk", "-o", str(tmp_path / "vtk")]) == 0
    assert main(["export", h5, "--format", "ply", "-o", str(tmp_path / "ply")]) == 0
    pvd = (tmp_path / "vtk" / "series.pvd").read_text()
    import xml.etree.ElementTree as ET
    sets = ET.fromstring(pvd).find("Collection").findall("DataSet")
    assert [float(s.get("timestep")) for s in sets] == traj.t.tolist()
    for k, entry in enumerate(sets):
        m = meshio.read(tmp_path / "vtk" / entry.get("file"))
        np.testing.assert_array_equal(m.points[:, :traj.dim], traj.x[k])
        np.testing.assert_array_equal(m.point_data["velocity"][:, :traj.dim], traj.v[k])
        p = meshio.read(tmp_path / "ply" / f"frame_{k:05d}.ply")
        np.testing.assert_array_equal(p.points[:, :traj.dim], traj.x[k])
    assert len(list((tmp_path / "ply").glob("*.ply"))) == traj.frames


@pytest.mark.parametrize("name", BUILTINS)
def test_csv_has_one_row_per_particle_per_frame(name, runs, tmp_path):
    traj = inertia.read_trajectory(runs[name] / "trajectory.h5")
    out = tmp_path / "run.csv"
    assert main(["export", str(runs[name] / "trajectory.h5"), "--format", "csv", "-o", str(out)]) == 0
    rows = list(csv.reader(out.open()))
    axes = "xyz"[:traj.dim]
    assert rows[0] == ["frame", "t", "particle", *axes, *(f"v{a}" for a in axes)]
    assert len(rows) - 1 == traj.frames * traj.x.shape[1]
    last = rows[-1]
    assert float(last[3]) == traj.x[-1, -1, 0] and int(last[2]) == traj.x.shape[1] - 1


def test_export_never_deletes_a_folder_of_other_files(runs, tmp_path, capsys):
    keep = tmp_path / "mine"
    keep.mkdir()
    (keep / "notes.txt").write_text("precious")
    assert main(["export", str(runs["rope"] / "trajectory.h5"), "--format", "vtk", "-o", str(keep)]) == 2
    assert (keep / "notes.txt").read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]  # no temporary folder left behind
    assert "other files" in capsys.readouterr().err


@pytest.mark.parametrize("command", [["render"], ["plot"], ["view"], ["export", "--format", "csv", "-o", "x.csv"]])
def test_missing_or_corrupt_trajectory_is_bad_input(command, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main([command[0], str(tmp_path / "none.h5")] + command[1:]) == 2
    assert "no such trajectory file" in capsys.readouterr().err
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5 at all")
    assert main([command[0], str(bad)] + command[1:]) == 2
    assert "corrupt" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()


# ---- the browser viewer ------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", BUILTINS)
def test_view_writes_a_self_contained_page(name, runs, tmp_path):
    out = tmp_path / "view.html"
    assert main(["view", str(runs[name] / "trajectory.h5"), "-o", str(out)]) == 0
    text = out.read_text()
    import re
    assert not re.search(r"<script[^>]*\ssrc=", text)  # every script inline (the page loads nothing)
    assert not re.search(r"<link[^>]*\shref=\"http", text)
    assert "inertiaViewer(" in text and "frame=" in text


def test_large_runs_are_decimated_with_a_visible_note():
    from inertia.output.viewer import html, page_data
    traj = inertia.run("nbody", duration=0.5)
    budget = traj.x.shape[1] * 3 * 3
    data = page_data(traj, budget=budget)
    assert "decimated" in data["note"] and "decimated for the browser" in html(traj, budget)
    assert 1 < len(data["t"]) < traj.frames


def _page_requests(netlog: str) -> set:
    """http(s)/ws URLs the page asked for (the browser's own background requests carry no page origin)."""
    log = json.loads(netlog)
    start = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    out = set()
    for e in log["events"]:
        p = e.get("params", {})
        if e["type"] == start and p.get("initiator") != "not an origin" \
                and p.get("url", "").startswith(("http:", "https:", "ws:", "wss:")):
            out.add(p["url"])
    return out


def _screenshot(html, png, frame, tmp_path):
    netlog = tmp_path / f"net{frame}.json"
    subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                    "--window-size=900,700", "--virtual-time-budget=5000", f"--log-net-log={netlog}",
                    f"--screenshot={png}", f"file://{html}#frame={frame}"],
                   check=True, capture_output=True, timeout=120)
    from PIL import Image
    return np.asarray(Image.open(png).convert("RGB")).astype(int), netlog.read_text()


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (installed by .ci/run)")
def test_viewer_in_headless_chromium_draws_particles_and_follows_the_slider(runs, tmp_path):
    """The rope (2-D, fixed axes): every particle's projected pixel is drawn in the particle colour; showing
    another frame changes the picture; the page asks for nothing over the network."""
    from inertia.output.drawing import Scenery
    from inertia.output.viewer import to_pixels
    traj = inertia.read_trajectory(runs["rope"] / "trajectory.h5")
    html = tmp_path / "view.html"
    assert main(["view", str(runs["rope"] / "trajectory.h5"), "-o", str(html)]) == 0
    lo, hi = Scenery(traj).bounds()
    shots = {}
    for k in (0, traj.frames - 1):
        img, net = _screenshot(html, tmp_path / f"shot{k}.png", k, tmp_path)
        shots[k] = img
        for col, row in to_pixels(traj.x[k], lo, hi).round().astype(int):
            patch = img[row - 2:row + 3, col - 2:col + 3].reshape(-1, 3)
            # the particle blue (#1f77b4 = 31, 119, 180), not the white background
            assert np.any(np.abs(patch - [31, 119, 180]).sum(axis=1) < 60), (k, col, row)
        assert _page_requests(net) == set()
    # the request check sees a page that does load something
    probe = tmp_path / "probe.html"
    probe.write_text('<html><body><script src="http://inertia-probe.invalid/x.js"></script></body></html>')
    _, net = _screenshot(probe, tmp_path / "probe.png", 0, tmp_path)
    assert _page_requests(net) == {"http://inertia-probe.invalid/x.js"}
    changed = np.any(shots[0] != shots[traj.frames - 1], axis=2)
    assert changed.mean() > 0.002
    # 3-D: the drape page renders (WebGL through software) and its last frame differs from its first
    html3 = tmp_path / "drape.html"
    assert main(["view", str(runs["drape"] / "trajectory.h5"), "-o", str(html3)]) == 0
    a, _ = _screenshot(html3, tmp_path / "d0.png", 0, tmp_path)
    b, _ = _screenshot(html3, tmp_path / "d1.png", 6, tmp_path)
    assert np.mean(np.any(a < 200, axis=2)) > 0.02
    assert np.any(a != b, axis=2).mean() > 0.002


# ---- Jupyter ---------------------------------------------------------------------------------------------------
def test_trajectory_shows_itself_in_a_notebook_and_animates():
    traj = inertia.run("rope", duration=0.1)
    page = traj._repr_html_()
    assert "inertiaViewer(" in page and "<html" not in page
    anim = traj.animate(size=(320, 240))
    from matplotlib.animation import FuncAnimation
    assert isinstance(anim, FuncAnimation)
    assert "<img" in anim.to_jshtml(default_mode="once")


# ---- what the movie and the preview draw ----------------------------------------------------------------------
def _planar_run(frames=41):
    """A particle circling in the plane z = 0 one metre above a ground plane (a planar run in 3-D)."""
    from inertia.trajectory import Trajectory
    t = np.linspace(0.0, 2 * np.pi, frames)
    x = np.zeros((frames, 1, 3))
    x[:, 0, 0], x[:, 0, 1] = 2.0 * np.cos(t), 2.0 + 0.5 * np.sin(t)  # an ellipse 4 m wide, 1 m high
    return Trajectory(t=t, x=x, v=np.zeros_like(x), kinetic=np.ones(frames), potential=np.zeros(frames),
                      mass=np.ones(1), pinned=np.zeros(1, bool), springs=np.zeros((0, 2), np.int64),
                      colliders=[{"type": "ground"}])


def test_a_planar_3d_run_gets_a_box_of_sensible_aspect_and_a_square_on_camera():
    from inertia.output.drawing import MIN_ASPECT, Scenery
    scenery = Scenery(_planar_run())
    lo, hi = scenery.bounds(pad=0.0)
    size = hi - lo
    assert size.min() >= MIN_ASPECT * size.max() - 1e-12  # the flat z side is widened, not 1e-3 thin
    assert np.allclose(size[[0, 2]], [4.0, 1.0])  # x as drawn; z widened to a quarter of it
    assert lo[1] == 0.0 and hi[1] == 2.5  # y reaches down to the ground 1.5 m below the lowest point
    assert abs(0.5 * (lo[2] + hi[2])) < 1e-12  # centred on the plane of the motion
    assert scenery.flat().tolist() == [False, False, True]
    elev, azim = scenery.view()
    assert elev < 30 and -90 < azim < -60  # looking along z, onto the plane of the motion, from slightly above


def test_the_ground_is_cut_to_the_bounds():
    from inertia.output.drawing import Scenery
    scenery = Scenery(_planar_run())
    lo, hi = scenery.bounds()
    [(verts, faces)] = scenery.collider_surfaces(0.0)
    assert np.all(verts[np.unique(faces)] >= lo - 1e-12) and np.all(verts[np.unique(faces)] <= hi + 1e-12)
    # the part of the plane y = 0 inside the box: the whole floor of the box, nothing more
    tri = verts[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    assert np.all(np.abs(verts[:, 1]) < 1e-12)
    assert area == pytest.approx((hi[0] - lo[0]) * (hi[2] - lo[2]), rel=1e-9)


def test_clip_polygon_keeps_the_part_inside_the_box():
    from inertia.output.drawing import clip_polygon, clip_triangles
    square = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    part = clip_polygon(square, np.array([0.0, -5.0]), np.array([5.0, 0.5]))
    assert sorted(map(tuple, part.round(12).tolist())) == [(0.0, -1.0), (0.0, 0.5), (1.0, -1.0), (1.0, 0.5)]
    assert len(clip_polygon(square, np.array([2.0, 2.0]), np.array([3.0, 3.0]))) == 0
    # a triangle inside stays as it is; one across the box becomes the triangles of its inside part
    verts = np.array([[0.1, 0.1, 0.0], [0.5, 0.1, 0.0], [0.1, 0.5, 0.0], [2.0, 0.1, 0.0]])
    v, f = clip_triangles(verts, np.array([[0, 1, 2], [0, 3, 2]]), np.zeros(3) - 1, np.ones(3))
    assert len(f) >= 2 and np.all(v[f.ravel()] <= 1.0 + 1e-12)


def test_trails_follow_every_particle_of_a_small_run_and_the_corners_of_a_cloth():
    from inertia.output.preview import trail_particles
    few = inertia.run("rope", duration=0.05)  # 30 particles, one pinned
    assert len(trail_particles(few, few=40)) == 29  # every particle that moves, not the pinned one
    cloth = inertia.run({"grid": [{"name": "c", "origin": [0, 1, 0], "size": 1.0, "resolution": 10,
                                   "mass": 0.1}], "forces": [{"type": "gravity"}], "run": {"duration": 0.05}})
    chosen = sorted(trail_particles(cloth, most=4).tolist())
    assert chosen == [0, 9, 90, 99]  # the four corners of the 10 x 10 grid


def test_the_preview_shows_the_frame_of_most_motion_and_the_end():
    from inertia.output.preview import key_frames
    traj = inertia.run("rope", duration=1.0)
    (k, label), (last, end) = key_frames(traj)
    assert label == "most motion" and 0 < k < last == traj.frames - 1 and end == "end"
    assert traj.kinetic[k] >= 0.99 * traj.kinetic.max()


def _preview_of(traj, tmp_path):
    from PIL import Image
    from inertia.output.preview import write_preview
    write_preview(traj, tmp_path / "preview.png", title="a run")
    return Image.open(tmp_path / "preview.png").convert("RGB")


def _pixels_near(img, colour, tol=60):
    return np.abs(img[:, :, :3].astype(int) - colour).sum(axis=2) < tol


def test_preview_draws_colliders_and_trails(runs, tmp_path):
    from inertia.output.movie import TRAIL_COLOURS
    from inertia.output.preview import SIZE
    img = np.asarray(_preview_of(inertia.read_trajectory(runs["drape"] / "trajectory.h5"), tmp_path))
    assert img.shape[:2] == (SIZE[1], SIZE[0])
    panels = img[:, : int(0.64 * SIZE[0])]  # the two frames, left of the energy plot
    assert _pixels_near(panels, [217, 83, 79], 80).sum() > 500  # the cloth
    grey = np.abs(panels.astype(int) - [225, 228, 231]).sum(axis=2) < 25  # translucent collider grey on white
    assert grey.sum() > 2000
    rope = np.asarray(_preview_of(inertia.run("rope", duration=1.0), tmp_path))[:, : int(0.64 * SIZE[0])]
    for colour in TRAIL_COLOURS[:5]:  # five paths spread over the rope, each in its colour (alpha 0.9 on white)
        drawn = [0.9 * int(colour[i:i + 2], 16) + 0.1 * 255 for i in (1, 3, 5)]
        assert _pixels_near(rope, drawn, 40).sum() > 30, colour


def test_a_diverged_run_says_so_on_its_preview(tmp_path):
    from PIL import Image
    from inertia.output.preview import DIVERGED_RED, key_frames
    out = tmp_path / "div"
    assert main(["run", "cloth", "--integrator", "forward_euler", "--dt", "0.01", "-o", str(out), "-q",
                 "--no-movie"]) == 3
    traj = inertia.read_trajectory(out / "trajectory.h5")
    assert traj.summary["diverged"]
    assert key_frames(traj)[-1] == (traj.frames - 1, "last frame before divergence")
    img = np.asarray(Image.open(out / "preview.png").convert("RGB"))
    red = [int(DIVERGED_RED[i:i + 2], 16) for i in (1, 3, 5)]
    assert _pixels_near(img[:60], red, 40).sum() > 200  # the red DIVERGED header
    assert not _pixels_near(np.asarray(_preview_of(inertia.run("rope", duration=0.1), tmp_path))[:60], red, 40).any()
