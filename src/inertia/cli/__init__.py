"""The ``inertia`` command line. Exit codes: 0 success, 2 bad input, 3 the run diverged, 141 the reader of
stdout stopped early (``inertia schema | head``)."""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from ..errors import InertiaError, SceneError
from ..output.export import FORMATS
from ..output.plots import PLOTS
from ._common import (EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_OK, EXIT_PIPE, _allow_python, _count, _dt,
                      _option_value, _output, _parse_integrator, _Parser, _positive)
from .lab import cmd_advise, cmd_analyze, cmd_integrators
from .outputs import cmd_export, cmd_plot, cmd_render, cmd_view


def cmd_run(args) -> int:
    """``inertia run [SCENE]``: run a scene and write trajectory.h5, summary.json, preview.png and movie.mp4.

    The output folder is ``-o`` or out/SCENE_NAME; the one-line report gives the particles, the steps, dt (s)
    and the wall time (s).

    Args:
        args: the parsed ``run`` arguments (``build_parser``): ``scene``, ``output``, the overrides
            ``integrator``, ``dt`` (s or "auto"), ``duration`` (s) and ``fps``, ``checkpoint_every``,
            ``no_preview``, ``no_movie``, ``quiet``, ``allow_python``.

    Returns:
        The exit code: 0, or 3 when the run diverged (the frames up to the divergence are kept).
    """
    import contextlib

    from ..output._worker import DrawingWorker
    drawn = [name for name, skip in (("preview", args.no_preview), ("movie", args.no_movie)) if not skip]
    # the pictures are drawn by a process started now, which loads matplotlib while this one simulates
    with DrawingWorker() if drawn else contextlib.nullcontext() as worker:
        from ..api import PICTURES, _execute
        from ..scene import DEFAULT_SCENE, load_scene
        integrator = _parse_integrator(args.integrator, "--integrator") if args.integrator else None
        scene = load_scene(args.scene or DEFAULT_SCENE,
                           {"integrator": integrator, "dt": args.dt, "duration": args.duration, "fps": args.fps},
                           allow_python=args.allow_python)
        out = _output(Path(args.output) if args.output else Path("out") / scene.name, True, bool(args.output))
        _, summary, failure = _execute(scene, out, None if not args.quiet else False, drawn, worker=worker,
                                       checkpoint_every=args.checkpoint_every)
    if failure is not None:
        print(f"inertia: {failure}", file=sys.stderr)
        print(f"inertia: frames up to the divergence are in {out / 'trajectory.h5'}", file=sys.stderr)
        return EXIT_DIVERGED
    if not args.quiet:
        print(f"{scene.name}: {summary['particles']} particles, {summary['steps']} steps of "
              f"{summary['integrator']} (dt {summary['dt']:g} s) in {summary['wall_s']:.2f} s; "
              f"{summary['frames']} frames")
        files = ["trajectory.h5", "summary.json"] + [PICTURES[name] for name in drawn]
        print("wrote " + ", ".join(str(out / f) for f in files))
    return EXIT_OK


