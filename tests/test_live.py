"""inertia live: the stepping session without a browser (a clock the test moves), then the Viser app in Debian's
headless chromium driven by Playwright (WebGL through SwiftShader)."""
from __future__ import annotations

import math
import shutil
import socket
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import inertia
from inertia.cli import main
from inertia.errors import DivergenceError, SceneError
from inertia.liveapp import LiveSession
from inertia.simulation import StabilityWarning

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


class Clock:
    """A wall clock the test moves by hand."""

    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _rope(**run) -> dict:
    """A short rope pinned at one end: quick to step, with springs for the stability limits."""
    return {"name": "rope", "run": {"integrator": "staggered_symplectic_euler", "dt": 1e-3, "fps": 30, **run},
            "chain": [{"name": "rope", "start": [0.0, 1.0, 0.0], "end": [1.0, 1.0, 0.0], "count": 10,
                       "mass": 0.1, "stiffness": 200.0, "damping": 0.01, "pinned": [0]}],
            "forces": [{"type": "gravity"}, {"type": "drag", "D": 0.05, "mass_proportional": True}]}


# ---- the session, no browser ----------------------------------------------------------------------------------
def test_simulated_time_follows_the_wall_clock_and_a_slow_run_says_how_far_behind_it_is():
    clock = Clock()
    s = LiveSession(_rope(), clock=clock)
    s.play()
    clock.now = 0.5
    s.tick(budget_s=math.inf)
    assert s.state.t == pytest.approx(0.5, abs=1.0 / 30)
    assert s.lag_s < 1.0 / 30 and s.behind_s == 0.0
    clock.now = 0.5 + 1e-3  # not a frame later: nothing steps

    before = s.state.t
    s.tick(budget_s=math.inf)
    assert s.state.t == before

    class Slow(Clock):  # every reading of the clock is 0.2 s later: stepping cannot keep up
        def __call__(self):
            self.now += 0.2
            return self.now

    slow = Slow()
    s = LiveSession(_rope(), clock=slow)
    s.play()
    for _ in range(10):
        s.tick(budget_s=0.1)
    assert s.behind_s + s.lag_s > 0.5  # the page shows this, never a silent slow motion
    assert s.state.t < slow.now * 0.5
    s.pause()
    t = s.state.t
    s.tick()
    assert s.state.t == t  # paused: nothing steps


def test_switching_the_integrator_keeps_the_state_and_every_registered_method_steps():
    s = LiveSession(_rope())
    for _ in range(5):
        s.step()
    before = s.sim.stepper.synchronize(s.state)
    for name in s.integrators():
        params = {"beta": 0.3, "gamma": 0.6} if name == "newmark" else {}
        s.set_integrator(name, **params)
        now = s.sim.stepper.synchronize(s.state)
        assert now.t == before.t and np.array_equal(now.x, before.x), name
        assert s.integrator.name == name
    s.set_integrator("newmark", beta=0.3, gamma=0.6)
    assert s.integrator.params["beta"] == 0.3 and s.integrator.params["gamma"] == 0.6
    s.step()
    assert s.state.t > before.t and s.divergence is None
    with pytest.raises(SceneError, match="unknown integrator"):
        s.set_integrator("no_such_method")
    assert s.integrator.name == "newmark"


def test_dt_past_symplectic_eulers_limit_diverges_with_the_message_of_inertia_run_and_reset_recovers():
    s = LiveSession(_rope())
    s.set_integrator("symplectic_euler")
    limit = s.describe_limits()["dt_stable"]
    dt = 1.5 * limit
    s.set_dt(dt)
    s.play()
    for _ in range(300):
        s.step()
        if s.divergence:
            break
    assert s.divergence is not None and not s.playing
    with pytest.raises(DivergenceError) as exc, pytest.warns(StabilityWarning):
        inertia.run(_rope(integrator="symplectic_euler", dt=dt, duration=20.0))
    assert s.divergence == str(exc.value)
    assert "symplectic_euler (stable for omega h <= 2) needs dt <=" in s.divergence
    s.play()
    assert not s.playing  # a diverged run waits for reset
    s.reset()
    assert s.divergence is None and s.state.t == 0.0
    assert np.array_equal(s.state.x, s.system.x0)
    s.set_dt(0.5 * limit)
    for _ in range(30):
        s.step()
    assert s.divergence is None and s.state.t == pytest.approx(1.0)


