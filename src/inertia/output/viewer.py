"""A self-contained HTML viewer of a trajectory: a canvas drawn by a small script of inertia's own
(``viewer.js`` beside this module, embedded in the page with the run's data: no network, no plotting library).

3-D runs get an orbit (drag) / zoom (wheel; double-click resets) camera that starts where the movie's looks
from, 2-D runs fixed equal-scale axes; both have play / pause and a frame slider, springs or the cloth
surface, and colliders. Large runs are decimated in time (then in particles) to about ``budget``
coordinates, with a visible note saying so. Opening ``view.html#frame=K`` shows frame K.
"""
from __future__ import annotations

import base64
import hashlib
import html as html_text
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ._atomic import atomic_path
from .drawing import Scenery, marker_sizes

if TYPE_CHECKING:  # pragma: no cover
    from ..trajectory import Trajectory

#: about this many particle coordinates (frames x particles x dim) go into one file (~ tens of MB of HTML)
BUDGET = 3_000_000
WIDTH, HEIGHT = 900, 700
#: 2-D layout margins in pixels (fixed, so a pixel of the page maps to a known point of the scene)
MARGIN = {"l": 60, "r": 20, "t": 60, "b": 110}
SCRIPT = Path(__file__).with_name("viewer.js")


def _decimate(traj: Trajectory, budget: int):
    F, N, dim = traj.x.shape
    frames = np.arange(F)
    particles = np.arange(N)
    notes = []
    if F * N * dim > budget:
        stride = math.ceil(F * N * dim / budget)
        keep_frames = max(2, F // stride)
        if keep_frames >= 30 or F <= 30:
            frames = np.unique(np.linspace(0, F - 1, keep_frames).round().astype(int))
        else:
            frames = np.unique(np.linspace(0, F - 1, min(F, 30)).round().astype(int))
            pstride = math.ceil(len(frames) * N * dim / budget)
            particles = np.arange(0, N, pstride)
            notes.append(f"every {pstride}th particle of {N}")
        if len(frames) < F:
            notes.insert(0, f"{len(frames)} of {F} frames")
    return frames, particles, notes


def _f32(a) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype="<f4").tobytes()).decode("ascii")


def _i32(a) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype="<i4").tobytes()).decode("ascii")


def _surfaces(scenery: Scenery, t: float, moving: bool, dim: int) -> list[dict]:
    """The still (``moving`` False) or moving colliders at time t: 3-D triangle meshes, 2-D polylines."""
    if dim == 3:
        return [{"v": _f32(v), "f": _i32(f)} for v, f in scenery.collider_surfaces(t, moving)]
    return [{"v": _f32(line), "closed": len(line) > 2} for line in scenery.collider_surfaces(t, moving)]


def page_data(traj: Trajectory, budget: int = BUDGET) -> dict:
    """What the page draws, as JSON-ready data: the kept frames' times and positions (float32, base64), the
    cloth quads, spring segments and dots (indices into the kept particles), the colliders, the bounds, the
    camera and the title (with the decimation note, when there is one).

    Args:
        traj: the trajectory.
        budget: about this many particle coordinates (frames x particles x dim) are kept; a larger run keeps
            fewer frames, then every few particles.

    Returns:
        The dict viewer.js reads (positions in m, times in s).
    """
    scenery = Scenery(traj)
    frames, particles, notes = _decimate(traj, budget)
    full = len(particles) == traj.x.shape[1]
    quads = scenery.quads if full else np.zeros((0, 4), int)
    segments = scenery.segments if full else np.zeros((0, 2), int)
    sizes = marker_sizes(traj.mass[particles]) * (7.0 if len(particles) < 400 else 3.0)
    in_cloth = np.zeros(len(particles), dtype=bool)
    in_cloth[quads.ravel()] = True
    dots = np.flatnonzero(~in_cloth) if len(quads) else np.arange(len(particles))
    dim = traj.dim
    lo, hi = scenery.bounds()
    title = f"{traj.scene.get('name', 'trajectory')} ({traj.settings.get('integrator', '')})"
    stride = float(np.median(np.diff(frames))) if len(frames) > 1 else 1.0
    x = traj.x[frames][:, particles]  # a non-finite point (a diverged run) is not drawn
    data = {
        "dim": dim, "width": WIDTH, "height": HEIGHT, "margin": MARGIN, "title": title,
        "note": f"decimated for the browser: {', '.join(notes)}" if notes else "",
        "t": [float(traj.t[k]) for k in frames], "dt_ms": 1000.0 * stride / traj.fps,  # plays in real time
        "n": len(particles), "x": _f32(x), "quads": _i32(quads), "segments": _i32(segments),
        "dots": _i32(dots), "sizes": _f32(sizes[dots] * (1.0 if dim == 3 else 1.6)),
        "lo": lo.tolist(), "hi": hi.tolist(), "view": list(scenery.view()),
        "still": _surfaces(scenery, 0.0, False, dim),
        "moving": [_surfaces(scenery, float(traj.t[k]), True, dim) for k in frames]
        if any(not c.motion.static for c in scenery.colliders) else [],
    }
    if dim == 2:
        data["xrange"], data["yrange"] = equal_ranges(lo, hi)
    return data


