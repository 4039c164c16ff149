"""``inertia live [SCENE] [--port P] [--host H]``: serve a scene as the live app until Ctrl-C."""
from __future__ import annotations

import sys
import time


def cmd_live(args) -> int:
    """``inertia live [SCENE]``: serve the scene as the live app at the printed URL until Ctrl-C.

    Args:
        args: the parsed ``live`` arguments: ``scene`` (default the built-in cloth), ``port``, ``host``,
            ``allow_python``.

    Returns:
        The exit code, 0.

    Raises:
        InertiaError: the ``live`` extra (Viser) is not installed; checked before the scene is built.
    """
    from ..scene import DEFAULT_SCENE
    from . import LiveSession
    from .app import LiveApp, _viser
    _viser()  # the missing extra is an error before the scene is built
    app = LiveApp(LiveSession(args.scene or DEFAULT_SCENE, allow_python=args.allow_python),
                  port=args.port, host=args.host)
    print(f"inertia live: {app.session.data['name']} at {app.url} (Ctrl-C stops)", flush=True)
    try:
        while True:
            time.sleep(3600.0)
    except KeyboardInterrupt:
        print("inertia live: stopped", file=sys.stderr)
    finally:
        app.stop()
    return 0


def add_parser(sub, allow_python) -> None:
    """The ``live`` subcommand's arguments (``allow_python`` adds the shared --allow-python option)."""
    lv = sub.add_parser("live", help="simulate a scene in the browser in real time, with controls and the mouse")
    lv.add_argument("scene", nargs="?", help="a scene file or built-in scene name (default: cloth)")
    lv.add_argument("--port", type=int, default=8080, help="the port to serve on (default 8080)")
    lv.add_argument("--host", default="127.0.0.1",
                    help="the address to serve on (default 127.0.0.1; 0.0.0.0 for every interface)")
    allow_python(lv)
    lv.set_defaults(func=cmd_live)