def test_the_mouse_spring_pulls_the_grabbed_particle_to_the_pointer_and_lets_go_on_release():
    free, held = LiveSession(_rope()), LiveSession(_rope())
    i = 9  # the free end
    target = held.state.x[i] + np.array([0.0, 0.5, 0.0])
    held.set_mouse_k(50.0)
    held.grab(i, target)
    assert len(held.system.forces) == len(free.system.forces) + 1

    def mean_path(session, frames=30):  # the particle swings about where the springs balance: its mean
        path = []
        for _ in range(frames):
            session.step()
            path.append(session.state.x[i].copy())
        return np.mean(path, axis=0)

    pulled, hanging = mean_path(held), mean_path(free)
    assert np.linalg.norm(pulled - target) < 0.3 * np.linalg.norm(hanging - target)
    other = target + np.array([0.0, 0.0, 0.3])  # a swing: the rope hardly stretches
    held.move(other)
    moved = mean_path(held)
    assert abs(pulled[2]) < 0.02 and moved[2] > 0.6 * 0.3  # it followed the pointer sideways
    held.release()
    assert held.frame().grabbed is None
    for _ in range(2):
        held.step()
    held.grab(i, target)  # a new System: the drag let go two frames ago acts no more and is left out
    assert len(held.system.forces) == len(free.system.forces) + 1
    drags = [f for f in held.scene_data()["forces"] if f["type"] == "anchor"]
    assert [d["between"] for d in drags] == [[0.0, 60 / 30]]  # the scene repeats the drag let go, not this one


def test_pinning_holds_a_particle_where_it_is_and_unpinning_frees_it():
    s = LiveSession(_rope())
    for _ in range(10):
        s.step()
    here = s.state.x[5].copy()
    assert s.toggle_pin(5) is True
    for _ in range(10):
        s.step()
    assert np.array_equal(s.state.x[5], here) and s.system.pinned[5]
    assert s.data["chain"][0]["pinned"] == [0, {"index": 5, "at": here.tolist()}]
    assert s.toggle_pin(5) is False
    for _ in range(10):
        s.step()
    assert not np.array_equal(s.state.x[5], here)
    with pytest.raises(SceneError, match="cannot be pinned"):
        LiveSession("nbody").toggle_pin(0)


def test_a_parameter_change_rebuilds_the_force_and_a_bad_one_changes_nothing():
    s = LiveSession(_rope())
    s.step()
    s.set("forces[0].g", [0.0, -20.0, 0.0])
    gravity = next(f for f in s.system.forces if isinstance(f, inertia.Gravity))
    assert np.array_equal(gravity.g, [0.0, -20.0, 0.0])
    x = s.state.x.copy()
    with pytest.raises(SceneError, match="forces"):
        s.set("forces[1].D", -1.0)
    assert s.get("forces[1].D") == 0.05 and np.array_equal(s.state.x, x)
    with pytest.raises(SceneError, match="particles"):
        s.set("chain[0].count", 12)
    assert s.system.n == 10


def test_save_writes_a_scene_that_inertia_run_accepts_and_the_session_as_trajectory_h5(tmp_path):
    s = LiveSession(_rope())
    s.set("forces[1].D", 0.2)
    s.set_integrator("newmark", beta=0.3, gamma=0.6)
    s.set_dt(5e-4)
    for _ in range(12):
        s.step()
    scene, traj_path = s.save(tmp_path / "kept")
    loaded = inertia.load_scene(scene)
    assert loaded.data["forces"][1]["D"] == 0.2
    assert loaded.run["integrator"] == {"name": "newmark", "beta": 0.3, "gamma": 0.6, "preset": None} or \
        loaded.run["integrator"]["beta"] == 0.3
    assert loaded.run["dt"] == 5e-4
    traj = inertia.read_trajectory(traj_path)
    assert traj.frames == 13 and traj.t[-1] == pytest.approx(12 / 30)
    assert np.array_equal(traj.x[-1], s.state.x)
    assert main(["run", str(scene), "-o", str(tmp_path / "run"), "--duration", "0.1", "--no-movie",
                 "--no-preview", "--quiet"]) == 0


