"""Generators for common bodies: cloth grids, chains (ropes), random clouds.

Each adds its particles as a named group and, for grids and chains, one Springs force holding all of its
springs (per-spring K, rest length = initial length, along-spring damping); a grid also records its quads
as the system's faces (drawn as the cloth's surface)."""
from __future__ import annotations

import numpy as np

from ._checks import finite_vector, number
from .errors import SceneError
from .forces import Springs
from .system import System

PLANES = {"xz": (0, 2), "xy": (0, 1), "yz": (1, 2)}
SPRING_KINDS = ("structural", "shear", "bending")


def grid_springs(nu: int, nv: int) -> dict[str, np.ndarray]:
    """Spring pairs of an nu x nv grid, particle (i, j) at index j nu + i: structural (i,j)-(i+1,j),
    (i,j)-(i,j+1); shear (i,j)-(i+1,j+1), (i+1,j)-(i,j+1); bending (i,j)-(i+2,j), (i,j)-(i,j+2)."""
    idx = np.arange(nu * nv).reshape(nv, nu)  # idx[j, i]

    def pairs(a, b):
        return np.column_stack([a.ravel(), b.ravel()])

    return {
        "structural": np.concatenate([pairs(idx[:, :-1], idx[:, 1:]), pairs(idx[:-1, :], idx[1:, :])]),
        "shear": np.concatenate([pairs(idx[:-1, :-1], idx[1:, 1:]), pairs(idx[:-1, 1:], idx[1:, :-1])]),
        "bending": np.concatenate([pairs(idx[:, :-2], idx[:, 2:]), pairs(idx[:-2, :], idx[2:, :])]),
    }


def grid_quads(nu: int, nv: int) -> np.ndarray:
    """(Q, 4) quads of an nu x nv grid (particle (i, j) at index j nu + i), corners in order round each:
    (i, j), (i+1, j), (i+1, j+1), (i, j+1)."""
    idx = np.arange(nu * nv).reshape(nv, nu)  # idx[j, i]
    return np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], axis=-1).reshape(-1, 4)


def _add_spring_sets(system, base, sets: dict, stiffness: dict, damping, damping_model,
                     damping_ratio) -> Springs | None:
    pairs, K = [], []
    for name in SPRING_KINDS:
        value = number(stiffness.get(name, 0.0), f"stiffness.{name}")
        if value > 0 and name in sets and len(sets[name]):
            pairs.append(sets[name] + base)
            K.append(np.full(len(sets[name]), value))
    if not pairs:
        return None
    return system.add_force(Springs(np.concatenate(pairs), np.concatenate(K), "initial", damping, damping_model,
                                    damping_ratio))


def add_grid(system: System, name: str, origin, size, resolution, plane: str = "xz", mass: float = 1.0,
             stiffness=None, damping: float | None = None, damping_model: str = "along", pinned=(),
             damping_ratio: float | None = None) -> np.ndarray:
    """Add a cloth: a grid of particles with structural, shear and bending springs, and its faces.

    Args:
        system: the System to add to (not yet finalized).
        name: the group name of its particles.
        origin: the grid's first corner, m.
        size: (su, sv), its extent along the plane's two axes, m.
        resolution: (nu, nv) particles along them (at least 2 x 2).
        plane: ``"xz"`` (horizontal, the default), ``"xy"`` or ``"yz"``; 2-D: ``"xy"``.
        mass: the total mass, kg, shared equally.
        stiffness: {"structural", "shear", "bending"}: K per unit strain, N (0 or missing leaves a kind out).
        damping: D of every spring (default 0): N s per unit strain rate for ``"along"``, N s/m for
            ``"simple"``.
        damping_model: ``"along"`` (along the spring; rigid rotation undamped) or ``"simple"`` (-D (v - v0)).
        pinned: particles held fixed: grid coordinates [i, j] or flat indices.
        damping_ratio: instead of ``damping``: the ratio to each spring's own critical damping (1: critical).

    Returns:
        The indices of its particles (as ``System.add_particles`` returns them).

    Example:
        ```python
        s = inertia.System(dim=3)
        inertia.add_grid(s, "cloth", origin=[0, 1, 0], size=[1, 1], resolution=[10, 10], mass=0.5,
                         stiffness={"structural": 300.0, "shear": 100.0, "bending": 5.0}, pinned=[[0, 0], [9, 0]])
        ```
    """
    dim = system.dim
    if plane not in PLANES or (dim == 2 and plane != "xy"):
        raise SceneError(f"plane must be one of {['xy'] if dim == 2 else list(PLANES)}, got {plane!r}", key="plane")
    origin = finite_vector(origin, dim, "origin")
    res = np.broadcast_to(np.asarray(resolution, dtype=int), (2,))
    if np.any(res < 2):
        raise SceneError(f"a grid needs at least 2 x 2 particles, got {res.tolist()}", key="resolution")
    nu, nv = int(res[0]), int(res[1])
    size = np.broadcast_to(np.asarray(size, dtype=float), (2,))
    if not np.all(np.isfinite(size)) or np.any(size <= 0):
        raise SceneError(f"must be positive, got {size.tolist()}", key="size")
    au, av = PLANES[plane]
    j, i = np.mgrid[0:nv, 0:nu]
    x = np.tile(origin, (nu * nv, 1))
    x[:, au] += (i.ravel() / (nu - 1)) * size[0]
    x[:, av] += (j.ravel() / (nv - 1)) * size[1]
    flat = []
    for p in pinned:
        if np.ndim(p) == 0:
            flat.append(int(p))
        else:
            pi, pj = (int(c) for c in p)
            if not (-nu <= pi < nu and -nv <= pj < nv):
                raise SceneError(f"grid coordinate {[pi, pj]} outside {nu} x {nv}", key="pinned")
            flat.append((pj % nv) * nu + (pi % nu))
    idx = system.add_particles(x, mass=number(mass, "mass", positive=True) / (nu * nv), pinned=flat, name=name)
    _add_spring_sets(system, idx[0], grid_springs(nu, nv), stiffness or {}, damping, damping_model, damping_ratio)
    system.add_faces(idx[0] + grid_quads(nu, nv))
    return idx