def cmd_resume(args) -> int:
    """``inertia resume OUTPUT``: continue a run from its last checkpoint, bit for bit (``inertia.resume``).

    Args:
        args: the parsed ``resume`` arguments: ``output`` (the run's folder or trajectory file), ``until``
            (s; default the run's duration), ``no_preview``, ``quiet``, ``allow_python``.

    Returns:
        The exit code: 0, or 3 when the run diverged.
    """
    from ..api import resume
    from ..errors import DivergenceError
    try:
        traj = resume(args.output, until=args.until, progress=None if not args.quiet else False,
                      preview=not args.no_preview, allow_python=args.allow_python)
    except DivergenceError as exc:
        print(f"inertia: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    if not args.quiet:
        s = traj.summary
        print(f"{s['scene']}: resumed at t = {s['resumed_at']:g} s and ran to t = {traj.t[-1]:g} s "
              f"({s['steps']} steps in all, {s['frames']} frames); wrote {Path(args.output) / 'trajectory.h5'}")
    return EXIT_OK


def cmd_branch(args) -> int:
    """``inertia branch TRAJECTORY --at T --set KEY=VALUE -o OUT``: a variation of a run from one of its frames
    with changed scene keys (``inertia.branch``).

    Args:
        args: the parsed ``branch`` arguments: ``trajectory``, ``at`` (the frame's time, s), ``set`` (the
            ``KEY=VALUE`` items, one value each), ``output``, ``until`` (s), ``no_preview``, ``quiet``,
            ``allow_python``.

    Returns:
        The exit code: 0, or 3 when the branch diverged.

    Raises:
        SceneError: a ``--set`` item with other than one value, or a key the scene refuses.
    """
    from ..api import branch
    from ..errors import DivergenceError
    from ..sweeps.command import parse_set
    changes = {}
    for item in args.set:
        key, values = parse_set(item, _option_value)
        if len(values) != 1:
            raise SceneError(f"a branch takes one value per key, got {len(values)}", key=f"--set {key}")
        changes[key] = values[0]
    out = _output(Path(args.output), True, True)
    try:
        traj = branch(args.trajectory, args.at, changes, out, until=args.until,
                      progress=None if not args.quiet else False, preview=not args.no_preview,
                      allow_python=args.allow_python)
    except DivergenceError as exc:
        print(f"inertia: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    if not args.quiet:
        print(f"branched at t = {traj.t[0]:g} s with {len(changes)} change(s), ran to t = {traj.t[-1]:g} s; "
              f"wrote {out / 'trajectory.h5'}")
    return EXIT_OK


def cmd_scenes(args) -> int:
    """``inertia scenes [--show NAME]``: list the built-in scenes with their descriptions, or print one's TOML.

    Args:
        args: the parsed ``scenes`` arguments: ``show`` (a built-in scene's name, or None to list them all).

    Returns:
        The exit code, 0.

    Raises:
        InertiaError: ``--show`` names no built-in scene (the message suggests the closest name).
    """
    import tomllib

    from ..scene import DEFAULT_SCENE, builtin_scenes
    builtins = builtin_scenes()
    if args.show is not None:
        if args.show not in builtins:
            import difflib
            close = difflib.get_close_matches(args.show, builtins, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise InertiaError(f"--show: no built-in scene {args.show!r}{hint}; built-in scenes: "
                               f"{', '.join(builtins)}")
        sys.stdout.write(builtins[args.show].read_text())
        return EXIT_OK
    for name, path in builtins.items():
        desc = tomllib.loads(path.read_text()).get("description", "")
        print(f"{name:<12}{'(default) ' if name == DEFAULT_SCENE else ''}{desc}")
    return EXIT_OK


def cmd_schema(args) -> int:
    """``inertia schema``: print the scene files' JSON Schema.

    Args:
        args: the parsed ``schema`` arguments (none are read).

    Returns:
        The exit code, 0.
    """
    from ..schema import SCENE_SCHEMA
    print(json.dumps(SCENE_SCHEMA, indent=2))
    return EXIT_OK


def cmd_check(args) -> int:
    """``inertia check SCENE``: build a scene without running it, warn of particles that start inside a
    collider, and print its particles, forces and dimension.

    Args:
        args: the parsed ``check`` arguments: ``scene``, ``allow_python``.

    Returns:
        The exit code, 0 (a bad scene raises SceneError, which ``main`` turns into exit code 2).
    """
    from ..contact import ContactStage
    from ..scene import load_scene
    scene = load_scene(args.scene, allow_python=args.allow_python)
    ContactStage(scene.system).check_start(scene.system.initial_state())  # warns of particles inside colliders
    d = scene.system.describe()
    print(f"{scene.name}: ok ({d['particles']} particles, {len(d['forces'])} forces, dim {d['dim']})")
    return EXIT_OK


def _continuation(parser: argparse.ArgumentParser, func) -> None:
    """The options resume and branch share: how far to run, the outputs' chatter, the consent."""
    parser.add_argument("--until", type=_positive, help="run until this time (default: the run's duration)")
    parser.add_argument("--no-preview", action="store_true")
    parser.add_argument("-q", "--quiet", action="store_true")
    _allow_python(parser)
    parser.set_defaults(func=func)


def build_parser() -> argparse.ArgumentParser:
    """The ``inertia`` argument parser: every subcommand (run, scenes, render, plot, view, export, integrators,
    analyze, advise, schema, resume, branch, check, sweep, compare, live), each with its ``cmd_*`` function as
    ``func``. A usage error exits with code 2.

    Returns:
        The parser.
    """
    from .._version import __version__
    p = _Parser(prog="inertia", description="Particle-based physics animation.")
    p.add_argument("--version", action="version", version=f"inertia {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    r = sub.add_parser("run", help="run a scene (default: the built-in cloth) and write its outputs")
    r.add_argument("scene", nargs="?", help="a scene file (TOML) or a built-in scene name")
    r.add_argument("-o", "--output", help="output folder (default out/SCENE_NAME)")
    r.add_argument("--integrator", metavar="NAME[:KEY=VALUE,...]",
                   help="override [run] integrator, with parameters: newmark:beta=0.3,gamma=0.6")
    r.add_argument("--dt", type=_dt, help="override [run] dt (s, or auto)")
    r.add_argument("--duration", type=_positive, help="override [run] duration (s)")
    r.add_argument("--fps", type=_positive, help="override [run] fps")
    r.add_argument("--checkpoint-every", type=_count, default=1, metavar="K",
                   help="a checkpoint for `inertia resume` every K frames and at the last (0: none; default 1)")
    r.add_argument("--no-preview", action="store_true", help="skip preview.png")
    r.add_argument("--no-movie", action="store_true", help="skip movie.mp4")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar or report")
    _allow_python(r)
    r.set_defaults(func=cmd_run)
    sc = sub.add_parser("scenes", help="list the built-in scenes")
    sc.add_argument("--show", metavar="NAME", help="print a built-in scene's TOML")
    sc.set_defaults(func=cmd_scenes)
    rd = sub.add_parser("render", help="draw every frame of a trajectory into an MP4 (H.264) or a GIF")
    rd.add_argument("trajectory", help="a trajectory.h5")
    rd.add_argument("-o", "--output", help="movie.mp4 or movie.gif (default: movie.mp4 beside the trajectory)")
    rd.add_argument("--fps", type=_positive, help="frame rate (default: the run's)")
    rd.add_argument("--size", default="960x720", help="WIDTHxHEIGHT in pixels (default 960x720)")
    rd.set_defaults(func=cmd_render)
    pl = sub.add_parser("plot", help="plot energy, particle paths or contact counts of a trajectory")
    pl.add_argument("trajectory")
    pl.add_argument("--what", default="energy", choices=PLOTS)
    pl.add_argument("--particles", type=int, nargs="+", help="paths: particle indices (default: 8 spread)")
    pl.add_argument("-o", "--output", help="image file (default WHAT.png beside the trajectory)")
    pl.set_defaults(func=cmd_plot)
    vw = sub.add_parser("view", help="write a self-contained HTML viewer of a trajectory")
    vw.add_argument("trajectory")
    vw.add_argument("-o", "--output", help="HTML file (default view.html beside the trajectory)")
    vw.set_defaults(func=cmd_view)
    ex = sub.add_parser("export", help="export a trajectory to USD, VTK (ParaView), PLY frames or CSV")
    ex.add_argument("trajectory")
    ex.add_argument("--format", required=True, choices=FORMATS)
    ex.add_argument("-o", "--output", required=True,
                    help="a .usd/.usda/.usdc or .csv file; a folder for vtk (series.pvd + .vtu) and ply")
    ex.set_defaults(func=cmd_export)
    i = sub.add_parser("integrators", help="list the integrators with their test-equation properties")
    i.add_argument("--json", action="store_true")
    i.set_defaults(func=cmd_integrators)
    a = sub.add_parser("analyze", help="measure an integrator on the seed's three test equations")
    a.add_argument("name", nargs="?", help="integrator name (see `inertia integrators`), or NAME:KEY=VALUE,...")
    a.add_argument("--beta", type=float, help="Newmark beta")
    a.add_argument("--gamma", type=float, help="Newmark gamma")
    a.add_argument("--all", action="store_true", help="every integrator, one table")
    a.add_argument("-o", "--output", help="folder for analysis.json and the plots (default out/analysis)")
    a.add_argument("--no-plots", action="store_true")
    a.set_defaults(func=cmd_analyze)
    ad = sub.add_parser("advise", help="the largest stable step of every integrator on a scene")
    ad.add_argument("scene")
    _allow_python(ad)
    ad.set_defaults(func=cmd_advise)
    sub.add_parser("schema", help="print the scene JSON Schema").set_defaults(func=cmd_schema)
    rs = sub.add_parser("resume", help="continue a run from its last checkpoint, bit for bit")
    rs.add_argument("output", help="the run's output folder (or its trajectory.h5 / trajectory.h5.part)")
    _continuation(rs, cmd_resume)
    br = sub.add_parser("branch", help="a variation of a run from one of its frames, with changed scene keys")
    br.add_argument("trajectory", help="the run's output folder or trajectory.h5")
    br.add_argument("--at", type=float, required=True, help="the time of the frame to start from (s)")
    br.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a scene key path and its new value, e.g. forces[1].K=500 (repeatable)")
    br.add_argument("-o", "--output", required=True, help="the branch's output folder")
    _continuation(br, cmd_branch)
    c = sub.add_parser("check", help="validate a scene file without running it")
    c.add_argument("scene")
    _allow_python(c)
    c.set_defaults(func=cmd_check)
    from ..sweeps.command import add_parser as add_sweep
    from ..sweeps.compare import add_parser as add_compare
    add_sweep(sub, read_value=_option_value, read_integrator=_parse_integrator)
    add_compare(sub)
    from ..liveapp.command import add_parser as add_live
    add_live(sub, _allow_python)
    return p


def main(argv=None) -> int:
    """The ``inertia`` command: parse ``argv``, run the subcommand, turn its errors into messages on stderr.

    Warnings are printed as ``inertia: warning: ...``; an InertiaError (bad input, a bad scene) or an OSError
    prints ``inertia: error: ...``, never a traceback.

    Args:
        argv: the arguments after the program's name (None: ``sys.argv[1:]``, the process's own command,
            whose exit then skips the final garbage collections: ``gc.freeze`` at exit).

    Returns:
        The exit code: 0 success, 2 bad input (or no subcommand: the help is printed), 3 the run diverged,
        130 interrupted (Ctrl-C), 141 the reader of stdout stopped early.

    Example:
        ```python
        from inertia.cli import main
        code = main(["run", "rope", "--duration", "0.5", "--no-movie", "-q"])    # 0
        ```
    """
    if argv is None:  # the process's own command: it ends when this returns, so its exit need not collect
        import atexit
        import gc
        atexit.register(gc.freeze)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    import warnings

    def show(message, category, *rest, **kw):
        print(f"inertia: warning: {message}", file=sys.stderr)

    warnings.showwarning = show
    try:
        code = args.func(args)
        sys.stdout.flush()  # a reader that stopped early (inertia schema | head) shows here at the latest
        return code
    except BrokenPipeError:
        _drop_stdout()
        return EXIT_PIPE
    except InertiaError as exc:
        print(f"inertia: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"inertia: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("inertia: interrupted", file=sys.stderr)
        return 130


def _drop_stdout() -> None:
    """Point stdout at the null device, so that the interpreter's last flush has nowhere to fail."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (AttributeError, OSError, ValueError):  # no real file descriptor (a test's captured stdout)
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