def test_a_saved_scene_finds_the_mesh_of_a_scene_in_another_folder(tmp_path):
    """scene.toml is written elsewhere than the scene it was tuned from: its mesh path names the same file."""
    import trimesh
    (tmp_path / "scene").mkdir()
    trimesh.creation.box([1.0, 1.0, 1.0]).export(tmp_path / "scene" / "cube.obj")
    (tmp_path / "scene" / "m.toml").write_text(
        'run = { dt = 1e-3, duration = 0.2, fps = 30 }\n[[particles]]\nname = "b"\nx = [[0.0, 1.0, 0.0]]\n'
        'mass = 1.0\n[[forces]]\ntype = "gravity"\n[[colliders]]\ntype = "mesh"\npath = "cube.obj"\n')
    s = LiveSession(tmp_path / "scene" / "m.toml")
    s.step()
    scene, _ = s.save(tmp_path / "kept")
    loaded = inertia.load_scene(scene)
    assert Path(loaded.data["colliders"][0]["path"]) == (tmp_path / "scene" / "cube.obj").resolve()


def test_a_saved_trajectory_records_the_settings_of_each_part_of_the_run_and_they_replay_it(tmp_path):
    """The integrator switched at frame 6 and dt changed at frame 12: trajectory.h5's settings list the three
    parts (from when, which method with which parameters, which dt) besides the settings at the end, and a
    session driven by that list alone repeats the recorded frames bit for bit."""
    s = LiveSession(_rope())
    for frames, change in ((6, lambda: s.set_integrator("newmark", beta=0.3, gamma=0.6)),
                           (6, lambda: s.set_dt(5e-4)), (6, None)):
        for _ in range(frames):
            s.step()
        if change:
            change()
    s.set("forces[1].D", 0.2)
    s.step()
    traj = inertia.read_trajectory(s.save(tmp_path / "kept")[1])
    newmark = {"beta": 0.3, "gamma": 0.6}
    assert traj.settings["segments"] == [
        {"t_start": 0.0, "integrator": "staggered_symplectic_euler", "integrator_params": {}, "dt": 1e-3},
        {"t_start": 6 / 30, "integrator": "newmark", "integrator_params": newmark, "dt": 1e-3},
        {"t_start": 12 / 30, "integrator": "newmark", "integrator_params": newmark, "dt": 5e-4}]
    assert traj.settings["changes"] == [{"t": 18 / 30, "key": "forces[1].D", "before": 0.05, "value": 0.2}]
    assert (traj.settings["integrator"], traj.settings["dt"]) == ("newmark", 5e-4)  # at the end
    replay = LiveSession(_rope())
    ends = [seg["t_start"] for seg in traj.settings["segments"][1:]] + [math.inf]
    for seg, end in zip(traj.settings["segments"], ends):
        if seg["integrator"] != replay.integrator.name:
            params = {k: v for k, v in seg["integrator_params"].items() if v is not None}
            replay.set_integrator(seg["integrator"], **params)
        if seg["dt"] != replay.dt:
            replay.set_dt(seg["dt"])
        while replay.state.t < min(end, traj.settings["changes"][0]["t"]) - 1e-9:
            replay.step()
    replay.set("forces[1].D", 0.2)
    replay.step()
    np.testing.assert_array_equal(np.array(replay.recorder.x), traj.x)


def test_a_saved_trajectory_records_where_and_when_a_particle_was_pinned_and_freed(tmp_path, monkeypatch):
    """A click pins particle 5 where it is at frame 10 and frees it at frame 20: the trajectory's settings say
    when, where and which (global and in its group), and the recorded frames hold it at that point between.
    Frames dropped past MAX_RECORDED take their part of the record with them."""
    s = LiveSession(_rope())
    for _ in range(10):
        s.step()
    here = s.state.x[5].copy()
    s.toggle_pin(5)
    for _ in range(10):
        s.step()
    s.toggle_pin(5)
    s.step()
    traj = inertia.read_trajectory(s.save(tmp_path / "kept")[1])
    assert traj.settings["pins"] == [
        {"t": 10 / 30, "particle": 5, "group": "rope", "index": 5, "x": here.tolist(), "pinned": True},
        {"t": 20 / 30, "particle": 5, "group": "rope", "index": 5, "x": here.tolist(), "pinned": False}]
    assert [(c["key"], c["before"], c["value"]) for c in traj.settings["changes"]] == [
        ("chain[0].pinned", [0], [0, {"index": 5, "at": here.tolist()}]),
        ("chain[0].pinned", [0, {"index": 5, "at": here.tolist()}], [0])]
    assert all(np.array_equal(traj.x[k, 5], here) for k in range(10, 21))
    monkeypatch.setattr("inertia.liveapp.session.MAX_RECORDED", 24)
    for _ in range(4):
        s.step()
    traj = inertia.read_trajectory(s.save(tmp_path / "later")[1])
    assert traj.t[0] > 10 / 30 and [p["pinned"] for p in traj.settings["pins"]] == [False]
    assert traj.settings["segments"][0]["t_start"] == 0.0  # the one in force from before the first frame