def add_chain(system: System, name: str, start, end, count: int, mass: float = 1.0, stiffness: float = 100.0,
              bending: float = 0.0, damping: float | None = None, damping_model: str = "along", pinned=(),
              damping_ratio: float | None = None) -> np.ndarray:
    """Add a rope of ``count`` particles from ``start`` to ``end``, springs between neighbours.

    Args:
        system: the System to add to (not yet finalized).
        name: the group name of its particles.
        start: the first particle's position, m.
        end: the last particle's position, m.
        count: the number of particles (at least 2).
        mass: the total mass, kg, shared equally.
        stiffness: K per unit strain of the springs between neighbours, N.
        bending: K per unit strain of springs between second neighbours, N (0: none).
        damping: D of every spring, as for [``add_grid``][inertia.bodies.add_grid].
        damping_model: ``"along"`` or ``"simple"``, as for [``add_grid``][inertia.bodies.add_grid].
        pinned: the indices (0 to count - 1) of particles held fixed.
        damping_ratio: instead of ``damping``, as for [``add_grid``][inertia.bodies.add_grid].

    Returns:
        The indices of its particles.
    """
    dim = system.dim
    start, end = finite_vector(start, dim, "start"), finite_vector(end, dim, "end")
    if int(count) < 2:
        raise SceneError(f"a chain needs at least 2 particles, got {count!r}", key="count")
    count = int(count)
    s = np.linspace(0.0, 1.0, count)[:, None]
    x = (1.0 - s) * start + s * end
    idx = system.add_particles(x, mass=number(mass, "mass", positive=True) / count, pinned=pinned, name=name)
    k = np.arange(count)
    sets = {"structural": np.column_stack([k[:-1], k[1:]]), "bending": np.column_stack([k[:-2], k[2:]])}
    _add_spring_sets(system, idx[0], sets, {"structural": stiffness, "bending": bending}, damping, damping_model,
                     damping_ratio)
    return idx


def add_cloud(system: System, name: str, count: int, box=None, ball=None, mass: float = 1.0, seed: int = 0,
              velocity=None) -> np.ndarray:
    """Add ``count`` particles uniform in a box or a ball, from a seeded generator.

    Args:
        system: the System to add to (not yet finalized).
        name: the group name of its particles.
        count: the number of particles.
        box: (lo, hi) corners of the box, m (give ``box`` or ``ball``).
        ball: (center, radius) of the ball, m.
        mass: the total mass, kg, shared equally.
        seed: the random generator's seed (the same seed gives the same cloud).
        velocity: a common initial velocity, m/s (default rest).

    Returns:
        The indices of its particles.
    """
    dim = system.dim
    if int(count) < 1:
        raise SceneError(f"must be at least 1, got {count!r}", key="count")
    count = int(count)
    rng = np.random.default_rng(seed)
    if (box is None) == (ball is None):
        raise SceneError("a cloud needs exactly one of box or ball", key="box")
    if box is not None:
        lo, hi = finite_vector(box[0], dim, "box.min"), finite_vector(box[1], dim, "box.max")
        if np.any(hi <= lo):
            raise SceneError("box.max must exceed box.min in every coordinate", key="box")
        x = lo + rng.random((count, dim)) * (hi - lo)
    else:
        center = finite_vector(ball[0], dim, "ball.center")
        radius = number(ball[1], "ball.radius", positive=True)
        d = rng.normal(size=(count, dim))
        d /= np.linalg.norm(d, axis=1)[:, None]
        x = center + radius * rng.random(count)[:, None] ** (1.0 / dim) * d
    v = None if velocity is None else np.tile(finite_vector(velocity, dim, "velocity"), (count, 1))
    return system.add_particles(x, v, mass=number(mass, "mass", positive=True) / count, name=name)
