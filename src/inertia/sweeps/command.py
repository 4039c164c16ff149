"""``inertia sweep``: the axes from --set / --integrator / --dt, or a sweep TOML file ([sweep] with the scene,
the axes and the outputs), run by ``inertia.sweeps.sweep``."""
from __future__ import annotations

import tomllib
from pathlib import Path

from ..errors import InertiaError, SceneError


def workers(text: str) -> int:
    """argparse type of --workers: a whole number >= 1 (the option is named in argparse's message)."""
    import argparse
    try:
        k = int(text)
    except ValueError:
        k = 0
    if k < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}")
    return k


def split_values(text: str) -> list[str]:
    """``V1,V2,...`` split at its commas outside [...], {...} and quotes, so that a TOML array, inline table or
    string with commas in it is one value."""
    parts, depth, quote, start = [], 0, "", 0
    for i, c in enumerate(text):
        if quote:
            quote = "" if c == quote and (quote == "'" or text[i - 1] != "\\") else quote
        elif c in "\"'":
            quote = c
        elif c in "[{":
            depth += 1
        elif c in "]}":
            depth -= 1
        elif c == "," and depth == 0:
            parts.append(text[start:i].strip())
            start = i + 1
    return parts + [text[start:].strip()]


def integrator_axis(text: str, read_integrator) -> list:
    """``A,B:KEY=VALUE,KEY=VALUE,...`` as the integrator specs of an axis: a piece with ``=`` and no ``:`` is
    one more parameter of the integrator before it, each integrator read by ``read_integrator`` (the
    ``NAME[:KEY=VALUE,...]`` of ``inertia run --integrator``)."""
    specs: list[str] = []
    for piece in split_values(text):
        if specs and "=" in piece and ":" not in piece:
            specs[-1] += "," + piece
        else:
            specs.append(piece)
    return [read_integrator(spec, "--integrator") for spec in specs]


def parse_set(item: str, read_value) -> tuple[str, list]:
    """``KEY=V1,V2,...`` as (KEY, [V1, V2, ...]).

    Args:
        item: One ``--set`` argument.
        read_value: The command line's reader of one value string.

    Returns:
        The key path and its values.

    Raises:
        SceneError: When ``item`` is not ``KEY=V1,V2,...``.
    """
    key, eq, values = item.partition("=")
    if not (key.strip() and eq and values.strip()):
        raise SceneError(f"expected KEY=V1,V2,..., got {item!r}", key="--set")
    return key.strip(), [read_value(v) for v in split_values(values)]


def sweep_file(path: Path) -> dict | None:
    """The [sweep] table of a sweep TOML file (its scene path made relative to the file), or None when
    ``path`` is a scene."""
    if path.suffix != ".toml" or not path.is_file():
        return None
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError:
        return None  # a scene file's syntax error is reported by the scene loader
    spec = data.get("sweep")
    if not isinstance(spec, dict):
        return None
    known = {"scene", "axes", "zip", "outputs", "output", "keep_trajectories", "frame_time", "workers"}
    for key in spec:
        if key not in known:
            raise SceneError(f"unknown key; known keys here: {', '.join(sorted(known))}", key=f"sweep.{key}",
                             file=str(path))
    if "scene" not in spec or not isinstance(spec.get("axes"), dict) or not spec["axes"]:
        raise SceneError("a sweep file needs scene = \"...\" and a [sweep.axes] table of KEY = [values]",
                         key="sweep", file=str(path))
    scene = Path(spec["scene"])
    if not scene.is_absolute() and (path.parent / scene).is_file():
        spec["scene"] = str(path.parent / scene)
    for key, values in spec["axes"].items():
        if not isinstance(values, list):
            raise SceneError("an axis is a list of values", key=f"sweep.axes.{key}", file=str(path))
    return spec