def test_a_saved_scene_holds_a_clicked_pin_where_the_particle_was_when_pinned(tmp_path):
    """Particle 5 of the rope pinned at frame 10: scene.toml pins it at that point (not at its initial position),
    so a run of the saved scene, and Reset, start with it there and hold it; the rope's springs keep their
    rest lengths from the layout. The scene's other pin stays as it was, and freeing the particle drops its
    point."""
    s = LiveSession(_rope())
    for _ in range(10):
        s.step()
    here = s.state.x[5].copy()
    s.toggle_pin(5)
    scene, _ = s.save(tmp_path / "kept")
    assert 'at = [' in scene.read_text()
    loaded = inertia.load_scene(scene)
    assert loaded.data["chain"][0]["pinned"] == [0, {"index": 5, "at": here.tolist()}]
    assert loaded.system.pinned[5] and np.array_equal(loaded.system.x0[5], here)
    assert np.array_equal(loaded.system.x0[0], [0.0, 1.0, 0.0])
    springs = next(f for f in loaded.system.forces if isinstance(f, inertia.Springs))
    np.testing.assert_allclose(springs.L[:9], 1.0 / 9)  # the layout's, not the stretched lengths
    traj = inertia.run(str(scene), duration=0.2)
    assert all(np.array_equal(x[5], here) for x in traj.x)
    assert not np.array_equal(traj.x[-1][4], traj.x[0][4])  # its neighbours move
    s.reset()
    assert np.array_equal(s.state.x[5], here) and s.system.pinned[5]
    assert s.toggle_pin(5) is False and s.data["chain"][0]["pinned"] == [0]
    with pytest.raises(SceneError, match=r"chain\[0\]\.pinned\[1\]\.at: must have 3 components"):
        inertia.load_scene({**_rope(), "chain": [{**_rope()["chain"][0], "pinned": [0, {"index": 5, "at": [1.0, 2.0]}]}]})


def test_the_command_prints_the_url_serves_the_page_and_stops_on_ctrl_c(tmp_path):
    pytest.importorskip("viser")
    import os
    import signal
    import subprocess
    import urllib.request
    port = _free_port()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, "-m", "inertia", "live", "rope", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    try:
        line = proc.stdout.readline()
        while line and "inertia live:" not in line:  # Viser's own banner comes first
            line = proc.stdout.readline()
        assert f"rope at http://localhost:{port}" in line
        with urllib.request.urlopen(f"http://localhost:{port}/", timeout=30) as page:
            assert b"<html" in page.read().lower()
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err


@pytest.mark.parametrize("name", sorted(inertia.builtin_scenes()))
def test_the_app_serves_and_steps_every_built_in_scene(name):
    pytest.importorskip("viser")
    app = inertia.live(name, port=_free_port())
    try:
        app.session.play()
        assert _wait(lambda: app.session.state.t > 0 and app.frames_sent > 2, 60)
        assert app.session.divergence is None and app.message == ""
    finally:
        app.stop()


@pytest.mark.parametrize("option, value, words", [("--port", "99999", "port 99999: expected a whole number"),
                                                   ("--port", "-1", "port -1: expected a whole number"),
                                                   ("--host", "999.1.1.1", "cannot serve on host '999.1.1.1'")])
