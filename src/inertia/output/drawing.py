"""What every picture of a trajectory draws, computed once: cloth as quads (the faces the bodies recorded),
other springs as segments, particle sizes by mass, colliders as surfaces (3-D triangle meshes) or outlines
(2-D polylines) at time t.

Shared by the movie, preview.png, the browser viewer and the exporters, so they all show the same thing."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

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
    """Scene coordinates (x, y, z) with y up as (x, z, y), for plotting libraries whose vertical axis is z.

    Args:
        points: points (..., 3), m.

    Returns:
        The same points (..., 3) with their last two coordinates swapped (a copy).
    """
    return points[..., [0, 2, 1]]


def quads_to_triangles(quads: np.ndarray) -> np.ndarray:
    """Split each quad (a, b, c, d) into the triangles (a, b, c) and (a, c, d).

    Args:
        quads: (Q, 4) particle indices, each quad's corners in order around it.

    Returns:
        (2 Q, 3) indices: every quad's first triangle, then every quad's second; (0, 3) for no quads.
    """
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
    _box: tuple | None = field(init=False, default=None, repr=False)
    _shapes: list | None = field(init=False, default=None, repr=False)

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
        if t.colliders:  # their module loads Numba and SciPy: only for a run that has colliders
            from ..colliders import build_collider
            for spec in t.colliders:
                try:
                    self.colliders.append(build_collider(spec, t.dim))
                except InertiaError:  # a mesh file that is not on this machine: not drawn
                    continue
        self.span = float(np.max(self.hi - self.lo)) or 1.0

    def bounds(self, pad: float = 0.05):
        """Axis bounds holding every frame's particles, the bounded colliders and the nearby planes under
        them, no side shorter than MIN_ASPECT of the longest (a planar run is not drawn as a sheet), padded."""
        if self._box is None:
            lo, hi = self.lo.copy(), self.hi.copy()
            for col in self.colliders:
                R = col.bounding_radius()
                if math.isfinite(R) and R < 10 * self.span:  # the shape as drawn, else its bounding ball
                    shape = col.tessellate(self.lo, self.hi)
                    pts = (shape[0] if self.traj.dim == 3 else shape) if shape is not None else \
                        np.array([col.center - R, col.center + R])
                    lo = np.minimum(lo, pts.min(axis=0))
                    hi = np.maximum(hi, pts.max(axis=0))
            for col in self.colliders:
                if col.type_name == "plane":
                    lo, hi = reach_plane(lo, hi, col.point, col.normal, 2.0 * self.span)
            self._box = fill_aspect(lo, hi, MIN_ASPECT)
        lo, hi = self._box
        size = hi - lo
        return lo - pad * size, hi + pad * size

    def flat(self) -> np.ndarray:
        """The axes (a mask) along which every particle stays within FLAT of the largest extent of the run."""
        extent = self.hi - self.lo
        return extent <= FLAT * max(float(extent.max()), 1e-300)

    def view(self) -> tuple[float, float]:
        """The 3-D camera (elevation, azimuth in degrees, matplotlib's, on z_up axes): nearly square to the
        plane of a planar run (one flat axis), else oblique."""
        flat = self.flat()
        if flat.sum() != 1:
            return 22.0, -60.0
        return {0: (15.0, -20.0), 1: (65.0, -60.0), 2: (15.0, -75.0)}[int(np.argmax(flat))]

    def collider_surfaces(self, t: float, moving: bool | None = None):
        """3-D: a list of (vertices (V, 3), triangles (T, 3)), cut to ``bounds`` (3-D axes draw past their
        limits; a plane is then the part of it inside them); 2-D: a list of closed or open polylines; at time t.
        ``moving`` True or False: only the colliders that move, or only those that stand still."""
        lo, hi = self.bounds()
        if self._shapes is None:  # the shapes at rest, made once
            self._shapes = [col.tessellate(lo, hi) for col in self.colliders]
        out = []
        for col, shape in zip(self.colliders, self._shapes):
            if shape is None or (moving is not None and moving == col.motion.static):
                continue
            if self.traj.dim == 3:
                verts, faces = shape
                verts, faces = clip_triangles(col.motion.to_world(verts, t), faces, lo, hi)
                if len(faces):
                    out.append((verts, faces))
            else:  # 2-D axes clip what they draw
                out.append(col.motion.to_world(shape, t))
        return out


#: the shortest side of the drawn bounds, as a fraction of the longest
MIN_ASPECT = 0.25
#: an axis along which every particle stays within this fraction of the largest extent is flat
FLAT = 0.02


def fill_aspect(lo: np.ndarray, hi: np.ndarray, ratio: float, least: float = 1e-3):
    """Widen every side of the box lo..hi shorter than ``ratio`` times the longest (and than ``least``) to
    that, about its centre."""
    size = hi - lo
    want = np.maximum(size, max(ratio * float(size.max()), least))
    c = 0.5 * (lo + hi)
    return c - 0.5 * want, c + 0.5 * want


def reach_plane(lo, hi, point, normal, reach: float):
    """Extend the box lo..hi to touch an axis-aligned plane beside it (the ground under a run) when the gap is
    at most ``reach``; any other plane leaves it as it is.

    Args:
        lo: the box's lower corner (dim,), m.
        hi: the box's upper corner (dim,), m.
        point: a point of the plane, m.
        normal: the plane's unit normal.
        reach: the largest gap between the box and the plane that is closed, m.

    Returns:
        ``(lo, hi)``, extended (new arrays) or as they were.
    """
    axis = int(np.argmax(np.abs(normal)))
    if abs(normal[axis]) < 1.0 - 1e-9:
        return lo, hi
    lo, hi = lo.copy(), hi.copy()
    p = float(point[axis])
    if p < lo[axis] and lo[axis] - p <= reach:
        lo[axis] = p
    elif p > hi[axis] and p - hi[axis] <= reach:
        hi[axis] = p
    return lo, hi


def clip_polygon(poly: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The part of the planar polygon ``poly`` (k, dim) inside the box lo..hi (Sutherland-Hodgman: the box is
    convex), its vertices in order; empty (0, dim) when none of it is."""
    pts = np.asarray(poly, dtype=float)
    for axis in range(pts.shape[1]):
        for bound, sign in ((lo[axis], 1.0), (hi[axis], -1.0)):
            if not len(pts):
                return pts
            d = sign * (pts[:, axis] - bound)  # >= 0 inside
            kept = []
            for i in range(len(pts)):
                j = (i + 1) % len(pts)
                if d[i] >= 0:
                    kept.append(pts[i])
                if (d[i] >= 0) != (d[j] >= 0):
                    kept.append(pts[i] + d[i] / (d[i] - d[j]) * (pts[j] - pts[i]))
            pts = np.array(kept).reshape(-1, pts.shape[1])
    return pts


def clip_triangles(verts: np.ndarray, faces: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """The triangles (faces into verts) cut to the box lo..hi: those inside kept, those across it clipped and
    fanned into triangles, those outside dropped."""
    inside = np.all((verts >= lo) & (verts <= hi), axis=1)
    whole = np.all(inside[faces], axis=1)
    if whole.all():
        return verts, faces
    V, F = [verts], [faces[whole]]
    n = len(verts)
    for face in faces[~whole]:
        poly = clip_polygon(verts[face], lo, hi)
        if len(poly) < 3:
            continue
        V.append(poly)
        F.append(np.array([[n, n + i, n + i + 1] for i in range(1, len(poly) - 1)]))
        n += len(poly)
    return np.concatenate(V), np.concatenate(F).astype(np.int64).reshape(-1, 3)
