"""The benchmark scenes, defined once for bench/ and the tests: the built-in drape scene (drape.toml) at another
grid resolution, and its hang variant (pinned at two corners, without the sphere and the ground)."""
from __future__ import annotations

import tomllib
from collections.abc import Sequence

from .scene import Scene, builtin_scenes, load_scene


def drape_scene(n: int = 16, pinned: Sequence = (), obstacles: bool = True) -> Scene:
    """The drape scene with an ``n`` x ``n`` cloth; ``pinned`` lists grid coordinates [i, j] or flat indices
    (as a grid's ``pinned`` key); without ``obstacles`` the scene has no colliders. Bad values are the
    SceneError of the scene loader."""
    data = tomllib.loads(builtin_scenes()["drape"].read_text())
    grid = data["grid"][0]
    grid["resolution"] = [n, n]
    if pinned:
        grid["pinned"] = [list(p) if isinstance(p, (list, tuple)) else p for p in pinned]
    if not obstacles:
        del data["colliders"]
    return load_scene(data)


def hang_scene(n: int = 16) -> Scene:
    """hang-1s's cloth: the drape cloth, ``n`` x ``n``, pinned at grid (0, 0) and (n - 1, 0), no obstacles."""
    return drape_scene(n, pinned=[[0, 0], [n - 1, 0]], obstacles=False)
