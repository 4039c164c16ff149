"""Scene files (TOML) and scene dicts: parse, validate against the schema, build a System.

Every mistake raises a SceneError naming the file, the key path (``forces[2].K``) and, where it can be found,
the line."""
from __future__ import annotations

import contextlib
import copy
import importlib
import math
import os
import re
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

from . import bodies
from .colliders import build_collider
from ._toml_lines import key_lines, locate
from .errors import SceneError, under_key
from .forces import FORCE_TYPES, Force
from .integrators import make_integrator
from .schema import key_path, schema_errors
from .system import System

SCENES_DIR = Path(__file__).parent / "scenes"
DEFAULT_SCENE = "cloth"
RUN_DEFAULTS = {"integrator": "staggered_symplectic_euler", "dt": 1e-3, "duration": 2.0, "fps": 60.0}
INT64_MAX = 2**63 - 1
MAX_STEPS = 1e9
#: the peak memory of a run per particle (state, forces, springs and, for implicit and mixed integrators, the
#: sparse Jacobian and its factorisation), rounded up from cloth grids; docs/scene-format.md states the rule
BYTES_PER_PARTICLE = {"explicit": 8 * 1024, "implicit": 32 * 1024, "mixed": 32 * 1024}
MEMORY_FRACTION = 0.8  # a scene may take at most this share of the machine's physical memory


@dataclass
class Scene:
    """A scene to run: its System, run settings and the validated data it was built from (none for a System)."""

    name: str
    data: dict
    system: System
    run: dict
    file: str | None = None
    folder: str | None = None   # where its mesh paths and python force modules are looked up


def builtin_scenes() -> dict[str, Path]:
    """The built-in scenes: name -> path of its TOML file (what ``inertia scenes`` lists)."""
    return {p.stem: p for p in sorted(SCENES_DIR.glob("*.toml"))}


def _nonfinite(obj, path=()):
    """The key paths of every NaN or infinity in ``obj``, in order."""
    if isinstance(obj, float) and not math.isfinite(obj):
        yield path
    elif isinstance(obj, (dict, list)):
        for k, v in obj.items() if isinstance(obj, dict) else enumerate(obj):
            yield from _nonfinite(v, path + (k,))


def _huge_ints(obj, path=()):
    """The key paths of every integer of ``obj`` beyond 64 bits, in order."""
    if isinstance(obj, int) and not isinstance(obj, bool) and abs(obj) > INT64_MAX:
        yield path
    elif isinstance(obj, (dict, list)):
        for k, v in obj.items() if isinstance(obj, dict) else enumerate(obj):
            yield from _huge_ints(v, path + (k,))


def _order(obj, path=(), out=None) -> dict[tuple, int]:
    """The position of every key path of ``obj`` in a depth-first walk (the order the file writes them)."""
    out = {} if out is None else out
    out[path] = len(out)
    if isinstance(obj, (dict, list)):
        for k, v in obj.items() if isinstance(obj, dict) else enumerate(obj):
            _order(v, path + (k,), out)
    return out


def _python_force(spec: dict, base_dir: Path | None) -> Force:
    module_name, cls_name = spec["class"].split(":")
    added = None
    if base_dir is not None and str(base_dir) not in sys.path:
        sys.path.insert(0, str(base_dir))
        added = str(base_dir)
    try:
        module = importlib.import_module(module_name)
        cls = getattr(module, cls_name)
    except (ImportError, AttributeError) as exc:
        raise SceneError(f"cannot load {spec['class']!r}: {exc}", key="class") from None
    finally:
        if added:
            sys.path.remove(added)
    if not (isinstance(cls, type) and issubclass(cls, Force)):
        raise SceneError(f"{spec['class']!r} is not a subclass of inertia.Force", key="class")
    try:
        return cls(**spec.get("params", {}))
    except TypeError as exc:
        raise SceneError(f"bad params for {spec['class']}: {exc}", key="params") from None


PYTHON_CONSENT = ("a python force imports and runs code ({cls}); load the scene with --allow-python (CLI) or "
                  "allow_python=True (API) if you trust it")


def _python_refusals(data: dict) -> list[SceneError]:
    """A SceneError at every ``type = "python"`` force of ``data``: nothing is imported without consent."""
    return [SceneError(PYTHON_CONSENT.format(cls=spec.get("class")), key=f"forces[{i}].type")
            for i, spec in enumerate(data.get("forces", [])) if spec.get("type") == "python"]


def _build_force(system: System, spec: dict, base_dir: Path | None) -> Force:
    """A force from its ``[[forces]]`` table: a class of FORCE_TYPES, or a user's ``type = "python"`` class."""
    kind = spec["type"]
    params = {k: v for k, v in spec.items() if k != "type"}
    if kind == "python":
        return _python_force(params, base_dir)
    cls = FORCE_TYPES.get(kind)
    if cls is None:  # pragma: no cover - the schema catches it
        raise SceneError(f"unknown force type {kind!r}", key="type")
    return cls.from_scene(params, system, base_dir)