def test_an_address_the_app_cannot_serve_on_is_exit_2(option, value, words, capsys):
    """Viser's server thread failed there with a traceback and left the command waiting for ever."""
    pytest.importorskip("viser")
    assert main(["live", "rope", option, value]) == 2
    assert words in capsys.readouterr().err


def test_without_viser_the_command_names_the_pip_command(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "viser", None)
    assert main(["live", "rope"]) == 2
    assert "pip install 'inertia[live]'" in capsys.readouterr().err


# ---- the page in a real browser -------------------------------------------------------------------------------
# WebGL through SwiftShader (no GPU); pages in the background keep drawing (two pages at once)
BROWSER_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--use-gl=angle", "--enable-unsafe-swiftshader",
                "--ignore-gpu-blocklist", "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
                "--disable-backgrounding-occluded-windows"]
VIEW = {"width": 1200, "height": 800}


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="module")
def served():
    if CHROMIUM is None:
        pytest.skip("needs Debian's chromium (installed by .ci/run)")
    pytest.importorskip("viser")
    sync_api = pytest.importorskip("playwright.sync_api")
    app = inertia.live("cloth", port=_free_port())
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=BROWSER_ARGS)
        try:
            yield app, browser
        finally:
            browser.close()
            app.stop()


def _open(app, browser):
    """A page of the app in a window of its own, once it shows the status line."""
    page = browser.new_context(viewport=VIEW).new_page()
    page.goto(app.url)
    assert _wait(lambda: _status(page).startswith("t = "), 60)
    return page


def _status(page) -> str:
    """The page's status line ("t = ... s, method, dt = ..."), or "" before it is drawn."""
    return page.evaluate("() => (document.body.innerText.match(/t = [^\\n]*/) || [''])[0]")


def _shown_t(page) -> float:
    """The simulated time the page's status line shows."""
    return float(_status(page).split("t = ")[1].split(" s")[0])


def _wait(predicate, timeout=30.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.1)
    return False


def _screen(app, page, point) -> tuple[float, float]:
    """The page pixel where the world ``point`` is drawn (the page's camera, as Viser reports it)."""
    cam = next(iter(app.server.get_clients().values())).camera
    w, x, y, z = cam.wxyz
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    pc = R.T @ (np.asarray(point, float) - cam.position)  # OpenCV camera axes: x right, y down, z forward
    f = 1.0 / (2.0 * math.tan(cam.fov / 2.0))
    box = page.locator("canvas").first.bounding_box()
    return (box["x"] + box["width"] * (0.5 + f / cam.aspect * pc[0] / pc[2]),
            box["y"] + box["height"] * (0.5 + f * pc[1] / pc[2]))


def _restart(app):
    app.session.reset()
    app.session.play()


def test_the_page_loads_and_frames_arrive(served):
    app, browser = served
    _restart(app)
    page = _open(app, browser)
    first = page.screenshot()
    t0 = _shown_t(page)
    assert _wait(lambda: _shown_t(page) > t0 + 0.3)
    assert page.screenshot() != first  # the cloth moved on the canvas
    assert f'<iframe src="{app.url}"' in app._repr_html_()  # what a Jupyter cell shows
    page.context.close()


def test_a_drag_on_a_particle_pulls_it_toward_the_pointer(served):
    app, browser = served
    _restart(app)
    page = _open(app, browser)
    time.sleep(1.0)
    app.session.pause()
    time.sleep(2.0)  # the page draws the paused state (software WebGL draws a few frames a second)
    x = app.session.frame().x
    i = int(np.argmin(np.linalg.norm(x - x.mean(axis=0), axis=1)))  # the middle of the cloth
    u, v = _screen(app, page, x[i])
    page.mouse.move(u, v)
    page.mouse.down()
    page.mouse.move(u + 80, v - 80, steps=8)  # up and to the right, the cloth standing still
    assert _wait(lambda: app.session.frame().grabbed is not None, 20)
    j = app.session.frame().grabbed
    assert np.linalg.norm(x[j] - x[i]) < 0.06  # the particle under the pointer, or its neighbour at most
    start = app.session.frame()
    gap0 = np.linalg.norm(start.x[j] - start.target)
    assert gap0 > 0.05
    app.session.play()
    time.sleep(1.5)
    now = app.session.frame()
    assert now.grabbed == j
    assert np.linalg.norm(now.x[j] - now.target) < 0.5 * gap0
    page.mouse.up()
    assert _wait(lambda: app.session.frame().grabbed is None, 20)
    drag = app.session.history.drags[-1]  # recorded, and in the scene the page keeps
    assert drag["particle"] == j and drag["t_release"] > drag["t_grab"]
    assert app.session.scene_data()["forces"][-1]["between"] == [drag["t_grab"], drag["t_release"]]
    page.context.close()


