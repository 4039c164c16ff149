"""preview.png: the final frame of a run, drawn as the movie draws it, beside its energy over time."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ._atomic import atomic_path
from .drawing import agg_figure
from .movie import FrameDrawer
from .plots import draw_plot

if TYPE_CHECKING:  # pragma: no cover
    from ..trajectory import Trajectory

SIZE = (1100, 480)


def write_preview(traj: Trajectory, path, title: str = "") -> Path:
    """Write the preview picture atomically (a failed render leaves any earlier file in place)."""
    path = Path(path)
    fig = agg_figure(SIZE)
    drawer = FrameDrawer(traj)
    last = traj.frames - 1
    ax = drawer.axes(fig, 1, 2, 1)
    drawer.draw_into(ax, last)
    ax.set_title(f"t = {traj.t[last]:.3f} s")
    energy = fig.add_subplot(1, 2, 2)
    draw_plot(energy, traj, "energy")
    energy.set_title("energy")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path, keep_suffix=True) as tmp:
        fig.savefig(tmp)
    return path
