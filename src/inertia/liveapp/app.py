"""The Viser side of ``inertia live``: the page's scene and controls, bound to a
[``LiveSession``][inertia.liveapp.session.LiveSession], and the loop that steps the session in real time and sends every
page the new frame.

Every control is shared by every page (Viser's GUI state is the server's): two pages see and drive the same
simulation, and a page opened again gets the running one."""
from __future__ import annotations

import math
import threading
import time

import numpy as np

from ..errors import InertiaError
from .session import LiveSession

#: the pages' frame rate target, frames per second
DISPLAY_FPS = 30.0
#: the energy plot is redrawn this many times a second
PLOT_HZ = 4.0
PARTICLE_BLUE = (31, 119, 180)
PINNED_RED = (214, 39, 40)
GRABBED_ORANGE = (255, 127, 14)


def _viser():
    try:
        import viser
    except ModuleNotFoundError:
        raise InertiaError("inertia live needs the live extra: pip install 'inertia[live]'") from None
    return viser


def check_address(host: str, port) -> None:
    """An InertiaError where no server can listen on ``host``:``port``: a port outside 0 to 65535, a host that
    does not resolve or is not this machine's (checked on a free port, since viser moves on from a port in use)."""
    import socket
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise InertiaError(f"port {port!r}: expected a whole number from 0 to 65535")
    try:
        family, kind, _, _, address = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)[0]
        with socket.socket(family, kind) as probe:
            probe.bind(address)
    except OSError as exc:
        raise InertiaError(f"cannot serve on host {host!r}: {exc.strerror or exc}") from None


def _icosphere(radius: float):
    """(vertices, faces) of a coarse sphere (an icosahedron) of ``radius``."""
    p = (1.0 + math.sqrt(5.0)) / 2.0
    v = np.array([[-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0], [0, -1, p], [0, 1, p], [0, -1, -p],
                  [0, 1, -p], [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1]], dtype=float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.uint32)
    return radius * v / np.linalg.norm(v, axis=1, keepdims=True), f


def _xyz(x: np.ndarray) -> np.ndarray:
    """Positions as 3-vectors (2-D scenes in the plane z = 0), float32 for the page."""
    if x.shape[1] == 3:
        return x.astype(np.float32)
    return np.concatenate([x, np.zeros((len(x), 1))], axis=1).astype(np.float32)


