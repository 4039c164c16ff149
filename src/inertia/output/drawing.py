"""What every picture of a trajectory draws, computed once: cloth as quads (the faces the bodies recorded),
other springs as segments, particle sizes by mass, colliders as surfaces (3-D triangle meshes) or outlines
(2-D polylines) at time t.

Shared by the movie, preview.png, the browser viewer and the exporters, so they all show the same thing."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..colliders import build_collider
from ..errors import InertiaError

if TYPE_CHECKING:  # pragma: no cover
    from ..trajectory import Trajectory

BACKGROUND = "#ffffff"


def agg_figure(size):
    """A matplotlib Figure of ``size`` = (width, height) pixels on its own Agg canvas (no pyplot, no backend
    switch)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    w, h = size
    fig = Figure(figsize=(w / 100.0, h / 100.0), dpi=100, facecolor=BACKGROUND)
    FigureCanvasAgg(fig)
    return fig


def z_up(points: np.ndarray) -> np.ndarray:
    """Scene coordinates (x, y, z) with y up as (x, z, y), for plotting libraries whose vertical axis is z."""
    return points[..., [0, 2, 1]]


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
class Scenery:
    """The drawable content of a trajectory: cloth quads (Q, 4) and spring segments (S, 2) as particle
    indices, the colliders, and the bounds of every frame (``lo``, ``hi``, largest extent ``span``)."""

    traj: Trajectory
    quads: np.ndarray = field(init=False)
    segments: np.ndarray = field(init=False)
    colliders: list = field(init=False)
    lo: np.ndarray = field(init=False)
    hi: np.ndarray = field(init=False)
    span: float = field(init=False)

    def __post_init__(self):
        t = self.traj
        self.quads = np.asarray(t.faces if t.faces is not None else np.zeros((0, 4)), dtype=np.int64)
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
        for spec in t.colliders:
            try:
                self.colliders.append(build_collider(spec, t.dim))
            except InertiaError:  # a mesh file that is not on this machine: not drawn
                continue
        self.span = float(np.max(self.hi - self.lo)) or 1.0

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