def test_a_shift_click_on_a_particle_pins_it_and_another_frees_it(served):
    app, browser = served
    app.session.reset()  # paused at the start: the cloth stands where the page draws it
    page = _open(app, browser)
    time.sleep(2.0)
    i = 210
    for pinned in (True, False):
        u, v = _screen(app, page, app.session.frame().x[i])
        page.keyboard.down("Shift")
        page.mouse.move(u, v)
        page.mouse.down()
        page.mouse.up()
        page.keyboard.up("Shift")
        assert _wait(lambda: bool(app.session.system.pinned[i]) == pinned, 20)
        assert app.session.system.pinned.sum() == 2 + pinned  # the scene's two corners and this one
    page.context.close()


def _choose(app, page, method: str) -> None:
    """Pick ``method`` in the page's integrator menu; returns once the session runs it."""
    page.get_by_label("method").click()
    page.get_by_role("option", name=method, exact=True).click()
    assert _wait(lambda: app.session.integrator.name == method, 20)


def test_switching_the_integrator_on_the_page_keeps_the_state(served):
    app, browser = served
    _restart(app)
    page = _open(app, browser)
    assert _wait(lambda: _shown_t(page) > 0.5)
    app.session.pause()
    before = app.session.frame()
    _choose(app, page, "rk4")
    after = app.session.frame()
    assert after.t == before.t > 0.5 and np.array_equal(after.x, before.x)  # continued, not restarted
    assert _wait(lambda: "rk4" in _status(page))
    page.get_by_role("button", name="Play").click()
    assert _wait(lambda: _shown_t(page) > before.t + 0.2)
    assert app.session.divergence is None
    page.context.close()


def test_dt_past_the_limit_shows_the_divergence_message_and_reset_recovers(served):
    app, browser = served
    _restart(app)
    page = _open(app, browser)
    _choose(app, page, "symplectic_euler")
    dt = 1.5 * app.session.describe_limits()["dt_stable"]
    box = page.get_by_label("dt (s)")
    box.fill(f"{dt:.6g}")
    box.press("Enter")
    assert _wait(lambda: app.session.divergence is not None, 60)
    message = page.get_by_text("diverged at step")
    message.first.wait_for(timeout=30000)
    assert "symplectic_euler (stable for omega h <= 2)" in message.first.inner_text()
    page.get_by_role("button", name="Reset").click()
    assert _wait(lambda: page.get_by_text("diverged at step").count() == 0, 30)
    assert app.session.divergence is None
    app.session.set_dt(2.5e-4)
    page.get_by_role("button", name="Play").click()
    assert _wait(lambda: _shown_t(page) > 0.2)
    page.context.close()


def test_a_page_opened_again_and_two_pages_at_once_show_the_one_running_simulation(served):
    app, browser = served
    _restart(app)
    page = _open(app, browser)
    assert _wait(lambda: _shown_t(page) > 0.5)
    t_closed = _shown_t(page)
    page.context.close()
    time.sleep(1.0)
    again, other = _open(app, browser), _open(app, browser)
    assert _wait(lambda: _shown_t(again) > t_closed + 0.5)  # the same run went on, it did not restart
    app.session.pause()
    t = app.session.state.t
    assert _wait(lambda: _shown_t(again) == _shown_t(other) == pytest.approx(t, abs=1e-3))
    other.get_by_role("button", name="Play").click()  # one page drives, the other follows
    assert _wait(lambda: app.session.playing and _shown_t(again) > t + 0.2)
    again.context.close()
    other.context.close()