class LiveApp:
    """Serves ``session`` at http://host:port until ``stop`` (Ctrl-C for the command), stepping it in real
    time in a thread of its own. In a Jupyter cell it shows the page (``_repr_html_``).

    Args:
        session: the LiveSession to show and drive.
        port: the TCP port to serve on.
        host: the address to serve on (``"0.0.0.0"``: every interface).
        height: the height of the page's iframe in a Jupyter cell, pixels.
    """

    def __init__(self, session: LiveSession, port: int = 8080, host: str = "127.0.0.1", height: int = 600):
        viser = _viser()
        check_address(host, port)  # viser's server thread would fail there and leave the app waiting
        self.session = session
        self.height = height
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.url = f"http://{'localhost' if host in ('0.0.0.0', '127.0.0.1') else host}:{self.server.get_port()}"
        self.message = ""
        self.frames_sent = 0  # frames the loop has sent to the pages (bench/live.py measures the rate)
        self._build_scene()
        from .controls import Controls
        self.controls = Controls(self)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="inertia-live", daemon=True)
        self._thread.start()

    # ---- the 3-D scene ----------------------------------------------------------------------------------
    def _build_scene(self) -> None:
        s, scene = self.session, self.server.scene
        x = s.system.x0
        lo, hi = x.min(axis=0), x.max(axis=0)
        extent = float(np.max(hi - lo)) or 1.0
        self.radius = 0.012 * extent if s.system.n > 50 else 0.04 * extent
        scene.set_up_direction("+y")
        centre = _xyz(((lo + hi) / 2.0)[None])[0]
        self.server.initial_camera.look_at = tuple(map(float, centre - np.array([0.0, 0.3, 0.0]) * extent))
        self.server.initial_camera.position = tuple(map(float, centre + np.array([0.7, 0.2, 1.4]) * extent))
        vertices, faces = _icosphere(self.radius)
        n = s.system.n
        self.particles = scene.add_batched_meshes_simple(
            "/particles", vertices, faces, batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
            batched_positions=_xyz(x), batched_colors=self._colors(s.frame()), lod="off")
        quads = s.system.faces
        self.surface = None
        if len(quads):
            self._tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]).astype(np.uint32)
            self.surface = scene.add_mesh_simple("/surface", _xyz(x), self._tris, color=(120, 170, 220),
                                                 side="double", opacity=0.8)
        for k, collider in enumerate(s.system.colliders):
            d = collider.describe()
            if d.get("type") == "ground":
                scene.add_grid(f"/colliders/{k}", width=4 * extent, height=4 * extent, plane="xz",
                               position=(float(centre[0]), float(d.get("height", 0.0)), float(centre[2])))
            elif d.get("type") == "sphere":
                scene.add_icosphere(f"/colliders/{k}", radius=float(d["radius"]) * 0.98, color=(180, 180, 180),
                                    position=tuple(map(float, _xyz(np.asarray([d["center"]], float))[0])))
        self.pointer = scene.add_icosphere("/pointer", radius=self.radius * 0.8, color=GRABBED_ORANGE,
                                           visible=False)

        @self.particles.on_drag("left")
        async def _(event) -> None:
            i = event.instance_index
            if event.phase == "start" and i is not None:
                self._command(self.session.grab, int(i), event.end_position)
            elif event.phase == "update":
                self._command(self.session.move, event.end_position)
            elif event.phase == "end":
                self._command(self.session.release)

        @self.particles.on_click(modifier="shift")
        def _(event) -> None:
            i = event.instance_index if event.instance_index is not None else \
                self._nearest(np.asarray(event.ray_origin), np.asarray(event.ray_direction))
            self._command(self.session.toggle_pin, int(i))

    def _nearest(self, origin: np.ndarray, direction: np.ndarray) -> int:
        """The particle closest to the ray ``origin + s direction``."""
        p = _xyz(self.session.frame().x).astype(float) - origin
        d = direction / np.linalg.norm(direction)
        return int(np.argmin(np.linalg.norm(p - np.outer(p @ d, d), axis=1)))

    @staticmethod
    def _colors(frame) -> np.ndarray:
        colors = np.tile(np.array(PARTICLE_BLUE, np.uint8), (len(frame.x), 1))
        colors[frame.pinned] = PINNED_RED
        if frame.grabbed is not None:
            colors[frame.grabbed] = GRABBED_ORANGE
        return colors

    def _command(self, fn, *args, **kwargs):
        """Run a command of the session; its error (a bad value) goes to the page, never out of the server."""
        try:
            out = fn(*args, **kwargs)
        except InertiaError as exc:
            self.message = f"**{exc}**"
            return None
        self.message = ""
        return out

    # ---- the loop ---------------------------------------------------------------------------------------
    def _loop(self) -> None:
        period = 1.0 / DISPLAY_FPS
        last_plot = 0.0
        last_pins = None
        due = time.perf_counter()  # frames are due on a fixed grid of the period, never later than now
        while not self._stop.is_set():
            start = time.perf_counter()
            due = max(due + period, start)
            try:
                self.session.tick(budget_s=0.75 * period)
            except Exception as exc:  # a failure of the step is shown on the page; the server goes on
                self.session.pause()
                self.message = f"**the step failed: {type(exc).__name__}: {exc}** Press Reset to start again."
            frame = self.session.frame()
            with self.server.atomic():
                self.particles.batched_positions = _xyz(frame.x)
                key = (frame.pinned.tobytes(), frame.grabbed)
                if key != last_pins:
                    self.particles.batched_colors = self._colors(frame)
                    last_pins = key
                if self.surface is not None:
                    self.surface.vertices = _xyz(frame.x)
                self.pointer.visible = frame.target is not None
                if frame.target is not None:
                    self.pointer.position = tuple(map(float, _xyz(frame.target[None])[0]))
                self.controls.show(frame, plot=start - last_plot >= 1.0 / PLOT_HZ)
            if start - last_plot >= 1.0 / PLOT_HZ:
                last_plot = start
            self.server.flush()
            self.frames_sent += 1
            self._stop.wait(max(0.0, due - time.perf_counter()))

    def stop(self) -> None:
        """Stop stepping and serving."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.server.stop()

    def _repr_html_(self) -> str:
        return (f'<iframe src="{self.url}" width="100%" height="{self.height}" '
                f'style="border:1px solid #ddd"></iframe>')
