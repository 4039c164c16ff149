"""``inertia live``: a scene simulated in real time in this process and shown in the browser (Viser), with
controls for everything, the mouse spring, and a button that keeps what was found (docs/live.md).

[``LiveSession``][inertia.liveapp.session.LiveSession] is the stepping side, usable and tested without a browser;
[``live``][inertia.liveapp.live] serves it."""
from __future__ import annotations

from .. import _lazy

__all__ = ["LiveSession", "Frame", "live"]
# the command line's parser imports this package: the session and its numerics load on first use
_LAZY = {"LiveSession": "session", "Frame": "session"}
__getattr__, __dir__ = _lazy.lazy(__name__, globals(), _LAZY)


def live(scene="cloth", port: int = 8080, host: str = "127.0.0.1", *, allow_python: bool = False,
         height: int = 600):
    """Serve ``scene`` (a TOML path, a built-in scene name or a scene dict) as the live app and return its
    ``LiveApp``; in a Jupyter cell the app shows itself in the cell (an iframe of the
    page). Needs the ``live`` extra (``pip install 'inertia[live]'``).

    The app steps the scene in real time in a thread of its own until ``app.stop()``.

    Args:
        scene: a TOML path, a built-in scene name or a dict with the TOML keys.
        port: the TCP port to serve on.
        host: the address to serve on (``"0.0.0.0"``: every interface).
        allow_python: let the scene's ``type = "python"`` forces import their module (see load_scene).
        height: the height of the page's iframe in a Jupyter cell, pixels.

    Returns:
        The running LiveApp: its ``url``, its ``session`` (the ``inertia.liveapp.session.LiveSession``)
        and ``stop()``.

    Raises:
        InertiaError: the ``live`` extra is not installed.
        SceneError: a bad scene.

    Example:
        ```python
        app = inertia.live("cloth")     # in a notebook: the cell's value shows the page
        app.session.set("forces[0].g", [0.0, -3.0, 0.0])
        app.stop()
        ```
    """
    from .app import LiveApp
    from .session import LiveSession
    return LiveApp(LiveSession(scene, allow_python=allow_python), port=port, host=host, height=height)