@contextlib.contextmanager
def _building(prefix: str):
    """Errors from building one table of a scene, as SceneErrors at its key: its own SceneErrors (under_key),
    and the ValueError / TypeError of a value the schema cannot judge (keyframe rows of two lengths)."""
    with under_key(prefix):
        try:
            yield
        except SceneError:
            raise
        except (ValueError, TypeError, IndexError, OverflowError) as exc:
            raise SceneError(f"invalid value ({exc})") from None


def build_system(data: dict, base_dir: Path | None = None, *, allow_python: bool = False) -> System:
    """The System of a resolved scene dict (its particles, bodies, forces and colliders), finalized.

    Every table is built even where an earlier one failed, and their mistakes are raised together (one
    SceneError, ``SceneError.several``); a force's mistake is left out where it names a body or a collider
    that failed (it follows from that one).

    Args:
        data: the scene's data, schema-checked.
        base_dir: the scene file's folder (for meshes and ``type = "python"`` forces), None for a dict.
        allow_python: let ``type = "python"`` forces import their module.
    """
    errors: list[SceneError] = []
    if not allow_python:
        errors += _python_refusals(data)
    system = System(data.get("dim", 3))
    failed: set = set()  # the names of the bodies and the indices of the colliders that failed

    def attempt(prefix: str, build, failure=None) -> None:
        try:
            with _building(prefix):
                build()
        except SceneError as exc:
            errors.extend(exc.errors or (exc,))
            if failure is not None:
                failed.add(failure)

    placed = []  # (group, index, point) of the pins held at a point of their own
    for i, spec in enumerate(data.get("particles", [])):
        spec = _pins_at(spec, f"particles[{i}]", system.dim, placed, errors)
        attempt(f"particles[{i}]", lambda spec=spec: system.add_particles(
            spec["x"], spec.get("v"), spec.get("mass", 1.0), spec.get("pinned", []), name=spec["name"]),
            spec["name"])
    for table, add in (("grid", bodies.add_grid), ("chain", bodies.add_chain)):
        for i, spec in enumerate(data.get(table, [])):
            before = len(system.forces)
            spec = _pins_at(spec, f"{table}[{i}]", system.dim, placed, errors)
            attempt(f"{table}[{i}]", lambda add=add, spec=spec: add(system, **spec), spec["name"])
            for k in range(before, len(system.forces)):
                system.provenance[k] = f"{table}[{i}]"
    for i, spec in enumerate(data.get("cloud", [])):
        attempt(f"cloud[{i}]", lambda spec=spec: _add_cloud(system, spec), spec["name"])
    for i, spec in enumerate(data.get("colliders", [])):
        attempt(f"colliders[{i}]", lambda spec=spec: system.add_collider(build_collider(spec, system.dim, base_dir)),
                ("collider", i))
    for i, spec in enumerate(data.get("forces", [])):
        if spec["type"] == "python" and not allow_python:
            continue  # refused above
        reported = len(errors)
        attempt(f"forces[{i}]", lambda i=i, spec=spec: system.add_force(_build_force(system, spec, base_dir),
                                                                        key=f"forces[{i}]"))
        if failed & _names(spec):
            del errors[reported:]
    try:
        system.finalize()
    except SceneError as exc:
        forces = data.get("forces", [])
        for err in exc.errors or (exc,):  # those that follow from a failed table are left out
            i = re.match(r"forces\[(\d+)\]", err.key or "")
            if not failed or (not failed & _names(forces[int(i.group(1))]) if i else err.key is not None):
                errors.append(err)
    if errors:
        raise SceneError.several(errors)
    for name, index, point in placed:  # after the springs took their rest lengths from the layout
        system.x0[system.groups[name][index]] = point
    return system


def _pins_at(spec: dict, prefix: str, dim: int, placed: list, errors: list) -> dict:
    """A body's table with its pins held at a point (``{index, at}``) as plain indices, their (group, index,
    point) appended to ``placed`` and a point of the wrong dimension to ``errors``."""
    pins = spec.get("pinned", [])
    if not any(isinstance(p, dict) for p in pins):
        return spec
    for k, p in enumerate(pins):
        if isinstance(p, dict) and len(p["at"]) != dim:
            errors.append(SceneError(f"must have {dim} components, got {len(p['at'])}", key=f"{prefix}.pinned[{k}].at"))
        elif isinstance(p, dict):
            placed.append((spec["name"], p["index"], p["at"]))
    return {**spec, "pinned": [p["index"] if isinstance(p, dict) else p for p in pins]}


