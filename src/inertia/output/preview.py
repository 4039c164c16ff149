"""preview.png: a run at a glance. Two frames drawn as the movie draws them, colliders included: the frame of
most motion (the first with at least 99 % of the largest kinetic energy: the fall before an impact, the
bottom of a swing) and the last, each with the paths of a few particles (solid up to it, faint after);
beside them the energy over time, the two frames marked. A diverged run (``traj.summary["diverged"]``) says
so in red with the divergence message's first sentence, and its last frame is the last recorded before it."""
from __future__ import annotations

import textwrap
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ._atomic import atomic_path
from .drawing import agg_figure
from .movie import FrameDrawer
from .plots import draw_plot

if TYPE_CHECKING:  # pragma: no cover
    from ..trajectory import Trajectory

SIZE = (1200, 500)
#: every particle's path is drawn up to this many particles; above it, TRAILS spread over the bodies
ALL_TRAILS = 20
TRAILS = 5
DIVERGED_RED = "#c0392b"


def key_frames(traj: Trajectory) -> list[tuple[int, str]]:
    """The frames the preview shows, with what each is: the frame of most motion and the last frame; the
    first frame instead when the motion is greatest in the last tenth of the run (a fall still speeding up).

    Args:
        traj: the trajectory.

    Returns:
        ``[(frame index, label), ...]``: two frames, or one for a run of one frame.
    """
    last = traj.frames - 1
    end = "last frame before divergence" if traj.summary.get("diverged") else "end"
    if last == 0:
        return [(0, end)]
    first, label = 0, "start"
    if traj.kinetic is not None and np.any(np.isfinite(traj.kinetic)):
        ke = np.where(np.isfinite(traj.kinetic), traj.kinetic, -np.inf)
        fastest = int(np.argmax(ke >= 0.99 * ke.max())) if ke.max() > 0 else 0
        if last - fastest >= max(2, 0.1 * traj.frames):
            first, label = fastest, "start (most motion)" if fastest == 0 else "most motion"
    return [(first, label), (last, end)]


def trail_particles(traj: Trajectory, few: int = ALL_TRAILS, most: int = TRAILS) -> np.ndarray:
    """The particles whose paths the preview draws: every one that moves when at most ``few`` do, else
    ``most`` spread over the bodies: farthest-point sampling of the start positions of those that travel at
    least a fifth as far as the farthest (not the ones beside a pin), from that one (a cloth's corners come
    first, a rope's free end).

    Args:
        traj: the trajectory.
        few: every moving particle's path is drawn when at most this many move.
        most: else, this many paths.

    Returns:
        The chosen particle indices.
    """
    x = traj.x
    finite = np.all(np.isfinite(x), axis=(0, 2))
    reach = np.where(finite, np.ptp(np.where(np.isfinite(x), x, 0.0), axis=0).max(axis=1), 0.0)
    top = max(float(reach.max(initial=0.0)), 1e-300)
    moving = np.flatnonzero(reach > 1e-9 * top)
    if len(moving) <= few:
        return moving
    moving = np.flatnonzero(reach >= 0.2 * top)
    p = x[0, moving]
    chosen = [int(np.argmax(reach[moving]))]
    gap = np.linalg.norm(p - p[chosen[0]], axis=1)
    while len(chosen) < min(most, len(moving)):
        chosen.append(int(np.argmax(gap)))
        gap = np.minimum(gap, np.linalg.norm(p - p[chosen[-1]], axis=1))
    return moving[chosen]


def divergence_note(summary: dict) -> str:
    """The first sentence of a diverged run's message (where and how it blew up), wrapped.

    Args:
        summary: the run's summary (``traj.summary``); its ``"divergence"`` holds the message.

    Returns:
        The sentence wrapped at 150 characters; empty when there is no message.
    """
    message = str(summary.get("divergence") or "")
    return textwrap.fill(message.split(". ")[0], 150)


def run_title(summary: dict) -> str:
    """The heading of a run's preview: its scene and its method.

    Args:
        summary: the run's summary (its ``scene`` and ``integrator``).
    """
    return f"{summary['scene']} ({summary['integrator']})"


def preview_figure(traj: Trajectory, title: str = ""):
    """The preview as a matplotlib Figure of SIZE pixels (on its own Agg canvas).

    Args:
        traj: the trajectory.
        title: the heading over the panels (none when empty, unless the run diverged).

    Returns:
        The matplotlib Figure.
    """
    fig = agg_figure(SIZE)
    drawer = FrameDrawer(traj)
    drawer.sizes, drawer.ticks = drawer.sizes * 0.5, 4  # panels of about half the movie's width
    frames = key_frames(traj)
    trails = trail_particles(traj)
    scenes = fig.add_gridspec(1, 2, left=0.02 if traj.dim == 3 else 0.05, right=0.64, bottom=0.11, top=0.84,
                              wspace=0.2)
    diverged = bool(traj.summary.get("diverged"))
    for slot, (k, label) in enumerate(frames):
        ax = drawer.axes(fig, scenes[0, slot])
        drawer.draw_into(ax, k, trails)
        ax.set_title(f"{label}: t = {traj.t[k]:.3f} s", fontsize=10,
                     color=DIVERGED_RED if diverged and k == traj.frames - 1 else "black")
    energy = fig.add_subplot(fig.add_gridspec(1, 1, left=0.72, right=0.93, bottom=0.11, top=0.84)[0, 0])
    if traj.kinetic is not None:
        draw_plot(energy, traj, "energy")
        for k, _ in frames:
            energy.axvline(traj.t[k], color="#7f7f7f", lw=0.8, ls="--")
        energy.set_title("energy (dashed: the frames shown)", fontsize=10)
        energy.yaxis.tick_right()  # its labels clear of the scene panel's
        energy.yaxis.set_label_position("right")
    else:
        energy.axis("off")
    if diverged:
        fig.text(0.5, 0.965, f"DIVERGED   {title}".rstrip(), ha="center", va="top", fontsize=15,
                 fontweight="bold", color=DIVERGED_RED)
        fig.text(0.5, 0.915, divergence_note(traj.summary), ha="center", va="top", fontsize=9,
                 color=DIVERGED_RED)
    elif title:
        fig.text(0.5, 0.965, title, ha="center", va="top", fontsize=13)
    return fig


def write_preview(traj: Trajectory, path, title: str = "") -> Path:
    """Write the preview picture atomically (a failed render leaves any earlier file in place).

    Args:
        traj: the trajectory.
        path: the PNG file (1200 x 500 pixels, 256 colours).
        title: the heading over the panels.

    Returns:
        ``path``.

    Example:
        ```python
        from inertia.output.preview import write_preview
        write_preview(inertia.run("rope", duration=0.5), "rope.png", title="rope")
        ```
    """
    path = Path(path)
    from PIL import Image
    fig = preview_figure(traj, title)
    fig.canvas.draw()
    rgb = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[:, :, :3])
    # 256 colours chosen to cover the picture: a few times smaller than full colour, small enough to commit
    picture = rgb.quantize(colors=256, method=Image.Quantize.MAXCOVERAGE, dither=Image.Dither.NONE)
    with atomic_path(path, keep_suffix=True) as tmp:
        picture.save(tmp, format="PNG")  # zlib's default level: optimize=True is slow for a few per cent
    return path