def equal_ranges(lo, hi):
    """2-D axis ranges with one scale on both axes for the fixed plot area (WIDTH, HEIGHT less MARGIN).

    Args:
        lo: the lower corner of the bounds to show (2,), m.
        hi: their upper corner (2,), m.

    Returns:
        ``([x_min, x_max], [y_min, y_max])``, m, centred on the bounds and holding them.
    """
    w = WIDTH - MARGIN["l"] - MARGIN["r"]
    h = HEIGHT - MARGIN["t"] - MARGIN["b"]
    c = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo)
    scale = max(half[0] / w, half[1] / h)  # metres per pixel
    return [c[0] - scale * w, c[0] + scale * w], [c[1] - scale * h, c[1] + scale * h]


def to_pixels(points, lo, hi):
    """Page pixel (column, row) of 2-D scene points in the viewer of a run with bounds lo, hi."""
    xr, yr = equal_ranges(lo, hi)
    w = WIDTH - MARGIN["l"] - MARGIN["r"]
    h = HEIGHT - MARGIN["t"] - MARGIN["b"]
    col = MARGIN["l"] + (points[:, 0] - xr[0]) / (xr[1] - xr[0]) * w
    row = MARGIN["t"] + (yr[1] - points[:, 1]) / (yr[1] - yr[0]) * h
    return np.column_stack([col, row])


def html(traj: Trajectory, budget: int = BUDGET, full_html: bool = True) -> str:
    """The viewer as a page (``full_html``) or as a fragment for a notebook: one element and its script.

    Args:
        traj: the trajectory.
        budget: about this many particle coordinates go into the page (see ``page_data``).
        full_html: a whole HTML document; False: a fragment (a Trajectory's ``_repr_html_`` in Jupyter).

    Returns:
        The HTML text, self-contained (the script and the data are inlined).
    """
    data = page_data(traj, budget)
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    uid = "inertia-view-" + hashlib.sha1(payload.encode()).hexdigest()[:10]
    note = f" <span style='color:#b00'>[{html_text.escape(data['note'])}]</span>" if data["note"] else ""
    fragment = (f"<div id='{uid}' class='inertia-view' style='position:relative;width:{WIDTH}px;"
                f"height:{HEIGHT}px;font-family:sans-serif'>"
                f"<div class='inertia-title' style='position:absolute;left:18px;top:16px;font-size:17px'>"
                f"{html_text.escape(data['title'])}{note}</div></div>\n"
                f"<script>\n{SCRIPT.read_text(encoding='utf-8')}\n"
                f"inertiaViewer(document.getElementById('{uid}'), {payload}, {str(full_html).lower()});\n"
                "</script>\n")
    if not full_html:
        return fragment
    # no page margin: the plot's pixels then sit where to_pixels says
    return ("<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>"
            f"{html_text.escape(data['title'])}</title><style>body {{ margin: 0; }}</style></head>"
            f"<body>\n{fragment}</body></html>\n")


def write_view(traj: Trajectory, path, budget: int = BUDGET) -> Path:
    """Write the viewer to ``path`` atomically.

    Args:
        traj: the trajectory.
        path: the HTML file; it opens in a browser offline (``view.html#frame=K`` shows frame K).
        budget: about this many particle coordinates go into the file (see ``page_data``).

    Returns:
        ``path``.

    Example:
        ```python
        from inertia.output.viewer import write_view
        write_view(inertia.read_trajectory("out/cloth/trajectory.h5"), "cloth.html")
        ```
    """
    path = Path(path)
    page = html(traj, budget)
    with atomic_path(path) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return path
