"""The commands on a recorded trajectory: render, plot, view, export."""
from __future__ import annotations

from pathlib import Path

from ..errors import SceneError
from ._common import EXIT_OK, _output


def _size(text: str):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise SceneError(f"--size must be WIDTHxHEIGHT in pixels, got {text!r}") from None
    return w, h


def _read(path):
    from ..trajectory import Trajectory
    return Trajectory.read(path)


def cmd_render(args) -> int:
    from ..output.movie import render
    out = _output(Path(args.output) if args.output else Path(args.trajectory).with_name("movie.mp4"), False,
                  bool(args.output))
    traj = _read(args.trajectory)
    n = render(traj, out, fps=args.fps, size=_size(args.size), progress=None)
    print(f"wrote {out} ({n} frames)")
    return EXIT_OK


def cmd_plot(args) -> int:
    from ..output.plots import plot
    out = _output(Path(args.output) if args.output else Path(args.trajectory).with_name(f"{args.what}.png"),
                  False, bool(args.output))
    traj = _read(args.trajectory)
    plot(traj, out, args.what, args.particles)
    print(f"wrote {out}")
    return EXIT_OK


def cmd_view(args) -> int:
    from ..output.viewer import write_view
    out = _output(Path(args.output) if args.output else Path(args.trajectory).with_name("view.html"), False,
                  bool(args.output))
    traj = _read(args.trajectory)
    write_view(traj, out)
    print(f"wrote {out} (open it in a browser; no network needed)")
    return EXIT_OK


def cmd_export(args) -> int:
    from ..output.export import export
    out = _output(Path(args.output), args.format in ("vtk", "ply"), True)
    traj = _read(args.trajectory)
    written = export(traj, out, args.format)
    print(f"wrote {written}")
    return EXIT_OK
