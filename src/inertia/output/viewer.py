"""A self-contained HTML viewer of a trajectory (plotly, its JavaScript embedded: no network needed).

3-D runs get an orbit / zoom camera, 2-D runs fixed equal-scale axes; both have play / pause and a frame
slider, springs or the cloth surface, and colliders. Large runs are decimated in time (then in particles)
to about ``budget`` coordinates, with a visible note saying so. Opening ``view.html#frame=K`` shows frame K.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ._atomic import atomic_path
from .drawing import Scenery, marker_sizes, quads_to_triangles, z_up

if TYPE_CHECKING:  # pragma: no cover
    from ..trajectory import Trajectory

#: about this many particle coordinates (frames x particles x dim) go into one file (~ tens of MB of HTML)
BUDGET = 3_000_000
WIDTH, HEIGHT = 900, 700
#: 2-D layout margins in pixels (fixed, so a pixel of the page maps to a known point of the scene)
MARGIN = {"l": 60, "r": 20, "t": 60, "b": 110}

_POST_SCRIPT = """
var gd = document.getElementById('{plot_id}');
function inertiaShow(k) {
  Plotly.animate(gd, [String(k)], {mode: 'immediate', transition: {duration: 0},
                                   frame: {duration: 0, redraw: true}});
}
function inertiaFromHash() {
  var m = /frame=(\\d+)/.exec(window.location.hash);
  if (m) { inertiaShow(parseInt(m[1])); }
}
window.addEventListener('hashchange', inertiaFromHash);
inertiaFromHash();
"""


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


def figure(traj: Trajectory, budget: int = BUDGET):
    """The plotly Figure with one animation frame per (kept) trajectory frame."""
    import plotly.graph_objects as go
    scenery = Scenery(traj)
    frames, particles, notes = _decimate(traj, budget)
    full = len(particles) == traj.x.shape[1]
    quads = scenery.quads if full else np.zeros((0, 4), int)
    segments = scenery.segments if full else np.zeros((0, 2), int)
    tris = quads_to_triangles(quads)
    sizes = marker_sizes(traj.mass[particles]) * (7.0 if len(particles) < 400 else 3.0)
    in_cloth = np.zeros(traj.x.shape[1], dtype=bool)
    in_cloth[quads.ravel()] = True
    dots = particles[~in_cloth[particles]] if len(quads) else particles
    dot_sizes = sizes[~in_cloth[particles]] if len(quads) else sizes
    dim = traj.dim
    moving = any(not c.motion.static for c in scenery.colliders)

    def lines(x):
        if not len(segments):
            return None
        p = x[segments]
        sep = np.full((len(segments), 1, dim), np.nan)
        return np.concatenate([p, sep], axis=1).reshape(-1, dim)

    def traces(k):
        x = traj.x[k]
        t = float(traj.t[k])
        out = []
        if dim == 3:
            P = z_up(x)  # plotly's vertical axis is z
            for verts, faces in scenery.collider_surfaces(t):
                V = z_up(verts)
                out.append(go.Mesh3d(x=V[:, 0], y=V[:, 1], z=V[:, 2], i=faces[:, 0], j=faces[:, 1],
                                     k=faces[:, 2], color="#9aa4ad", opacity=0.35, name="collider",
                                     hoverinfo="skip", flatshading=True))
            if len(tris):
                out.append(go.Mesh3d(x=P[:, 0], y=P[:, 1], z=P[:, 2], i=tris[:, 0], j=tris[:, 1],
                                     k=tris[:, 2], color="#d9534f", opacity=0.95, name="cloth",
                                     flatshading=False, lighting={"ambient": 0.5, "diffuse": 0.7}))
            seg = lines(x)
            if seg is not None:
                S = z_up(seg)
                out.append(go.Scatter3d(x=S[:, 0], y=S[:, 1], z=S[:, 2], mode="lines", name="springs",
                                        line={"color": "#2c3e50", "width": 2}, hoverinfo="skip"))
            out.append(go.Scatter3d(x=P[dots, 0], y=P[dots, 1], z=P[dots, 2], mode="markers", name="particles",
                                    marker={"size": dot_sizes, "color": "#1f77b4"}))
        else:
            for line in scenery.collider_surfaces(t):
                closed = len(line) > 2
                out.append(go.Scatter(x=line[:, 0], y=line[:, 1], mode="lines", name="collider",
                                      fill="toself" if closed else None, fillcolor="rgba(154,164,173,0.35)",
                                      line={"color": "#59636b", "width": 2}, hoverinfo="skip"))
            seg = lines(x)
            if seg is not None:
                out.append(go.Scatter(x=seg[:, 0], y=seg[:, 1], mode="lines", name="springs",
                                      line={"color": "#2c3e50", "width": 1.5}, hoverinfo="skip"))
            out.append(go.Scatter(x=x[dots, 0], y=x[dots, 1], mode="markers", name="particles",
                                  marker={"size": dot_sizes * 1.6, "color": "#1f77b4"}))
        return out

    first = traces(frames[0])
    n_static = 0 if moving else len(scenery.collider_surfaces(0.0))
    animated = list(range(n_static, len(first)))
    anim_frames = [go.Frame(data=traces(k)[n_static:], traces=animated, name=str(i))
                   for i, k in enumerate(frames)]
    fig = go.Figure(data=first, frames=anim_frames)
    lo, hi = scenery.bounds()
    steps = [{"args": [[str(i)], {"mode": "immediate", "frame": {"duration": 0, "redraw": True},
                                  "transition": {"duration": 0}}],
              "label": f"{traj.t[k]:.2f}", "method": "animate"} for i, k in enumerate(frames)]
    # play in real time: each shown frame lasts as many trajectory frames as it stands for
    stride = float(np.median(np.diff(frames))) if len(frames) > 1 else 1.0
    dt_ms = 1000.0 * stride / traj.fps
    title = f"{traj.scene.get('name', 'trajectory')} ({traj.settings.get('integrator', '')})"
    if notes:
        title += f" <span style='color:#b00'>[decimated for the browser: {', '.join(notes)}]</span>"
    layout = {
        "title": {"text": title, "x": 0.02}, "width": WIDTH, "height": HEIGHT, "showlegend": False,
        "paper_bgcolor": "white", "plot_bgcolor": "white", "margin": {**MARGIN, "autoexpand": False},
        "updatemenus": [{"type": "buttons", "direction": "left", "x": 0.0, "y": -0.04, "xanchor": "left",
                         "yanchor": "top", "pad": {"t": 10},
                         "buttons": [{"label": "play", "method": "animate",
                                      "args": [None, {"frame": {"duration": dt_ms, "redraw": True},
                                                      "fromcurrent": True, "transition": {"duration": 0}}]},
                                     {"label": "pause", "method": "animate",
                                      "args": [[None], {"mode": "immediate", "frame": {"duration": 0},
                                                        "transition": {"duration": 0}}]}]}],
        "sliders": [{"active": 0, "steps": steps, "x": 0.15, "len": 0.85, "y": -0.02, "yanchor": "top",
                     "currentvalue": {"prefix": "t = ", "suffix": " s"}, "pad": {"t": 10}}],
    }
    if dim == 3:
        L, H = z_up(lo), z_up(hi)
        layout["scene"] = {"xaxis": {"range": [L[0], H[0]], "title": "x"},
                           "yaxis": {"range": [L[1], H[1]], "title": "z"},
                           "zaxis": {"range": [L[2], H[2]], "title": "y"},
                           "aspectmode": "manual",
                           "aspectratio": dict(zip("xyz", (np.maximum(H - L, 1e-3) / np.max(H - L)).tolist())),
                           "camera": {"eye": {"x": 1.5, "y": -1.6, "z": 0.9}}}
    else:
        xr, yr = equal_ranges(lo, hi)
        layout["xaxis"] = {"range": xr, "title": "x", "zeroline": False}
        layout["yaxis"] = {"range": yr, "title": "y", "zeroline": False}
    fig.update_layout(**layout)
    return fig


def equal_ranges(lo, hi):
    """2-D axis ranges with one scale on both axes for the fixed plot area (WIDTH, HEIGHT less MARGIN)."""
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
    fig = figure(traj, budget)
    page = fig.to_html(include_plotlyjs=True, full_html=full_html, auto_play=False, post_script=_POST_SCRIPT,
                       config={"displaylogo": False, "responsive": False})
    # no page margin: the plot's pixels then sit where to_pixels says
    return page.replace("<head>", "<head><style>body { margin: 0; }</style>", 1) if full_html else page


def write_view(traj: Trajectory, path, budget: int = BUDGET) -> Path:
    """Write the viewer to ``path`` atomically."""
    path = Path(path)
    page = html(traj, budget)
    with atomic_path(path) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return path
