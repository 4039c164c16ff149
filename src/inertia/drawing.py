"""What every picture of a trajectory draws, computed once: cloth grids as quads, springs as segments,
particle sizes by mass, colliders as surfaces (3-D triangle meshes) or outlines (2-D polylines) at time t.

Shared by the movie renderer, the browser viewer and the exporters, so they all show the same thing."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .trajectory import Trajectory


def cloth_quads(traj: Trajectory) -> np.ndarray:
    """(Q, 4) particle indices of the quads of every [[grid]] in the scene (counter-clockwise)."""
    quads = []
    for spec in traj.scene.get("grid", []):
        idx = traj.groups.get(spec["name"])
        res = spec["resolution"]
        nu, nv = (res, res) if isinstance(res, int) else res
        if idx is None or len(idx) != nu * nv:
            continue
        g = np.asarray(idx).reshape(nv, nu)  # add_grid numbers particles j * nu + i
        quads.append(np.stack([g[:-1, :-1], g[:-1, 1:], g[1:, 1:], g[1:, :-1]], axis=-1).reshape(-1, 4))
    return np.concatenate(quads).astype(np.int64) if quads else np.zeros((0, 4), np.int64)


def quads_to_triangles(quads: np.ndarray) -> np.ndarray:
    return np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]) if len(quads) else np.zeros((0, 3), int)


def marker_sizes(mass: np.ndarray, smallest: float = 1.0, largest: float = 4.0) -> np.ndarray:
    """Relative marker sizes: area proportional to mass, between smallest and largest (equal masses: 1)."""
    m = np.asarray(mass, dtype=float)
    if m.max() <= m.min() * (1 + 1e-12):
        return np.ones_like(m)
    r = np.sqrt(m / m.max())
    return smallest + (largest - smallest) * (r - r.min()) / max(r.max() - r.min(), 1e-300)


@dataclass
class Look:
    """The drawable content of a trajectory (topology and colliders), and its bounds."""

    traj: Trajectory
    quads: np.ndarray = field(init=False)
    segments: np.ndarray = field(init=False)
    colliders: list = field(init=False)
    lo: np.ndarray = field(init=False)
    hi: np.ndarray = field(init=False)

    def __post_init__(self):
        t = self.traj
        self.quads = cloth_quads(t)
        springs = t.springs if t.springs is not None else np.zeros((0, 2), np.int64)
        if len(self.quads):  # cloth drawn as a surface: leave out its springs
            in_cloth = np.zeros(t.x.shape[1], dtype=bool)
            in_cloth[self.quads.ravel()] = True
            springs = springs[~(in_cloth[springs[:, 0]] & in_cloth[springs[:, 1]])]
        self.segments = np.asarray(springs, dtype=np.int64)
        pts = t.x.reshape(-1, t.dim)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        self.lo, self.hi = (pts.min(0), pts.max(0)) if len(pts) else (np.zeros(t.dim), np.ones(t.dim))
        self.colliders = []
        from .colliders import build_collider
        from .errors import InertiaError
        for spec in t.colliders:
            try:
                self.colliders.append(build_collider(spec, t.dim))
            except InertiaError:  # a mesh file that is not on this machine: not drawn
                continue
        span = float(np.max(self.hi - self.lo)) or 1.0
        self.span = span

    def bounds(self, pad: float = 0.05):
        """Axis bounds holding every frame's particles (and the bounded colliders), padded."""
        lo, hi = self.lo.copy(), self.hi.copy()
        for col in self.colliders:
            R = col.bounding_radius()
            if math.isfinite(R) and R < 10 * self.span:
                lo = np.minimum(lo, col.center - R)
                hi = np.maximum(hi, col.center + R)
        size = np.maximum(hi - lo, 1e-3)
        return lo - pad * size, hi + pad * size

    def collider_surfaces(self, t: float):
        """3-D: a list of (vertices (V, 3), triangles (T, 3)); 2-D: a list of closed or open polylines."""
        lo, hi = self.bounds(0.02)
        out = []
        for col in self.colliders:
            shape = _rest_shape(col, lo, hi)
            if shape is None:
                continue
            if self.traj.dim == 3:
                verts, faces = shape
                out.append((col.motion.to_world(verts, t), faces))
            else:
                out.append(col.motion.to_world(shape, t))
        return out


def _rest_shape(col, lo, hi):
    return col.tessellate(lo, hi)
