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
    """``inertia render TRAJECTORY``: draw every frame into an MP4 or a GIF (``inertia.output.movie.render``).

    Args:
        args: the parsed ``render`` arguments: ``trajectory`` (a trajectory.h5), ``output`` (default
            movie.mp4 beside it), ``fps`` (default the run's), ``size`` (``WIDTHxHEIGHT``, pixels).

    Returns:
        The exit code, 0.

    Raises:
        SceneError: ``--size`` is not ``WIDTHxHEIGHT``.
    """
    from ..output.movie import render
    out = _output(Path(args.output) if args.output else Path(args.trajectory).with_name("movie.mp4"), False,
                  bool(args.output))
    traj = _read(args.trajectory)
    n = render(traj, out, fps=args.fps, size=_size(args.size), progress=None)
    print(f"wrote {out} ({n} frames)")
    return EXIT_OK


def cmd_plot(args) -> int:
    """``inertia plot TRAJECTORY --what WHAT``: plot energy, particle paths or contact counts
    (``inertia.output.plots.plot``).

    Args:
        args: the parsed ``plot`` arguments: ``trajectory``, ``what`` (energy, paths or contacts),
            ``particles`` (indices for paths), ``output`` (default WHAT.png beside the trajectory).

    Returns:
        The exit code, 0.
    """
    from ..output.plots import plot
    out = _output(Path(args.output) if args.output else Path(args.trajectory).with_name(f"{args.what}.png"),
                  False, bool(args.output))
    traj = _read(args.trajectory)
    plot(traj, out, args.what, args.particles)
    print(f"wrote {out}")
    return EXIT_OK


def cmd_view(args) -> int:
    """``inertia view TRAJECTORY``: write the self-contained HTML viewer (``inertia.output.viewer.write_view``).

    Args:
        args: the parsed ``view`` arguments: ``trajectory``, ``output`` (default view.html beside it).

    Returns:
        The exit code, 0.
    """
    from ..output.viewer import write_view
    out = _output(Path(args.output) if args.output else Path(args.trajectory).with_name("view.html"), False,
                  bool(args.output))
    traj = _read(args.trajectory)
    write_view(traj, out)
    print(f"wrote {out} (open it in a browser; no network needed)")
    return EXIT_OK


def cmd_export(args) -> int:
    """``inertia export TRAJECTORY --format FMT -o PATH``: export to USD, VTK, PLY or CSV
    (``inertia.output.export.export``).

    Args:
        args: the parsed ``export`` arguments: ``trajectory``, ``format`` (usd, vtk, ply or csv), ``output``
            (a file for usd and csv, a folder for vtk and ply).

    Returns:
        The exit code, 0.
    """
    from ..output.export import export
    out = _output(Path(args.output), args.format in ("vtk", "ply"), True)
    traj = _read(args.trajectory)
    written = export(traj, out, args.format)
    print(f"wrote {written}")
    return EXIT_OK
