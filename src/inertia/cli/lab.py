"""The integrator lab's commands: integrators, analyze, advise."""
from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import SceneError
from ._common import EXIT_OK, _output, _parse_integrator


def cmd_integrators(args) -> int:
    """``inertia integrators [--json]``: every registered integrator with its declared properties (order,
    family, exactness for constant acceleration, the stability and monotonicity limits in omega h and D h,
    damping) and the aliases.

    Args:
        args: the parsed ``integrators`` arguments: ``json`` (print JSON, limits that do not exist as "inf").

    Returns:
        The exit code, 0.
    """
    from ..integrators import INTEGRATORS
    from ..integrators.base import ALIASES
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


def _limit(z):
    return "always" if math.isinf(z) else ("never" if z == 0 else f"{z:.3g}")


def _integrator_spec(args):
    """The analyze argument (``NAME`` or ``NAME:KEY=VALUE,...``) with --beta/--gamma, checked here."""
    from ..integrators import make_integrator
    spec = _parse_integrator(args.name, "analyze NAME")
    if args.beta is None and args.gamma is None:
        return spec
    if make_integrator(spec).name != "newmark":
        raise SceneError("--beta/--gamma apply to newmark only")
    spec = {"name": spec} if isinstance(spec, str) else dict(spec)
    for key in ("beta", "gamma"):
        if getattr(args, key) is not None and key in spec:
            raise SceneError(f"{key} is given twice: in {args.name} and as --{key}", key="--beta/--gamma")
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
    """``inertia analyze NAME | --all``: measure integrators on the seed's three test equations
    (``inertia.analysis.measure``): the convergence order, the error at constant acceleration, the
    stability and monotonicity limits, and the damping and period error per period at omega h = 0.5.

    Writes analysis.json and (unless ``--no-plots``) one plot per integrator into the output folder.

    Args:
        args: the parsed ``analyze`` arguments: ``name`` (``NAME`` or ``NAME:KEY=VALUE,...``), ``beta`` and
            ``gamma`` (Newmark's), ``all``, ``output`` (default out/analysis), ``no_plots``.

    Returns:
        The exit code, 0.

    Raises:
        SceneError: no integrator named, an unknown one or a bad parameter (blamed on the argument), or
            ``--beta``/``--gamma`` for a method other than newmark.
    """
    from .. import analysis
    from ..integrators import INTEGRATORS, make_integrator
    if not args.all and not args.name:
        raise SceneError("name an integrator or give --all")
    if args.all and args.name:
        raise SceneError(f"name an integrator ({args.name}) or give --all, not both")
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
    """``inertia advise SCENE``: the scene's time scales (its stiffest omega, rad/s, and largest damping rate,
    1/s) and, for every integrator, its largest stable and monotone step on the scene and what ``dt = "auto"``
    takes, s (``inertia.stability.advise``).

    Args:
        args: the parsed ``advise`` arguments: ``scene``, ``allow_python``.

    Returns:
        The exit code, 0.
    """
    from ..scene import load_scene
    from ..stability import advise, explicit_note
    scene = load_scene(args.scene, allow_python=args.allow_python)
    rows = advise(scene.system, fps=scene.run["fps"], safety=scene.run.get("safety", 0.5))
    print(_advise_header(scene.name, rows[0]))
    if (note := explicit_note(scene.system)) is not None:
        print(note)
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