def test_a_branch_of_a_saved_live_run_starts_with_the_scene_and_method_in_force_at_its_frame(tmp_path):
    """The integrator switched at frame 6, a pin clicked at frame 9, the drag changed at frame 12: a branch from
    frame 3 runs the first method with the first drag and no clicked pin, and reproduces the live frames 3 to 6;
    one from frame 15 runs the scene as saved, with the second method."""
    s = LiveSession(_rope())
    for _ in range(6):
        s.step()
    s.set_integrator("newmark", beta=0.3, gamma=0.6)
    for _ in range(3):
        s.step()
    s.toggle_pin(5)
    for _ in range(3):
        s.step()
    s.set("forces[1].D", 0.2)
    for _ in range(6):
        s.step()
    _, saved = s.save(tmp_path / "kept")
    early = inertia.branch(saved, 3 / 30, {}, tmp_path / "early", until=6 / 30, preview=False)
    assert early.settings["integrator"] == "staggered_symplectic_euler" and early.settings["dt"] == 1e-3
    assert early.scene["forces"][1]["D"] == 0.05 and early.scene["chain"][0]["pinned"] == [0]
    live = inertia.read_trajectory(saved)
    np.testing.assert_allclose(early.x, live.x[3:7], rtol=0, atol=1e-7)  # the method's start afresh: 4e-9 m
    tuned = inertia.branch(saved, 3 / 30, {"forces[1].D": 0.2}, tmp_path / "tuned", until=6 / 30, preview=False)
    assert np.abs(tuned.x - live.x[3:7]).max() > 1e-5  # the drag at the end would be seen
    late = inertia.branch(saved, 15 / 30, {}, tmp_path / "late", until=16 / 30, preview=False)
    assert late.settings["integrator"] == "newmark" and late.settings["integrator_params"]["beta"] == 0.3
    assert late.scene["forces"][1]["D"] == 0.2 and late.scene["chain"][0]["pinned"][1]["index"] == 5
    assert np.array_equal(late.x[:, 5], np.broadcast_to(live.x[9, 5], late.x[:, 5].shape))


def _dragged(integrator: str):
    """The rope's free end grabbed at frame 3 with K = 20 N/m, the pointer moved at frames 4 to 8, K set to 40 at
    frame 6 (a drag of its own from there) and let go at frame 9; particle 5 grabbed at frame 12, held at frame 14.
    Returns the session and the pointer's points (the grab's first)."""
    s = LiveSession(_rope(integrator=integrator))
    for _ in range(3):
        s.step()
    s.set_mouse_k(20.0)
    points = [s.state.x[9] + [0.0, 0.3, 0.0]]
    s.grab(9, points[0])
    for k in range(6):
        s.step()
        if k < 5:
            points.append(points[-1] + [0.02, 0.0, 0.03])
            s.move(points[-1])
        if k == 2:
            s.set_mouse_k(40.0)
    s.release()
    for _ in range(3):
        s.step()
    points.append(s.state.x[5] + [0.0, -0.2, 0.0])
    s.grab(5, points[-1])
    for _ in range(2):
        s.step()
    return s, points


@pytest.mark.parametrize("integrator", ["staggered_symplectic_euler", "rk4", "newmark"])
def test_a_saved_dragged_run_records_its_drags_and_its_scene_repeats_them_bit_for_bit(integrator, tmp_path):
    """The history lists each drag (which particle, K, when grabbed and let go, the pointer's points from the frames
    at which it moved); scene.toml holds each as an anchor acting just after its grab to its release (the held one:
    to the last frame) on a stepping path of those points, and ``inertia run`` of it from t = 0 gives the live
    frames to the bit: the session stepped on through every grab, move and release with the same forces."""
    s, p = _dragged(integrator)
    scene, saved = s.save(tmp_path / "kept")
    live = inertia.read_trajectory(saved)

    def rows(*keys):
        return [[k / 30, *p[j]] for k, j in keys]
    assert live.settings["drags"] == [
        {"particle": 9, "group": "rope", "index": 9, "K": 20.0, "t_grab": 3 / 30, "t_release": 6 / 30,
         "keyframes": rows((3, 0), (4, 1), (5, 2), (6, 3))},
        {"particle": 9, "group": "rope", "index": 9, "K": 40.0, "t_grab": 6 / 30, "t_release": 9 / 30,
         "keyframes": rows((6, 3), (7, 4), (8, 5))},
        {"particle": 5, "group": "rope", "index": 5, "K": 40.0, "t_grab": 12 / 30, "t_release": None,
         "keyframes": rows((12, 6))}]
    forces = inertia.load_scene(scene).data["forces"]
    assert [f["type"] for f in forces] == ["gravity", "drag", "anchor", "anchor", "anchor"]
    assert forces[2] == {"type": "anchor", "particles": [["rope", 9]], "K": 20.0, "keyframes": rows((3, 0), (4, 1),
                         (5, 2), (6, 3)), "interpolation": "step", "between": [3 / 30, 6 / 30]}
    assert forces[4]["between"] == [12 / 30, 14 / 30]
    rerun = inertia.run(str(scene), duration=14 / 30)
    assert rerun.frames == live.frames == 15
    np.testing.assert_array_equal(rerun.x, live.x)
    np.testing.assert_array_equal(rerun.v, live.v)
    free = inertia.run(_rope(integrator=integrator), duration=14 / 30)
    assert np.abs(free.x - live.x).max() > 0.1  # the drags moved the rope