def cmd_sweep(args) -> int:
    """Run ``inertia sweep``: build the axes from the arguments (or the sweep file), run them, print the counts.

    Args:
        args: The parsed command line (argparse namespace of the ``sweep`` subcommand).

    Returns:
        The exit status, 0.
    """
    from . import OUTPUTS, require_extra, sweep
    require_extra()
    spec = sweep_file(Path(args.scene)) or {"scene": args.scene, "axes": {}}
    axes = dict(spec["axes"])
    for item in args.set or []:
        key, values = parse_set(item, args.read_value)
        axes[key] = values
    if args.integrator:
        axes["run.integrator"] = integrator_axis(args.integrator, args.read_integrator)
    if args.dt:
        axes["run.dt"] = [args.read_value(v) for v in split_values(args.dt)]
    if not axes:
        raise SceneError("give at least one axis: --set KEY=V1,V2, --integrator A,B or --dt D1,D2")
    output = args.output or spec.get("output")
    if not output:
        raise InertiaError("-o DIR: name the sweep's output folder")
    if Path(output).exists() and not Path(output).is_dir():
        raise InertiaError(f"-o: {output} is a file, not a folder")
    if args.scheduler:
        from .engine import remote_client
        client_cm = remote_client(args.scheduler)
    else:
        from contextlib import nullcontext
        client_cm = nullcontext()
    with client_cm as client:
        df = sweep(spec["scene"], axes, out=output, client=client, zip=args.zip or spec.get("zip", False),
                   allow_python=args.allow_python,
                   keep_trajectories=args.keep_trajectories or spec.get("keep_trajectories", False),
                   workers=args.workers or spec.get("workers"), frame_time=args.frame_time or spec.get("frame_time"),
                   outputs=spec.get("outputs", OUTPUTS), progress=None if not args.quiet else False)
    counts = df["status"].value_counts().to_dict() if len(df) else {}
    if not args.quiet:
        print(f"{len(df)} cells: " + ", ".join(f"{counts.get(s, 0)} {s}" for s in ("ok", "diverged", "failed")))
        print(f"wrote {Path(output) / 'sweep.csv'} and the cells in {Path(output) / 'runs'}")
    return 0


def add_parser(sub, read_value, read_integrator) -> None:
    """The ``sweep`` subcommand's arguments; ``read_value`` reads a value given on the command line and
    ``read_integrator(text, option)`` an integrator's ``NAME[:KEY=VALUE,...]``."""
    s = sub.add_parser("sweep", help="run a scene over a grid of values, integrators and steps (on Dask)")
    s.add_argument("scene", help="a scene file, a built-in scene name, or a sweep TOML file ([sweep])")
    s.add_argument("--allow-python", action="store_true",
                   help='let the scene\'s type = "python" forces import and run their module')
    s.add_argument("--set", action="append", metavar="KEY=V1,V2,...",
                   help="an axis: a scene key path (forces[1].K, grid[0].damping, run.dt) and its values")
    s.add_argument("--integrator", metavar="A,B:KEY=VALUE,...", help="an axis of integrators, with parameters "
                   "as for run: rk4,newmark:beta=0.3,gamma=0.6")
    s.add_argument("--dt", metavar="D1,D2,...", help="an axis of steps (s)")
    s.add_argument("--zip", action="store_true", help="pair the axes' values instead of every combination")
    s.add_argument("-o", "--output", help="output folder (sweep.csv, contact-sheet.png, sweep.html, runs/)")
    s.add_argument("--workers", type=workers, help="worker processes of the embedded cluster (default: the cores)")
    s.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on an existing Dask cluster")
    s.add_argument("--keep-trajectories", action="store_true", help="keep runs/CELL/trajectory.h5")
    s.add_argument("--frame-time", type=float, help="the contact sheet's time (s; default the last frame)")
    s.add_argument("-q", "--quiet", action="store_true", help="no progress bar or report")
    s.set_defaults(func=cmd_sweep, read_value=read_value, read_integrator=read_integrator)
