"""preview.png: the final frame of a run beside its energy over time."""
from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

MAX_LINES = 30000


def _sizes(mass, pinned):
    m = np.asarray(mass, dtype=float)
    s = 4.0 + 36.0 * (m / m.max()) ** (1.0 / 3.0) if m.max() > 0 else np.full(len(m), 8.0)
    return s * min(1.0, 20.0 / len(m))


def draw_frame(ax, traj, k: int = -1) -> None:
    """Particles (sized by mass, pinned ones red) and springs as lines, on a 2-D or 3-D axis."""
    x = traj.x[k]
    springs = traj.springs if traj.springs is not None else np.zeros((0, 2), dtype=int)
    if len(springs) > MAX_LINES:
        springs = springs[:: int(np.ceil(len(springs) / MAX_LINES))]
    colors = np.where(traj.pinned, "tab:red", "tab:blue")
    sizes = _sizes(traj.mass, traj.pinned)
    if traj.dim == 3:
        from mpl_toolkits.mplot3d.art3d import Line3DCollection
        # y is up: draw (x, z, y) so the plot's vertical axis is y
        p = x[:, [0, 2, 1]]
        if len(springs):
            ax.add_collection3d(Line3DCollection(p[springs], colors="0.45", linewidths=0.4))
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=sizes, c=colors, depthshade=False)
        allp = traj.x[:, :, [0, 2, 1]].reshape(-1, 3)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        c, r = 0.5 * (lo + hi), 0.5 * max(float(np.max(hi - lo)), 1e-9) * 1.05
        ax.set_xlim(c[0] - r, c[0] + r)
        ax.set_ylim(c[1] - r, c[1] + r)
        ax.set_zlim(c[2] - r, c[2] + r)
        ax.set_xlabel("x")
        ax.set_ylabel("z")
        ax.set_zlabel("y")
    else:
        if len(springs):
            ax.add_collection(LineCollection(x[springs], colors="0.45", linewidths=0.6))
        ax.scatter(x[:, 0], x[:, 1], s=sizes, c=colors, zorder=3)
        allp = traj.x.reshape(-1, 2)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        pad = 0.05 * max(float(np.max(hi - lo)), 1e-9)
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
    ax.set_title(f"t = {traj.t[k]:.3f} s")


def draw_energy(ax, traj) -> None:
    ax.plot(traj.t, traj.kinetic, label="kinetic")
    ax.plot(traj.t, traj.potential, label="potential")
    ax.plot(traj.t, traj.energy, label="total", color="k", lw=1.5)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("energy (J)")
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    ax.set_title("energy")


def write_preview(traj, path, title: str = "") -> Path:
    """Write the preview picture atomically (a failed render leaves any earlier file in place)."""
    path = Path(path)
    fig = plt.figure(figsize=(11, 4.8), dpi=100)
    ax = fig.add_subplot(1, 2, 1, projection="3d" if traj.dim == 3 else None)
    draw_frame(ax, traj)
    draw_energy(fig.add_subplot(1, 2, 2), traj)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".part.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)
    return path
