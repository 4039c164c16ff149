"""The ``inertia`` command line. Exit codes: 0 success, 2 bad input, 3 the run diverged."""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from .errors import SceneError
from .output.export import FORMATS, export
from .output.plots import PLOTS, plot

EXIT_OK, EXIT_BAD_INPUT, EXIT_DIVERGED = 0, 2, 3


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # usage errors are bad input too
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _limit(z):
    return "always" if math.isinf(z) else ("never" if z == 0 else f"{z:.3g}")


def cmd_run(args) -> int:
    from .api import simulate
    from .scene import DEFAULT_SCENE, load_scene
    scene = load_scene(args.scene or DEFAULT_SCENE,
                       {"integrator": args.integrator, "dt": args.dt, "duration": args.duration, "fps": args.fps})
    out = Path(args.output) if args.output else Path("out") / scene.name
    traj, summary, failure = simulate(scene, out, progress=None if not args.quiet else False,
                                      preview=not args.no_preview)
    if failure is not None:
        print(f"inertia: {failure}", file=sys.stderr)
        print(f"inertia: frames up to the divergence are in {out / 'trajectory.h5'}", file=sys.stderr)
        return EXIT_DIVERGED
    if not args.no_movie:
        from .output.movie import render
        render(traj, out / "movie.mp4", progress=None if not args.quiet else False)
    if not args.quiet:
        print(f"{scene.name}: {summary['particles']} particles, {summary['steps']} steps of {summary['integrator']} "
              f"(dt {summary['dt']:g} s) in {summary['wall_s']:.2f} s; {summary['frames']} frames")
        files = ["trajectory.h5", "summary.json"] + ([] if args.no_preview else ["preview.png"]) \
            + ([] if args.no_movie else ["movie.mp4"])
        print("wrote " + ", ".join(str(out / f) for f in files))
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
    traj = _read(args.trajectory)
    out = Path(args.output) if args.output else Path(args.trajectory).with_name("movie.mp4")
    n = render(traj, out, fps=args.fps, size=_size(args.size), progress=None)
    print(f"wrote {out} ({n} frames)")
    return EXIT_OK


def cmd_plot(args) -> int:
    traj = _read(args.trajectory)
    out = Path(args.output) if args.output else Path(args.trajectory).with_name(f"{args.what}.png")
    plot(traj, out, args.what, args.particles)
    print(f"wrote {out}")
    return EXIT_OK


def cmd_view(args) -> int:
    from .output.viewer import write_view
    traj = _read(args.trajectory)
    out = Path(args.output) if args.output else Path(args.trajectory).with_name("view.html")
    write_view(traj, out)
    print(f"wrote {out} (open it in a browser; no network needed)")
    return EXIT_OK


def cmd_export(args) -> int:
    traj = _read(args.trajectory)
    written = export(traj, args.output, args.format)
    print(f"wrote {written}")
    return EXIT_OK


def cmd_scenes(args) -> int:
    import tomllib

    from .scene import DEFAULT_SCENE, builtin_scenes
    for name, path in builtin_scenes().items():
        desc = tomllib.loads(path.read_text()).get("description", "")
        print(f"{name:<12}{'(default) ' if name == DEFAULT_SCENE else ''}{desc}")
    return EXIT_OK


def cmd_integrators(args) -> int:
    from .integrators import INTEGRATORS
    rows = [cls().describe() for cls in INTEGRATORS.values()]
    if args.json:  # limits that do not exist are "inf" (JSON has no infinity)
        print(json.dumps([{k: ("inf" if isinstance(v, float) and math.isinf(v) else v) for k, v in r.items()}
                          for r in rows], indent=2))
        return EXIT_OK
    head = f"{'name':<28}{'order':>5}  {'family':<9}{'a=g exact':<10}{'stable wh':>10}{'damping':>9}" \
           f"{'stable Dh':>10}{'monot. Dh':>10}"
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['name']:<28}{r['order']:>5}  {r['family']:<9}{'yes' if r['exact_constant_acceleration'] else 'no':<10}"
              f"{_limit(r['stability_omega_h']):>10}{r['damping']:>9}{_limit(r['stability_Dh']):>10}"
              f"{_limit(r['monotone_Dh']):>10}")
    return EXIT_OK


def _integrator_spec(args):
    if args.beta is None and args.gamma is None:
        return args.name
    if args.name != "newmark":
        raise SceneError("--beta/--gamma apply to newmark only")
    spec = {"name": "newmark"}
    if args.beta is not None:
        spec["beta"] = args.beta
    if args.gamma is not None:
        spec["gamma"] = args.gamma
    return spec


