"""The cells of a sweep: axes (a scene key path and its values), their grid or zip, each cell's scene dict
changed at those keys, validated and keyed by a hash of its resolved scene."""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..errors import SceneError
from ..scene import Scene, build_system, builtin_scenes, resolve

#: the short axis names the command line offers, and the scene keys they stand for
SHORT_KEYS = {"integrator": "run.integrator", "dt": "run.dt", "duration": "run.duration", "fps": "run.fps"}
_PART = re.compile(r"\.?([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


@dataclass
class Cell:
    """One run of a sweep: its position, its axis values, its resolved scene data and its id (hash)."""

    index: int
    values: dict
    data: dict
    id: str


def key_parts(key: str) -> list[str | int]:
    """The parts of a key path: ``forces[1].K`` as ["forces", 1, "K"].

    Args:
        key: A key path (table names, ``[index]`` list items, dots between).

    Returns:
        The path's table keys (str) and list indices (int), in order.

    Raises:
        SceneError: For anything that is not a key path.
    """
    parts, pos = [], 0
    while pos < len(key):
        m = _PART.match(key, pos)
        if m is None or (pos == 0 and key.startswith(".")):
            raise SceneError(f"not a scene key path (expected keys like forces[1].K or run.dt), got {key!r}",
                             key="--set")
        parts.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    if not parts or not isinstance(parts[0], str):
        raise SceneError(f"not a scene key path, got {key!r}", key="--set")
    return parts


def get_key(data: dict, key: str):
    """The value of ``key`` (a key path or a short key, as ``set_key`` spells them) in the scene dict ``data``;
    None where it is not set."""
    node = data
    for part in key_parts(SHORT_KEYS.get(key, key)):
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return None
    return node


def set_key(data: dict, key: str, value) -> None:
    """Set ``key`` (a key path) in the scene dict ``data``.

    Its tables and list items must exist; its last key may be new (the scene's validation then says whether it is
    known).

    Args:
        data: The scene dict, changed in place.
        key: A key path such as ``forces[1].K`` or a short key (``"integrator"``, ``"dt"``).
        value: The new value; ``None`` removes the key (the scene's default then applies).
    """
    parts = key_parts(SHORT_KEYS.get(key, key))
    node = data
    for depth, part in enumerate(parts[:-1]):
        here = _spell(parts[:depth + 1])
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                count = len(node) if isinstance(node, list) else 0
                raise SceneError(f"no such item: the scene has {count}", key=here)
            node = node[part]
        else:
            if not isinstance(node, dict):
                raise SceneError("not a table", key=here)
            if part not in node and part == "run" and depth == 0:
                node["run"] = {}
            if part not in node:
                raise SceneError("no such table in the scene", key=here)
            node = node[part]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise SceneError("no such item in the scene", key=_spell(parts))
        node[last] = value
    elif not isinstance(node, dict):
        raise SceneError("not a table", key=_spell(parts[:-1]))
    elif value is None:
        node.pop(last, None)
    else:
        node[last] = value


def _spell(parts) -> str:
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def read_scene(source) -> tuple[dict, str, Path | None]:
    """A scene's raw data, its name and its folder (python forces and mesh files are found there).

    Args:
        source: A scene dict, a TOML path or a built-in scene name.

    Returns:
        (data, name, folder): a copy of the raw dict, the scene's name and its file's folder (None for a dict).

    Raises:
        SceneError: For an unknown file or scene name, or a TOML syntax error.
    """
    if isinstance(source, dict):
        return copy.deepcopy(source), source.get("name", "scene"), None
    path = Path(source)
    if not path.is_file():
        builtins = builtin_scenes()
        if str(source) not in builtins:
            raise SceneError(f"no such scene file or built-in scene {str(source)!r}; built-in scenes: "
                             f"{', '.join(builtins)}")
        path = builtins[str(source)]
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"TOML syntax error: {exc}", file=str(path)) from None
    return data, path.stem, path.parent


def build_scene(data: dict, name: str, base_dir: Path | None, allow_python: bool = False) -> Scene:
    """The validated Scene of a cell's data.

    Args:
        data: The cell's raw scene dict.
        name: The scene's name when the data names none.
        base_dir: The scene file's folder (as for ``inertia.load_scene``), or None.
        allow_python: Let ``type = "python"`` forces import their module.

    Returns:
        The built ``Scene``.
    """
    resolved = resolve(data, name)
    return Scene(resolved["name"], resolved, build_system(resolved, base_dir, allow_python=allow_python),
                 resolved["run"], folder=None if base_dir is None else str(base_dir))


def cells(data: dict, name: str, base_dir: Path | None, axes: dict, zip_axes: bool = False,
          allow_python: bool = False) -> list[Cell]:
    """Every cell of the sweep, each validated.

    The grid is ordered with the second axis innermost, so that cells in rows of len(axes[1]) lay out the
    first two axes as rows and columns.

    Args:
        data: The scene's raw dict (not changed).
        name: The scene's name.
        base_dir: The scene file's folder, or None.
        axes: ``{key path: values}``.
        zip_axes: Pair the axes' values element by element (all the same length) instead of every combination.
        allow_python: Let ``type = "python"`` forces import their module.

    Returns:
        The cells, in grid order.

    Raises:
        SceneError: For a bad cell, naming its key and value.
    """
    keys = [str(k) for k in axes]
    values = [list(v) for v in axes.values()]
    for key, vals in zip(keys, values):
        if not vals:
            raise SceneError("an axis needs at least one value", key=key)
    if zip_axes:
        if len({len(v) for v in values}) > 1:
            raise SceneError("--zip pairs the axes: they need the same number of values, got "
                             + ", ".join(f"{k} {len(v)}" for k, v in zip(keys, values)))
        combos = list(zip(*values))
    elif len(keys) >= 2:
        order = [0] + list(range(2, len(keys))) + [1]
        combos = [tuple(c[order.index(i)] for i in range(len(keys)))
                  for c in itertools.product(*(values[i] for i in order))]
    else:
        combos = list(itertools.product(*values))
    out, seen = [], {}
    for index, combo in enumerate(combos):
        cell_data = copy.deepcopy(data)
        point = dict(zip(keys, combo))
        try:
            for key, value in point.items():
                set_key(cell_data, key, value)
            scene = build_scene(cell_data, name, base_dir, allow_python)
        except SceneError as exc:
            where = ", ".join(f"{k}={json.dumps(v)}" for k, v in point.items())
            raise SceneError(f"cell {index} ({where}): {exc}") from None
        digest = hashlib.sha256(json.dumps(scene.data, sort_keys=True, default=str).encode()).hexdigest()[:16]
        if digest in seen:
            raise SceneError(f"cells {seen[digest]} and {index} are the same scene; give each axis distinct values")
        seen[digest] = index
        out.append(Cell(index, point, cell_data, digest))
    return out
