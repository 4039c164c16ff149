"""The ``inertia`` command line. Exit codes: 0 success, 2 bad input, 3 the run diverged, 141 the reader of
stdout stopped early (``inertia schema | head``)."""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from .errors import InertiaError, SceneError
from .output.export import FORMATS, export
from .output.plots import PLOTS, plot

EXIT_OK, EXIT_BAD_INPUT, EXIT_DIVERGED = 0, 2, 3
EXIT_PIPE = 128 + 13  # what a shell reports for a process ended by SIGPIPE


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # usage errors are bad input too
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _limit(z):
    return "always" if math.isinf(z) else ("never" if z == 0 else f"{z:.3g}")


def _positive(text: str) -> float:
    """argparse type: a positive finite number (the option is named in argparse's message)."""
    try:
        z = float(text)
    except ValueError:
        z = math.nan
    if not (math.isfinite(z) and z > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return z


def _count(text: str) -> int:
    try:
        k = int(text)
    except ValueError:
        k = -1
    if k < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {text!r}")
    return k


def _dt(text: str) -> float | str:
    """argparse type for --dt: a positive number or "auto", as ``dt`` in a scene's [run] table."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return _positive(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected a positive number or auto, got {text!r}") from None


def _option_value(text: str):
    """A parameter value from the command line, read as TOML (0.3, 1e-3, true, "word"); a bare word that is
    not TOML is a string (preset=fox_goodwin)."""
    import tomllib
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        return text


def _parse_integrator(text: str, where: str):
    """The integrator spec of ``NAME`` or ``NAME:KEY=VALUE,...`` (a name or a scene's integrator table),
    checked here so that a bad name or value is blamed on ``where`` (the option), not on the scene file."""
    from .integrators import make_integrator
    name, colon, rest = (part.strip() for part in text.partition(":"))
    if not name:
        raise SceneError(f"expected NAME or NAME:KEY=VALUE,..., got {text!r}", key=where)
    spec: str | dict = name
    if colon:
        spec = {"name": name}
        for item in rest.split(","):
            key, eq, value = (part.strip() for part in item.partition("="))
            if not (key and eq and value) or key == "name":
                raise SceneError(f"expected KEY=VALUE after {name}:, got {item.strip()!r}", key=where)
            if key in spec:
                raise SceneError(f"{key} is given twice", key=where)
            spec[key] = _option_value(value)
    try:
        make_integrator(spec)
    except SceneError as exc:
        raise SceneError(exc.message, key=where) from None
    return spec


def _output(path: Path, folder: bool, given: bool) -> Path:
    """An output path checked before anything is written: a folder output must not be an existing file (nor
    lie under one), a file output must not be an existing folder."""
    where = "-o: " if given else ""
    if not folder and path.is_dir():
        raise InertiaError(f"{where}{path} is a folder, not a file; name the file to write")
    for p in (path, *path.parents) if folder else path.parents:
        if p.exists():
            if not p.is_dir():
                raise InertiaError(f"{where}{p} is a file, not a folder" + (f" (in {path})" if p != path else ""))
            break
    return path


def cmd_run(args) -> int:
    from .api import simulate
    from .scene import DEFAULT_SCENE, load_scene
    integrator = _parse_integrator(args.integrator, "--integrator") if args.integrator else None
    scene = load_scene(args.scene or DEFAULT_SCENE,
                       {"integrator": integrator, "dt": args.dt, "duration": args.duration, "fps": args.fps},
                       allow_python=args.allow_python)
    out = _output(Path(args.output) if args.output else Path("out") / scene.name, True, bool(args.output))
    traj, summary, failure = simulate(scene, out, progress=None if not args.quiet else False,
                                      preview=not args.no_preview, checkpoint_every=args.checkpoint_every)
    if failure is not None:
        print(f"inertia: {failure}", file=sys.stderr)
        print(f"inertia: frames up to the divergence are in {out / 'trajectory.h5'}", file=sys.stderr)
        return EXIT_DIVERGED
    if not args.no_movie:
        from .output.movie import render
        render(traj, out / "movie.mp4", progress=None if not args.quiet else False)
    if not args.quiet:
        print(f"{scene.name}: {summary['particles']} particles, {summary['steps']} steps of "
              f"{summary['integrator']} (dt {summary['dt']:g} s) in {summary['wall_s']:.2f} s; "
              f"{summary['frames']} frames")
        files = ["trajectory.h5", "summary.json"] + ([] if args.no_preview else ["preview.png"]) \
            + ([] if args.no_movie else ["movie.mp4"])
        print("wrote " + ", ".join(str(out / f) for f in files))
    return EXIT_OK


def cmd_resume(args) -> int:
    from .api import resume
    from .errors import DivergenceError
    try:
        traj = resume(args.output, until=args.until, progress=None if not args.quiet else False,
                      preview=not args.no_preview)
    except DivergenceError as exc:
        print(f"inertia: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    if not args.quiet:
        s = traj.summary
        print(f"{s['scene']}: resumed at t = {s['resumed_at']:g} s and ran to t = {traj.t[-1]:g} s "
              f"({s['steps']} steps in all, {s['frames']} frames); wrote {Path(args.output) / 'trajectory.h5'}")
    return EXIT_OK


def cmd_branch(args) -> int:
    from .api import branch
    from .errors import DivergenceError
    from .sweeps.command import parse_set
    changes = {}
    for item in args.set:
        key, values = parse_set(item, _option_value)
        if len(values) != 1:
            raise SceneError(f"a branch takes one value per key, got {len(values)}", key=f"--set {key}")
        changes[key] = values[0]
    out = _output(Path(args.output), True, True)
    try:
        traj = branch(args.trajectory, args.at, changes, out, until=args.until,
                      progress=None if not args.quiet else False, preview=not args.no_preview)
    except DivergenceError as exc:
        print(f"inertia: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    if not args.quiet:
        print(f"branched at t = {traj.t[0]:g} s with {len(changes)} change(s), ran to t = {traj.t[-1]:g} s; "
              f"wrote {out / 'trajectory.h5'}")
    return EXIT_OK


def _size(text: str):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise SceneError(f"--size must be WIDTHxHEIGHT in pixels, got {text!r}") from None
    return w, h


def _read(path):
    from .trajectory import Trajectory
    return Trajectory.read(path)


def cmd_render(args) -> int:
    from .output.movie import render
    out = _output(Path(args.output) if args.output else Path(args.trajectory).with_name("movie.mp4"), False,
                  bool(args.output))
    traj = _read(args.trajectory)
    n = render(traj, out, fps=args.fps, size=_size(args.size), progress=None)
    print(f"wrote {out} ({n} frames)")
    return EXIT_OK


def cmd_plot(args) -> int:
    out = _output(Path(args.output) if args.output else Path(args.trajectory).with_name(f"{args.what}.png"),
                  False, bool(args.output))
    traj = _read(args.trajectory)
    plot(traj, out, args.what, args.particles)
    print(f"wrote {out}")
    return EXIT_OK


def cmd_view(args) -> int:
    from .output.viewer import write_view
    out = _output(Path(args.output) if args.output else Path(args.trajectory).with_name("view.html"), False,
                  bool(args.output))
    traj = _read(args.trajectory)
    write_view(traj, out)
    print(f"wrote {out} (open it in a browser; no network needed)")
    return EXIT_OK


def cmd_export(args) -> int:
    out = _output(Path(args.output), args.format in ("vtk", "ply"), True)
    traj = _read(args.trajectory)
    written = export(traj, out, args.format)
    print(f"wrote {written}")
    return EXIT_OK


def cmd_scenes(args) -> int:
    import tomllib

    from .scene import DEFAULT_SCENE, builtin_scenes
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


def cmd_integrators(args) -> int:
    from .integrators import INTEGRATORS
    from .integrators.base import ALIASES
    aliases: dict[str, list[str]] = {}
    for alias, name in ALIASES.items():
        aliases.setdefault(name, []).append(alias)
    rows = [cls().describe() for cls in INTEGRATORS.values()]
    if args.json:  # limits that do not exist are "inf" (JSON has no infinity)
        print(json.dumps([{**{k: ("inf" if isinstance(v, float) and math.isinf(v) else v) for k, v in r.items()},
                           "aliases": aliases.get(r["name"], [])} for r in rows], indent=2))
        return EXIT_OK
    head = f"{'name':<28}{'order':>5}  {'family':<9}{'a=g exact':<10}{'stable wh':>10}{'damping':>9}" \
           f"{'stable Dh':>10}{'monot. Dh':>10}"
    print(head)
    print("-" * len(head))
    for r in rows:
        exact = "yes" if r["exact_constant_acceleration"] else "no"
        print(f"{r['name']:<28}{r['order']:>5}  {r['family']:<9}{exact:<10}"
              f"{_limit(r['stability_omega_h']):>10}{r['damping']:>9}{_limit(r['stability_Dh']):>10}"
              f"{_limit(r['monotone_Dh']):>10}")
    print("aliases: " + "; ".join(f"{', '.join(names)} = {name}" for name, names in aliases.items()))
    return EXIT_OK


def _integrator_spec(args):
    """The analyze argument (``NAME`` or ``NAME:KEY=VALUE,...``) with --beta/--gamma, checked here."""
    from .integrators import make_integrator
    spec = _parse_integrator(args.name, "analyze NAME")
    if args.beta is None and args.gamma is None:
        return spec
    if make_integrator(spec).name != "newmark":
        raise SceneError("--beta/--gamma apply to newmark only")
    spec = {"name": spec} if isinstance(spec, str) else dict(spec)
    spec.update({k: v for k, v in (("beta", args.beta), ("gamma", args.gamma)) if v is not None})
    try:
        make_integrator(spec)
    except SceneError as exc:
        raise SceneError(exc.message, key="--beta/--gamma") from None
    return spec


def _label(integ, spec) -> str:
    """An integrator's name, with its parameters when the spec gave any: newmark(beta=0.25, gamma=0.5)."""
    if isinstance(spec, str):
        return integ.name
    values = (f"{k}={v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else f"{k}={v}"
              for k, v in integ.params.items())
    return f"{integ.name}({', '.join(values)})"


def cmd_analyze(args) -> int:
    from . import analysis
    from .integrators import INTEGRATORS, make_integrator
    if not args.all and not args.name:
        raise SceneError("name an integrator or give --all")
    specs = list(INTEGRATORS) if args.all else [_integrator_spec(args)]
    out = _output(Path(args.output) if args.output else Path("out") / "analysis", True, bool(args.output))
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    head = (f"{'integrator':<30}{'order':>6}{'a=g err':>10}{'stable wh':>10}{'stable Dh':>10}{'monot. Dh':>10}"
            f"{'damp/T @wh=.5':>14}{'dT/T @wh=.5':>12}")
    print(head)
    print("-" * len(head))
    for spec in specs:
        integ = make_integrator(spec)
        label = _label(integ, spec)
        m = analysis.measure(spec)
        rows.append({"integrator": label, **{k: v for k, v in m.items()}, "declared": integ.describe()})
        print(f"{label:<30}{m['order']:>6.2f}{m['constant_acceleration_error']:>10.1e}"
              f"{_limit(m['stability_omega_h']):>10}{_limit(m['stability_Dh']):>10}{_limit(m['monotone_Dh']):>10}"
              f"{m['damping_per_period'][0.5]:>14.4f}{m['period_error'][0.5]:>12.4f}")
        if not args.no_plots:
            analysis.write_plots(spec, out / f"{label.replace(' ', '').replace(',', '_')}.png", label)
    (out / "analysis.json").write_text(json.dumps(rows, indent=2, default=lambda z: str(z)))
    print(f"wrote {out / 'analysis.json'}" + ("" if args.no_plots else " and one plot per integrator"))
    return EXIT_OK


def cmd_advise(args) -> int:
    from .scene import load_scene
    from .stability import advise
    scene = load_scene(args.scene, allow_python=args.allow_python)
    rows = advise(scene.system, fps=scene.run["fps"], safety=scene.run.get("safety", 0.5))
    print(_advise_header(scene.name, rows[0]))
    head = (f"{'integrator':<30}{'family':<10}{'dt spring':>11}{'dt damping':>11}{'dt stable':>11}"
            f"{'dt monotone':>12}{'dt auto':>10}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['integrator']:<30}{r['family']:<10}{_fmt(r['dt_spring']):>11}{_fmt(r['dt_damping']):>11}"
              f"{_fmt(r['dt_stable']):>11}{_fmt(r['dt_monotone']):>12}{_fmt(r['dt_auto']):>10}")
    return EXIT_OK


def _fmt(z):
    return "inf" if math.isinf(z) else ("never" if z == 0 else f"{z:.3g}")


def _advise_header(name: str, r0: dict) -> str:
    """The scene's time scales; a scene without stiffness (no springs) or without damping has no such scale."""
    w, d = r0["omega_max"], r0["damping_rate_max"]
    spring = f"omega_max = {w:.4g} rad/s (period {_fmt(2 * math.pi / w)} s)" if w > 0 else \
        "no springs or other stiffness (omega_max = 0)"
    damping = f"damping rate = {d:.4g} 1/s (time scale {_fmt(1 / d)} s)" if d > 0 else "no damping (rate 0)"
    scales = [f"{_fmt(r0[key])} s" for key, rate in (("resolve_spring", w), ("resolve_damping", d)) if rate > 0]
    resolve = f"; resolving {'them' if len(scales) > 1 else 'it'} takes dt ~ {' and '.join(scales)}" if scales else ""
    return f"{name}: {spring}, {damping}{resolve}"


def cmd_schema(args) -> int:
    from .schema import SCENE_SCHEMA
    print(json.dumps(SCENE_SCHEMA, indent=2))
    return EXIT_OK


def cmd_check(args) -> int:
    from .contact import ContactStage
    from .scene import load_scene
    scene = load_scene(args.scene, allow_python=args.allow_python)
    ContactStage(scene.system).check_start(scene.system.initial_state())  # warns of particles inside colliders
    d = scene.system.describe()
    print(f"{scene.name}: ok ({d['particles']} particles, {len(d['forces'])} forces, dim {d['dim']})")
    return EXIT_OK


def _allow_python(parser: argparse.ArgumentParser) -> None:
    """The consent a scene's ``type = "python"`` forces need to import their module (they run code)."""
    parser.add_argument("--allow-python", action="store_true",
                        help='let the scene\'s type = "python" forces import and run their module')


def build_parser() -> argparse.ArgumentParser:
    from ._version import __version__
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
    rd.add_argument("--fps", type=float, help="frame rate (default: the run's)")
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
    rs.add_argument("--until", type=_positive, help="run until this time (default: the run's duration)")
    rs.add_argument("--no-preview", action="store_true")
    rs.add_argument("-q", "--quiet", action="store_true")
    rs.set_defaults(func=cmd_resume)
    br = sub.add_parser("branch", help="a variation of a run from one of its frames, with changed scene keys")
    br.add_argument("trajectory", help="the run's output folder or trajectory.h5")
    br.add_argument("--at", type=float, required=True, help="the time of the frame to start from (s)")
    br.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a scene key path and its new value, e.g. forces[1].K=500 (repeatable)")
    br.add_argument("-o", "--output", required=True, help="the branch's output folder")
    br.add_argument("--until", type=_positive, help="run until this time (default: the run's duration)")
    br.add_argument("--no-preview", action="store_true")
    br.add_argument("-q", "--quiet", action="store_true")
    br.set_defaults(func=cmd_branch)
    c = sub.add_parser("check", help="validate a scene file without running it")
    c.add_argument("scene")
    _allow_python(c)
    c.set_defaults(func=cmd_check)
    from .sweeps.command import add_parser as add_sweep
    from .sweeps.compare import add_parser as add_compare
    add_sweep(sub, read_value=_option_value)
    add_compare(sub)
    return p


def main(argv=None) -> int:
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