def cmd_analyze(args) -> int:
    from . import analysis
    from .integrators import INTEGRATORS, make_integrator
    if not args.all and not args.name:
        raise SceneError("name an integrator or give --all")
    specs = list(INTEGRATORS) if args.all else [_integrator_spec(args)]
    out = Path(args.output) if args.output else Path("out") / "analysis"
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    head = (f"{'integrator':<30}{'order':>6}{'a=g err':>10}{'stable wh':>10}{'stable Dh':>10}{'monot. Dh':>10}"
            f"{'damp/T @wh=.5':>14}{'dT/T @wh=.5':>12}")
    print(head)
    print("-" * len(head))
    for spec in specs:
        integ = make_integrator(spec)
        label = integ.name if isinstance(spec, str) else f"newmark(beta={integ.beta:g}, gamma={integ.gamma:g})"
        m = analysis.measure(spec)
        rows.append({"integrator": label, **{k: v for k, v in m.items()}, "declared": integ.describe()})
        print(f"{label:<30}{m['order']:>6.2f}{m['constant_acceleration_error']:>10.1e}{_limit(m['stability_omega_h']):>10}"
              f"{_limit(m['stability_Dh']):>10}{_limit(m['monotone_Dh']):>10}{m['damping_per_period'][0.5]:>14.4f}"
              f"{m['period_error'][0.5]:>12.4f}")
        if not args.no_plots:
            analysis.write_plots(spec, out / f"{label.replace(' ', '').replace(',', '_')}.png", label)
    (out / "analysis.json").write_text(json.dumps(rows, indent=2, default=lambda z: str(z)))
    print(f"wrote {out / 'analysis.json'}" + ("" if args.no_plots else " and one plot per integrator"))
    return EXIT_OK


def cmd_advise(args) -> int:
    from .scene import load_scene
    from .stability import advise
    scene = load_scene(args.scene)
    rows = advise(scene.system, fps=scene.run["fps"], safety=scene.run.get("safety", 0.5))
    r0 = rows[0]
    print(f"{scene.name}: omega_max = {r0['omega_max']:.4g} rad/s (period {_fmt(2 * math.pi / r0['omega_max'])} s), "
          f"damping rate = {r0['damping_rate_max']:.4g} 1/s (time scale {_fmt(1 / r0['damping_rate_max'])} s); "
          f"resolving them takes dt ~ {_fmt(r0['resolve_spring'])} s and {_fmt(r0['resolve_damping'])} s")
    head = f"{'integrator':<30}{'family':<10}{'dt spring':>11}{'dt damping':>11}{'dt stable':>11}{'dt monotone':>12}{'dt auto':>10}"
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['integrator']:<30}{r['family']:<10}{_fmt(r['dt_spring']):>11}{_fmt(r['dt_damping']):>11}"
              f"{_fmt(r['dt_stable']):>11}{_fmt(r['dt_monotone']):>12}{_fmt(r['dt_auto']):>10}")
    return EXIT_OK


def _fmt(z):
    return "inf" if math.isinf(z) else ("never" if z == 0 else f"{z:.3g}")


def cmd_schema(args) -> int:
    from .schema import SCENE_SCHEMA
    print(json.dumps(SCENE_SCHEMA, indent=2))
    return EXIT_OK


def cmd_check(args) -> int:
    from .scene import load_scene
    scene = load_scene(args.scene)
    d = scene.system.describe()
    print(f"{scene.name}: ok ({d['particles']} particles, {len(d['forces'])} forces, dim {d['dim']})")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    from . import __version__
    p = _Parser(prog="inertia", description="Particle-based physics animation.")
    p.add_argument("--version", action="version", version=f"inertia {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    r = sub.add_parser("run", help="run a scene (default: the built-in cloth) and write its outputs")
    r.add_argument("scene", nargs="?", help="a scene file (TOML) or a built-in scene name")
    r.add_argument("-o", "--output", help="output folder (default out/SCENE_NAME)")
    r.add_argument("--integrator", help="override [run] integrator")
    r.add_argument("--dt", type=float, help="override [run] dt (s)")
    r.add_argument("--duration", type=float, help="override [run] duration (s)")
    r.add_argument("--fps", type=float, help="override [run] fps")
    r.add_argument("--no-preview", action="store_true", help="skip preview.png")
    r.add_argument("--no-movie", action="store_true", help="skip movie.mp4")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar or report")
    r.set_defaults(func=cmd_run)
    sub.add_parser("scenes", help="list the built-in scenes").set_defaults(func=cmd_scenes)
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
    a.add_argument("name", nargs="?", help="integrator name (see `inertia integrators`)")
    a.add_argument("--beta", type=float, help="Newmark beta")
    a.add_argument("--gamma", type=float, help="Newmark gamma")
    a.add_argument("--all", action="store_true", help="every integrator, one table")
    a.add_argument("-o", "--output", help="folder for analysis.json and the plots (default out/analysis)")
    a.add_argument("--no-plots", action="store_true")
    a.set_defaults(func=cmd_analyze)
    ad = sub.add_parser("advise", help="the largest stable step of every integrator on a scene")
    ad.add_argument("scene")
    ad.set_defaults(func=cmd_advise)
    sub.add_parser("schema", help="print the scene JSON Schema").set_defaults(func=cmd_schema)
    c = sub.add_parser("check", help="validate a scene file without running it")
    c.add_argument("scene")
    c.set_defaults(func=cmd_check)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    import warnings

    from .errors import InertiaError

    def show(message, category, *rest, **kw):
        print(f"inertia: warning: {message}", file=sys.stderr)

    warnings.showwarning = show
    try:
        return args.func(args)
    except InertiaError as exc:
        print(f"inertia: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"inertia: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("inertia: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
