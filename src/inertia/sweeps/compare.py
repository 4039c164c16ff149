"""``inertia compare SCENE``: every integrator, and the implicit solver's variants (converged Newton, one
Newton iteration, local/global), at its advised stable step and at the scene's own step, run as a sweep; a
table of stability, wall time, steps, energy drift, damping against the most accurate run and strain."""
from __future__ import annotations

import math
from pathlib import Path

#: the solver variants compared on backward_euler: (label, newton_fixed_iterations, nonlinear_solver)
VARIANTS = (("newton, 1 iteration", 1, None), ("local/global", None, "local_global"))
AXES = ("run.integrator", "run.dt", "run.newton_fixed_iterations", "run.nonlinear_solver")


def compare_axes(scene) -> dict:
    """The zipped axes of the comparison: one cell per (integrator or variant, step), steps deduplicated.

    Args:
        scene: A TOML path, a built-in scene name or a scene dict.

    Returns:
        ``{key path: values}``, every axis of the same length, for ``sweep(..., zip=True)``.
    """
    from ..integrators import INTEGRATORS
    from ..stability import advise
    from .grid import build_scene, read_scene
    data, name, base_dir = read_scene(scene)
    loaded = build_scene(data, name, base_dir)
    own = loaded.run["dt"]
    advised = {r["integrator"]: r["dt_auto"] for r in advise(loaded.system, fps=loaded.run["fps"],
                                                             safety=loaded.run.get("safety", 0.5))}
    runs = [(n, None, None) for n in INTEGRATORS] + [("backward_euler", k, s) for _, k, s in VARIANTS]
    axes: dict[str, list] = {key: [] for key in AXES}
    for integrator, iterations, solver in runs:
        steps, best = [own], advised.get(integrator, 0.0)
        if best > 0.0 and (own == "auto" or not math.isclose(best, own)):
            steps.append(best)
        for dt in steps:
            for key, value in zip(AXES, (integrator, dt, iterations, solver)):
                axes[key].append(value)
    return axes


def variant(row: dict) -> str:
    """The run's name in the table: the integrator, with its solver variant.

    Args:
        row: One row of the sweep's table, as a dict.

    Returns:
        The name.
    """
    given = [None if v is None or (isinstance(v, float) and math.isnan(v)) else v
             for v in (row.get("run.newton_fixed_iterations"), row.get("run.nonlinear_solver"))]
    for label, iterations, solver in VARIANTS:
        if given == [iterations, solver]:
            return f"{row['run.integrator']} ({label})"
    return str(row["run.integrator"])


def add_comparison(df):
    """The table with the columns ``variant``, ``stable`` and ``damping_vs_reference``.

    ``damping_vs_reference`` is (E_final of the reference - E_final) / |E_initial|, the reference being the stable
    run of the highest order (then the smallest step).

    Args:
        df: The sweep's table (a pandas DataFrame).

    Returns:
        The table with the added columns (the reference's name in ``attrs["reference"]`` when there is one).
    """
    from ..integrators import make_integrator
    df = df.copy()
    df.insert(1, "variant", [variant(r) for r in df.to_dict("records")])
    df["stable"] = df["status"] == "ok"
    done = df[df["stable"]]
    if len(done):
        order = [make_integrator(n).describe()["order"] for n in done["run.integrator"]]
        ref = done.assign(_order=order).sort_values(["_order", "dt"], ascending=[False, True]).iloc[0]
        scale = abs(ref["energy_initial"]) or 1.0
        df["damping_vs_reference"] = (ref["energy_final"] - df["energy_final"]) / scale
        df.attrs["reference"] = f"{ref['variant']} at dt = {ref['dt']:g} s"
    return df


def cmd_compare(args) -> int:
    """Run ``inertia compare``: the comparison sweep, then its table printed and written to compare.csv.

    Args:
        args: The parsed command line (argparse namespace of the ``compare`` subcommand).

    Returns:
        The exit status, 0.
    """
    from contextlib import nullcontext

    from . import require_extra, sweep
    from .engine import remote_client
    require_extra()
    axes = compare_axes(args.scene)
    output = Path(args.output or Path("out") / f"compare-{Path(args.scene).stem}")
    with remote_client(args.scheduler) if args.scheduler else nullcontext() as client:
        df = sweep(args.scene, axes, out=output, client=client, zip=True, workers=args.workers,
                   progress=None if not args.quiet else False)
    df = add_comparison(df)
    df.to_csv(output / "compare.csv", index=False)
    cols = [("variant", 42, "s"), ("dt", 10, ".3g"), ("stable", 7, ""), ("wall_s", 8, ".3f"),
            ("steps", 8, ".0f"), ("energy_drift_rel", 12, ".3g"), ("damping_vs_reference", 12, ".3g"),
            ("max_strain", 12, ".3g")]
    heads = ["integrator", "dt", "stable", "wall s", "steps", "drift/E0", "damping", "max strain"]
    print("".join(f"{h:<{w}}" if i == 0 else f"{h:>{w}}" for i, (h, (_, w, _)) in enumerate(zip(heads, cols))))
    for row in df.to_dict("records"):
        cells = []
        for i, (key, width, fmt) in enumerate(cols):
            value = row.get(key)
            text = "" if value is None or (isinstance(value, float) and math.isnan(value)) else \
                ("yes" if value else "NO") if key == "stable" else format(value, fmt) if fmt else str(value)
            cells.append(f"{text:<{width}}" if i == 0 else f"{text:>{width}}")
        print("".join(cells))
    if "reference" in df.attrs:
        print(f"damping: energy lost beyond the reference run ({df.attrs['reference']}), over |E0|")
    print(f"wrote {output / 'compare.csv'}, {output / 'contact-sheet.png'} and {output / 'sweep.html'}")
    return 0


def add_parser(sub) -> None:
    """Add the ``compare`` subcommand's arguments.

    Args:
        sub: The argparse subparsers object to add it to.
    """
    from .command import workers
    c = sub.add_parser("compare", help="every integrator and solver variant on a scene, as a sweep")
    c.add_argument("scene", help="a scene file or a built-in scene name")
    c.add_argument("-o", "--output", help="output folder (default out/compare-SCENE)")
    c.add_argument("--workers", type=workers, help="worker processes of the embedded cluster (default: the cores)")
    c.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on an existing Dask cluster")
    c.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    c.set_defaults(func=cmd_compare)
