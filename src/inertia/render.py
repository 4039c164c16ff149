"""Animations (MP4 through imageio-ffmpeg's bundled encoder, GIF through Pillow) and plots (matplotlib).

    render(traj, "movie.mp4", fps=30, size=(960, 720))
    plot(traj, "energy.png", what="energy")
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .drawing import Look, marker_sizes
from .errors import InertiaError
from .trajectory import Trajectory

BACKGROUND = "#ffffff"
PLOTS = ("energy", "paths", "contacts")


def _figure(size):
    """A figure on its own Agg canvas (no pyplot, no backend switch)."""
    from matplotlib.figure import Figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    w, h = size
    fig = Figure(figsize=(w / 100.0, h / 100.0), dpi=100, facecolor=BACKGROUND)
    FigureCanvasAgg(fig)
    return fig


class FrameDrawer:
    """Draws frame k of a trajectory onto a matplotlib figure: 3-D with a fixed camera looking at the
    bounds of the whole run, or 2-D with equal axes. Cloth grids are shaded surfaces, other springs lines,
    particles dots sized by mass, colliders translucent grey."""

    def __init__(self, traj: Trajectory, size=(960, 720), title: str | None = None):
        self.traj, self.size = traj, size
        self.look = Look(traj)
        self.fig = _figure(size)
        self.lo, self.hi = self.look.bounds()
        self.title = title or traj.scene.get("name", "")
        n = traj.x.shape[1]
        self.sizes = marker_sizes(traj.mass) * (60.0 if n < 50 else 12.0 if n < 400 else 3.0)

    def draw(self, k: int):
        fig, traj, look = self.fig, self.traj, self.look
        fig.clear()
        x = traj.x[k]
        if traj.dim == 3:
            from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection
            ax = fig.add_axes([-0.05, -0.05, 1.1, 1.05], projection="3d", computed_zorder=False)
            # y is up in scenes; matplotlib's vertical axis is z: plot (x, z, y)
            P = x[:, [0, 2, 1]]
            for verts, faces in look.collider_surfaces(float(traj.t[k])):
                ax.add_collection3d(Poly3DCollection(verts[:, [0, 2, 1]][faces], facecolor="#9aa4ad",
                                                     edgecolor="none", alpha=0.35, zorder=0))
            if len(look.quads):
                ax.add_collection3d(Poly3DCollection(P[look.quads], facecolors="#d9534f", edgecolors="#8b1e1b",
                                                     linewidths=0.2, alpha=0.9, shade=True, zorder=2))
            if len(look.segments):
                ax.add_collection3d(Line3DCollection(P[look.segments], colors="#2c3e50", linewidths=0.6,
                                                     zorder=3))
            rest = np.ones(len(x), dtype=bool)
            if len(look.quads):
                rest[look.quads.ravel()] = False
            if np.any(rest) or not len(look.quads):
                ax.scatter(P[rest, 0], P[rest, 1], P[rest, 2], s=self.sizes[rest], c="#1f77b4", depthshade=False,
                           zorder=4)
            lo, hi = self.lo[[0, 2, 1]], self.hi[[0, 2, 1]]
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            ax.set_zlim(lo[2], hi[2])
            ax.set_box_aspect(np.maximum(hi - lo, 1e-3))
            ax.view_init(elev=22, azim=-60)
            ax.set_xlabel("x")
            ax.set_ylabel("z")
            ax.set_zlabel("y")
        else:
            from matplotlib.collections import LineCollection
            ax = fig.add_subplot(111)
            for line in look.collider_surfaces(float(traj.t[k])):
                ax.fill(line[:, 0], line[:, 1], color="#9aa4ad", alpha=0.35) if len(line) > 2 else \
                    ax.plot(line[:, 0], line[:, 1], color="#59636b", lw=2)
            if len(look.segments):
                ax.add_collection(LineCollection(x[look.segments], colors="#2c3e50", linewidths=0.8))
            ax.scatter(x[:, 0], x[:, 1], s=self.sizes, c="#1f77b4", zorder=3)
            ax.set_xlim(self.lo[0], self.hi[0])
            ax.set_ylim(self.lo[1], self.hi[1])
            ax.set_aspect("equal")
        fig.suptitle(f"{self.title}   t = {traj.t[k]:.3f} s", fontsize=11, y=0.97)
        fig.canvas.draw()
        rgba = np.asarray(fig.canvas.buffer_rgba())
        return rgba[:, :, :3].copy()


def _frame_indices(traj: Trajectory, fps: float | None):
    """Frames to show for a movie at ``fps`` (default: the trajectory's own rate)."""
    rate = traj.settings.get("fps") or (1.0 / np.median(np.diff(traj.t)) if traj.frames > 1 else 30.0)
    fps = float(fps or rate)
    if traj.frames < 2:
        return np.arange(traj.frames), fps
    times = np.arange(traj.t[0], traj.t[-1] + 1e-9, 1.0 / fps)
    return np.searchsorted(traj.t, times - 1e-9).clip(0, traj.frames - 1), fps


def render(traj: Trajectory, path, fps: float | None = None, size=(960, 720), progress: bool | None = None):
    """Write an MP4 (H.264, yuv420p) or a GIF of every frame; returns the number of frames written."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise InertiaError(f"{path}: the movie must be .mp4 or .gif")
    w, h = (int(size[0]) // 2 * 2, int(size[1]) // 2 * 2)  # H.264 wants even sizes
    if w < 16 or h < 16:
        raise InertiaError(f"movie size {size[0]}x{size[1]} is too small")
    frames, fps = _frame_indices(traj, fps)
    drawer = FrameDrawer(traj, (w, h))
    if progress is None:
        progress = sys.stderr.isatty()
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(frames), unit="frame", desc=f"render {path.name}", file=sys.stderr, leave=False)
    tmp = path.with_name(path.stem + ".part" + path.suffix)
    try:
        if suffix == ".mp4":
            import imageio_ffmpeg
            writer = imageio_ffmpeg.write_frames(str(tmp), (w, h), fps=fps, codec="libx264",
                                                 pix_fmt_out="yuv420p", quality=7, macro_block_size=2,
                                                 ffmpeg_log_level="error")
            writer.send(None)
            for k in frames:
                writer.send(np.ascontiguousarray(drawer.draw(int(k))))
                if bar is not None:
                    bar.update(1)
            writer.close()
        else:
            from PIL import Image
            images = []
            for k in frames:
                images.append(Image.fromarray(drawer.draw(int(k))).quantize(colors=128))
                if bar is not None:
                    bar.update(1)
            images[0].save(tmp, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)),
                           loop=0)
        tmp.replace(path)
    finally:
        if bar is not None:
            bar.close()
        if tmp.exists():
            tmp.unlink()
    return len(frames)


def plot(traj: Trajectory, path, what: str = "energy", particles=None):
    """energy: kinetic, potential and total over time; paths: trajectories of chosen particles (default:
    up to 8 spread over the system); contacts: collisions and contacts per frame."""
    if what not in PLOTS:
        raise InertiaError(f"unknown plot {what!r}; plots: {', '.join(PLOTS)}")
    fig = _figure((900, 560))
    ax = fig.add_subplot(111)
    if what == "energy":
        if traj.kinetic is None:
            raise InertiaError("this trajectory has no energy records")
        ax.plot(traj.t, traj.kinetic, label="kinetic")
        ax.plot(traj.t, traj.potential, label="potential")
        ax.plot(traj.t, traj.energy, label="total", color="k", lw=1.5)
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
        for code, label in ((0, "collisions"), (1, "contacts"), (2, "interference")):
            counts = [int(np.sum(kind[fs[k]:fs[k + 1]] == code)) for k in range(traj.frames)]
            ax.plot(traj.t, counts, label=label)
        ax.set_ylabel("events per frame")
        ax.legend()
    if what != "paths" or traj.dim == 3:
        ax.set_xlabel("t (s)")
    ax.set_title(f"{traj.scene.get('name', '')}: {what}")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    return path


def animate(traj: Trajectory, size=(640, 480), interval: float | None = None):
    """A matplotlib FuncAnimation of the run (shows itself in Jupyter with ``.to_jshtml()``)."""
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation
    drawer = FrameDrawer(traj, size)
    fig, ax = plt.subplots(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    ax.axis("off")
    image = ax.imshow(drawer.draw(0))
    fig.tight_layout(pad=0)

    def update(k):
        image.set_data(drawer.draw(k))
        return (image,)

    step = interval or 1000.0 * (float(np.median(np.diff(traj.t))) if traj.frames > 1 else 0.04)
    anim = FuncAnimation(fig, update, frames=traj.frames, interval=step, blit=True)
    plt.close(fig)
    return anim