def _add_cloud(system: System, spec: dict) -> None:
    spec = dict(spec)
    box, ball = spec.pop("box", None), spec.pop("ball", None)
    bodies.add_cloud(system, box=None if box is None else (box["min"], box["max"]),
                     ball=None if ball is None else (ball["center"], ball["radius"]), **spec)


def _names(spec: dict) -> set:
    """The body names (every string in it) and the collider (``("collider", k)``) a force's table refers to."""
    out = {("collider", spec["collider"])} if isinstance(spec.get("collider"), int) else set()
    stack = list(spec.values())
    while stack:
        item = stack.pop()
        if isinstance(item, str):
            out.add(item)
        elif isinstance(item, (list, dict)):
            stack.extend(item.values() if isinstance(item, dict) else item)
    return out


def resolve(data: dict, name: str | None = None) -> dict:
    """The scene dict with its defaults filled in (``run``, ``dim``, ``name``), checked against the schema.

    Args:
        data: the scene's keys as read from TOML (or given as a dict).
        name: the name to use when the data has none (default "scene").

    Raises:
        SceneError: every mistake found (``SceneError.several``).
    """
    out, errors = _resolved(data, name)
    if errors:
        raise SceneError.several(errors)
    return out


def _resolved(data: dict, name: str | None) -> tuple[dict, list[SceneError]]:
    """resolve's dict, and the mistakes that do not stop the System being built from it (an unknown integrator);
    the others are raised, together."""
    if not isinstance(data, dict):
        raise SceneError("a scene must be a table (dict)")
    nonfinite = list(_nonfinite(data))
    huge = list(_huge_ints(data))
    errors = [(path, SceneError("must be a finite number (found NaN or infinity)", key=key_path(path)))
              for path in nonfinite]
    errors += [(path, SceneError(f"integer beyond 64 bits ({_short(data, path)})", key=key_path(path)))
               for path in huge]
    # a non-finite number also fails its schema check (nan >= 0 is false): report it once, as non-finite
    errors += [(path, err) for path, err in schema_errors(data)
               if not any(bad[:len(path)] == path for bad in nonfinite + huge)]
    if errors:
        order = _order(data)

        def position(path):  # of the key, or of its table where the key is missing
            return next(order[path[:k]] for k in range(len(path), -1, -1) if path[:k] in order)

        errors.sort(key=lambda e: position(e[0]))
        raise SceneError.several([err for _, err in errors])
    out = copy.deepcopy(data)
    out.setdefault("dim", 3)
    out.setdefault("name", name or "scene")
    out["run"] = {**RUN_DEFAULTS, **out.get("run", {})}
    errors = []
    try:  # unknown names and parameters fail here, with the list
        family = make_integrator(out["run"]["integrator"]).family
    except SceneError as exc:
        errors.append(exc)
        family = None  # the sizes are checked for the most demanding family
    try:
        if not any(out.get(k) for k in ("particles", "grid", "chain", "cloud")):
            raise SceneError("the scene has no particles: add [[particles]], [[grid]], [[chain]] or [[cloud]]")
        _check_sizes(out, family)
    except SceneError as exc:
        raise SceneError.several(errors + [exc]) from None
    return out, errors


def _short(data, path) -> str:
    """The value at ``path`` of ``data``, shortened for a message."""
    for part in path:
        data = data[part]
    text = str(data)
    return text if len(text) <= 24 else f"{text[:10]}...{text[-6:]}, {len(text)} digits"