@pytest.mark.parametrize("integrator,atol", [("rk4", 0.0), ("staggered_symplectic_euler", 2e-4)])
def test_a_branch_of_a_dragged_run_before_during_and_after_a_drag_repeats_what_followed(integrator, atol, tmp_path):
    """From frames before the first drag, in each, at a release, between and in the held one: the branch runs
    the saved drags from its frame on. RK4 carries nothing from step to step: bit for bit. Staggered symplectic
    Euler starts afresh at the frame (v_half from the frame's v, as every branch does): the damping's share of
    that start, about h^2/4 times its rate times the drag's acceleration, stays far below the drags' 0.1 m and
    more."""
    s, _ = _dragged(integrator)
    _, saved = s.save(tmp_path / "kept")
    live = inertia.read_trajectory(saved)
    for k in (1, 5, 7, 9, 11, 13):
        b = inertia.branch(saved, k / 30, {}, tmp_path / f"from{k}", until=14 / 30, preview=False)
        np.testing.assert_allclose(b.x, live.x[k:], rtol=0, atol=atol, err_msg=f"from frame {k}")


def test_reset_forgets_the_drags_and_one_let_go_at_once_is_no_drag(tmp_path):
    s = LiveSession(_rope())
    s.step()
    s.grab(9, [1.0, 1.5, 0.0])
    s.release()  # at the frame it was grabbed: it never pulled
    assert s.history.drags == [] and s.scene_data()["forces"] == s.data["forces"]
    s.grab(9, [1.0, 1.5, 0.0])
    s.step()
    assert len(s.history.drags) == 1 and s.scene_data()["forces"][-1]["between"] == [1 / 30, 2 / 30]
    s.reset()
    assert s.history.drags == [] and s.frame().grabbed is None
    assert [type(f).__name__ for f in s.system.forces] == ["Springs", "Gravity", "Drag"]


def test_a_short_key_set_on_the_page_is_recorded_with_its_value_before():
    """``fps`` is ``run.fps``: the session reads it as the scene's 30 and records the change from 30, so a branch
    that undoes it sets the scene's value back instead of removing it."""
    s = LiveSession(_rope())
    assert s.get("fps") == 30 == s.get("run.fps")
    s.step()
    s.set("fps", 60)
    assert s.history.changes[-1] == {"t": 1 / 30, "key": "fps", "before": 30, "value": 60}


def test_a_branch_before_a_key_was_first_set_on_the_page_runs_without_it():
    """The drag's ``wind`` is not in the scene until the page sets it at frame 6: a branch from frame 3 runs
    with no wind key (its default), one from frame 9 with the wind."""
    s = LiveSession(_rope())
    for _ in range(6):
        s.step()
    s.set("forces[1].wind", [2.0, 0.0, 0.0])
    for _ in range(6):
        s.step()
    assert s.history.changes[-1]["before"] is None
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as tmp:
        _, saved = s.save(Path(tmp) / "kept")
        early = inertia.branch(saved, 3 / 30, {}, Path(tmp) / "early", until=4 / 30, preview=False)
        late = inertia.branch(saved, 9 / 30, {}, Path(tmp) / "late", until=10 / 30, preview=False)
    assert "wind" not in early.scene["forces"][1] and late.scene["forces"][1]["wind"] == [2.0, 0.0, 0.0]
