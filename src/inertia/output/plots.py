"""Plots of a trajectory over time (matplotlib on an Agg canvas).

    plot(traj, "energy.png", what="energy")
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InertiaError
from ..events import KIND_NAMES
from ._atomic import atomic_path
from .drawing import agg_figure

if TYPE_CHECKING:  # pragma: no cover
    from ..trajectory import Trajectory

#: what ``plot`` draws (the CLI's ``plot --what`` choices)
PLOTS = ("energy", "paths", "contacts")


def draw_plot(ax, traj: Trajectory, what: str = "energy", particles=None) -> None:
    """Draw plot ``what`` (one of PLOTS) of ``traj`` onto the matplotlib axes ``ax``.

    Args:
        ax: the matplotlib Axes to draw on.
        traj: the trajectory.
        what: ``"energy"`` (kinetic, potential and total, J, against t), ``"paths"`` (the chosen particles'
            paths, m: in the plane in 2-D, height y against t in 3-D) or ``"contacts"`` (events per frame of
            each kind).
        particles: for ``"paths"``, the particle indices (default: up to 8 spread over the system).

    Raises:
        InertiaError: an unknown plot, a particle index out of range, or a trajectory without the records the
            plot needs (energies, contacts).
    """
    if what not in PLOTS:
        raise InertiaError(f"unknown plot {what!r}; plots: {', '.join(PLOTS)}")
    if what == "energy":
        if traj.kinetic is None:
            raise InertiaError("this trajectory has no energy records")
        dots = {"marker": "o"} if traj.frames < 3 else {}  # one or two frames: no line to see
        ax.plot(traj.t, traj.kinetic, label="kinetic", **dots)
        ax.plot(traj.t, traj.potential, label="potential", **dots)
        ax.plot(traj.t, traj.energy, label="total", color="k", lw=1.5, **dots)
        ax.set_ylabel("energy (J)")
        ax.legend()
    elif what == "paths":
        n = traj.x.shape[1]
        chosen = np.unique(np.linspace(0, n - 1, min(n, 8)).astype(int)) if particles is None else \
            np.asarray(particles, dtype=int)
        if chosen.size and (chosen.min() < 0 or chosen.max() >= n):
            raise InertiaError(f"particle index out of range for {n} particles")
        if traj.dim == 2:
            for i in chosen:
                ax.plot(traj.x[:, i, 0], traj.x[:, i, 1], label=f"particle {i}")
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
            ax.set_aspect("equal", adjustable="datalim")
        else:
            for i in chosen:
                ax.plot(traj.t, traj.x[:, i, 1], label=f"particle {i}")
            ax.set_ylabel("height y (m)")
        ax.legend(fontsize=8)
    else:
        if not traj.contacts:
            raise InertiaError("this trajectory has no contact records (no colliders)")
        fs, kind = traj.contacts["frame_start"], traj.contacts["kind"]
        for code, name in enumerate(KIND_NAMES):
            counts = [int(np.sum(kind[fs[k]:fs[k + 1]] == code)) for k in range(traj.frames)]
            ax.plot(traj.t, counts, label=name)
        ax.set_ylabel("events per frame")
        ax.legend()
    if what != "paths" or traj.dim == 3:
        ax.set_xlabel("t (s)")
    ax.grid(alpha=0.3)


def plot(traj: Trajectory, path, what: str = "energy", particles=None):
    """Write plot ``what`` to the image file ``path``: energy: kinetic, potential and total over time; paths:
    trajectories of chosen particles (default: up to 8 spread over the system); contacts: collisions,
    contacts and interference push-outs per frame.

    Args:
        traj: the trajectory.
        path: the image file (its suffix, such as .png, .svg or .pdf, picks matplotlib's format), 900 x 560
            pixels in a raster format; written atomically.
        what: one of PLOTS: ``"energy"``, ``"paths"`` or ``"contacts"`` (see ``draw_plot``).
        particles: for ``"paths"``, the particle indices.

    Returns:
        ``path``.

    Example:
        ```python
        from inertia.output.plots import plot
        plot(inertia.run("rope", duration=0.5), "paths.png", what="paths")
        ```
    """
    fig = agg_figure((900, 560))
    formats = fig.canvas.get_supported_filetypes()
    if Path(path).suffix.lower().lstrip(".") not in formats:
        raise InertiaError(f"{path}: its suffix names no image format matplotlib writes (one of: "
                           f"{', '.join(sorted(formats))})")
    ax = fig.add_subplot(111)
    draw_plot(ax, traj, what, particles)
    ax.set_title(f"{traj.scene.get('name', '')}: {what}")
    fig.tight_layout()
    with atomic_path(path, keep_suffix=True) as tmp:
        fig.savefig(tmp)
    return path