def physical_memory() -> int | None:
    """The machine's physical memory in bytes (None where the platform does not say)."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None


def _particle_counts(data: dict):
    """(key, particle count) of every body of a validated scene dict, before any array is made."""
    for i, spec in enumerate(data.get("particles", [])):
        yield f"particles[{i}]", len(spec["x"])
    for i, spec in enumerate(data.get("grid", [])):
        res = spec["resolution"]
        yield f"grid[{i}].resolution", res * res if isinstance(res, int) else res[0] * res[1]
    for table in ("chain", "cloud"):
        for i, spec in enumerate(data.get(table, [])):
            yield f"{table}[{i}].count", spec["count"]


def _check_sizes(data: dict, family: str | None) -> None:
    """SceneError for a scene whose estimated memory exceeds the machine's or whose step count is absurd,
    before any memory is taken."""
    counts = list(_particle_counts(data))
    n = sum(count for _, count in counts)
    per = BYTES_PER_PARTICLE.get(family, max(BYTES_PER_PARTICLE.values()))
    memory = physical_memory()
    if memory is not None and n * per > MEMORY_FRACTION * memory:
        key = max(counts, key=lambda kc: kc[1])[0]
        method = f"{family} integrators" if family else "the most demanding integrators"
        raise SceneError(f"{n:,} particles need about {_bytes(n * per)} ({_bytes(per)} per particle with "
                         f"{method}), more than {MEMORY_FRACTION:.0%} of this machine's {_bytes(memory)}",
                         key=key)
    check_steps(data["run"])


def check_steps(run: dict) -> None:
    """SceneError for a ``[run]`` table whose dt, duration and fps (positive numbers) take absurdly many steps."""
    if all(isinstance(run[k], (int, float)) and run[k] > 0 for k in ("dt", "duration", "fps")):
        steps = max(run["duration"] / run["dt"], run["duration"] * run["fps"])
        if not steps <= MAX_STEPS:
            key = "run.dt" if run["duration"] / run["dt"] >= run["duration"] * run["fps"] else "run.fps"
            raise SceneError(f"duration {run['duration']:g} s takes about {steps:.3g} steps, more than "
                             f"{MAX_STEPS:.0e}: a larger dt, a lower fps or a shorter duration", key=key)


def _bytes(z: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if z < 1024 or unit == "PiB":
            return f"{z:.3g} {unit}"
        z /= 1024
    return f"{z:.3g} PiB"  # pragma: no cover


def _located(exc: SceneError, file: str | None, text: str | None) -> SceneError:
    """``exc`` naming the scene file and the line of its key (of each of its mistakes, sorted by line)."""
    lines = key_lines(text) if text else {}

    def one(err):
        line = locate(lines, err.key) if err.key else None
        return SceneError(err.message, key=err.key, file=file, line=line)

    if not exc.errors:
        return one(exc)
    errors = [one(err) for err in exc.errors]
    return SceneError.several(sorted(errors, key=lambda e: math.inf if e.line is None else e.line))


def _read_text(path: Path) -> str:
    """A scene file's text, or a SceneError naming the file and the first byte that is not UTF-8."""
    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        line = exc.object.count(b"\n", 0, exc.start) + 1
        raise SceneError(f"not UTF-8 text: byte {exc.object[exc.start]:#04x} at position {exc.start} "
                         f"cannot be decoded ({exc.reason})", file=str(path), line=line) from None
    except OSError as exc:
        raise SceneError(f"cannot read the scene file: {exc.strerror or exc}", file=str(path)) from None


def load_scene(source, overrides: dict | None = None, *, allow_python: bool = False, folder=None) -> Scene:
    """A validated Scene from a TOML path, a built-in scene name, or a dict with the TOML keys.

    Args:
        source: a path to a TOML file, a built-in scene name, or a dict with the same keys as the file.
        overrides: replaces ``run`` settings (``integrator``, ``dt``, ``duration``, ``fps``) before validation;
            None values are ignored.
        allow_python: a scene's ``type = "python"`` forces import and run code from the scene's folder: they
            load only with True.
        folder: a dict's folder, where its mesh paths and python force modules are found (None: the working one).

    Returns:
        The Scene: its resolved data (defaults filled in), the System built from it and the run settings.

    Raises:
        SceneError: the scene is invalid (the message names the file, the key and, where it can, the line).
    """
    file = text = None
    base_dir = None if folder is None else Path(folder)
    if isinstance(source, dict):
        data, name = source, source.get("name")
    else:
        path = Path(source)
        if not path.is_file():
            builtins = builtin_scenes()
            if str(source) in builtins:
                path = builtins[str(source)]
            else:
                raise SceneError(f"no such scene file or built-in scene {str(source)!r}; built-in scenes: "
                                 f"{', '.join(builtins)}")
        file, base_dir, name = str(path), path.parent, path.stem
        text = _read_text(path)
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            m = re.search(r"line (\d+)", str(exc))
            raise SceneError(f"TOML syntax error: {exc}", file=file, line=int(m.group(1)) if m else None) from None
    if overrides:
        data = copy.deepcopy(data)
        run = data.get("run", {})
        if isinstance(run, dict):  # a [run] of another type is left for the schema to report
            data["run"] = {**run, **{k: v for k, v in overrides.items() if v is not None}}
    try:
        resolved, errors = _resolved(data, name)
        try:
            system = build_system(resolved, base_dir, allow_python=allow_python)
        except SceneError as exc:
            errors += exc.errors or (exc,)
        if errors:
            raise SceneError.several(errors)
    except SceneError as exc:
        raise _located(exc, file, text) from None
    return Scene(resolved["name"], resolved, system, resolved["run"], file, None if base_dir is None else str(base_dir))


def write_scene(data: dict, path) -> Path:
    """Write the scene dict ``data`` (the keys of a scene file) as a TOML scene file at ``path`` (atomically:
    an earlier file there stays whole until the new one is complete); ``load_scene`` reads it back."""
    import tomli_w

    from .output._atomic import atomic_path
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(tomli_w.dumps(data))
    return path
