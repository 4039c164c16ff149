"""``inertia live``: a scene simulated in real time in this process and shown in the browser (Viser), with
controls for everything, the mouse spring, and a button that keeps what was found (docs/live.md).

:class:`LiveSession` is the stepping side, usable and tested without a browser; :func:`live` serves it."""
from __future__ import annotations

__all__ = ["LiveSession", "Frame", "live"]


def __getattr__(name: str):
    # the command line's parser imports this package: the session and its numerics load on first use
    if name in ("LiveSession", "Frame"):
        from . import session
        return getattr(session, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def live(scene="cloth", port: int = 8080, host: str = "127.0.0.1", *, allow_python: bool = False,
         height: int = 600):
    """Serve ``scene`` (a TOML path, a built-in scene name or a scene dict) as the live app and return its
    :class:`~inertia.liveapp.app.LiveApp`; in a Jupyter cell the app shows itself in the cell (an iframe of the
    page). Needs the ``live`` extra (``pip install 'inertia[live]'``)."""
    from .app import LiveApp
    from .session import LiveSession
    return LiveApp(LiveSession(scene, allow_python=allow_python), port=port, host=host, height=height)
