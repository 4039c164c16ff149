"""Animations of a trajectory: MP4 through imageio-ffmpeg's bundled encoder, GIF through Pillow, and a
matplotlib animation for notebooks; every frame drawn by ``FrameDrawer``.

    render(traj, "movie.mp4", fps=30, size=(960, 720))
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InertiaError
from ._atomic import atomic_path
from .drawing import Scenery, agg_figure, marker_sizes, z_up

if TYPE_CHECKING:  # pragma: no cover
    from ..trajectory import Trajectory

#: the colours of particle paths, none of them the particles' blue or the cloth's red
TRAIL_COLOURS = ("#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f")
#: the rectangle of a 3-D frame's axes on a figure of its own (the axes draw inside their own margin)
FULL_3D = (-0.05, -0.05, 1.1, 1.05)


class FrameDrawer:
    """Draws frame k of a trajectory: 3-D with a fixed camera looking at the bounds of the whole run, or
    2-D with equal axes. Cloth is a shaded surface, other springs lines, particles dots sized by mass,
    colliders translucent grey.

    Args:
        traj: the trajectory to draw.
        size: (width, height) of a frame, pixels.
        title: the title before each frame's time (default: the scene's name).
    """

    def __init__(self, traj: Trajectory, size=(960, 720), title: str | None = None):
        self.traj, self.size = traj, size
        self.scenery = Scenery(traj)
        # what draw_rgba() renders with, made at its first call: the figure, its axes, the picture of what stands
        # still, the title
        self.fig = self._ax = self._background = self._title = None
        self.lo, self.hi = self.scenery.bounds()
        self.title = title or traj.scene.get("name", "")
        n = traj.x.shape[1]
        self.sizes = marker_sizes(traj.mass) * (60.0 if n < 50 else 12.0 if n < 400 else 3.0)
        self.ticks = 6  # 3-D: about this many ticks along the longest side of the box

    def axes(self, fig, *subplot):
        """New axes on ``fig`` for a frame: add_subplot's arguments, or none for the whole figure."""
        kw = {"projection": "3d", "computed_zorder": False} if self.traj.dim == 3 else {}
        if subplot:
            return fig.add_subplot(*subplot, **kw)
        return fig.add_axes(FULL_3D, **kw) if self.traj.dim == 3 else fig.add_subplot(111)

    def draw_into(self, ax, k: int, trails=()) -> None:
        """Draw frame k onto ``ax`` (made by ``axes``), with the paths of the particles ``trails`` (indices):
        solid up to frame k, faint after it."""
        self._add(ax, k, trails)
        self._frame(ax)

    def _add(self, ax, k: int, trails=(), part: str = "all") -> None:
        """Add frame k's artists to ``ax``: ``part`` "all", "still" (the colliders that do not move: the same in
        every frame) or "moving" (everything else)."""
        traj, scenery = self.traj, self.scenery
        x = traj.x[k]
        colliders = scenery.collider_surfaces(float(traj.t[k]), {"all": None, "still": False, "moving": True}[part])
        if part == "still":
            trails, x = (), None
        paths = [(traj.x[:, i], TRAIL_COLOURS[j % len(TRAIL_COLOURS)]) for j, i in enumerate(trails)]
        if traj.dim == 3:
            from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection
            for verts, faces in colliders:
                ax.add_collection3d(Poly3DCollection(z_up(verts)[faces], facecolor="#9aa4ad",
                                                     edgecolor="none", alpha=0.35, zorder=0))
            if x is None:
                return
            P = z_up(x)
            if len(scenery.quads):
                ax.add_collection3d(Poly3DCollection(P[scenery.quads], facecolors="#d9534f",
                                                     edgecolors="#8b1e1b", linewidths=0.2, alpha=0.9,
                                                     shade=True, zorder=2))
            if len(scenery.segments):
                ax.add_collection3d(Line3DCollection(P[scenery.segments], colors="#2c3e50", linewidths=0.6,
                                                     zorder=3))
            for path, colour in paths:
                Q = z_up(path)
                ax.plot(Q[:k + 1, 0], Q[:k + 1, 1], Q[:k + 1, 2], color=colour, lw=1.2, alpha=0.9, zorder=3.5)
                ax.plot(Q[k:, 0], Q[k:, 1], Q[k:, 2], color=colour, lw=0.8, alpha=0.3, zorder=3.5)
            rest = np.ones(len(x), dtype=bool)
            if len(scenery.quads):
                rest[scenery.quads.ravel()] = False
            if np.any(rest) or not len(scenery.quads):
                ax.scatter(P[rest, 0], P[rest, 1], P[rest, 2], s=self.sizes[rest], c="#1f77b4", depthshade=False,
                           zorder=4)
        else:
            from matplotlib.collections import LineCollection
            for line in colliders:
                ax.fill(line[:, 0], line[:, 1], color="#9aa4ad", alpha=0.35) if len(line) > 2 else \
                    ax.plot(line[:, 0], line[:, 1], color="#59636b", lw=2)
            if x is None:
                return
            if len(scenery.segments):
                ax.add_collection(LineCollection(x[scenery.segments], colors="#2c3e50", linewidths=0.8))
            for path, colour in paths:
                ax.plot(path[:k + 1, 0], path[:k + 1, 1], color=colour, lw=1.2, alpha=0.9, zorder=2.5)
                ax.plot(path[k:, 0], path[k:, 1], color=colour, lw=0.8, alpha=0.3, zorder=2.5)
            ax.scatter(x[:, 0], x[:, 1], s=self.sizes, c="#1f77b4", zorder=3)

    def _frame(self, ax) -> None:
        """The fixed bounds and camera of every frame."""
        if self.traj.dim == 3:
            self._frame_3d(ax)
        else:
            ax.set_xlim(self.lo[0], self.hi[0])
            ax.set_ylim(self.lo[1], self.hi[1])
            ax.set_aspect("equal")

    def _frame_3d(self, ax) -> None:
        """The fixed 3-D box and camera: equal scale on every axis, ticks by each side's length; the flat axis
        of a planar run loses its ticks and the panel says which plane the motion is in."""
        from matplotlib.ticker import MaxNLocator
        scenery = self.scenery
        lo, hi = z_up(self.lo), z_up(self.hi)
        size = np.maximum(hi - lo, 1e-3)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(size)
        ax.view_init(*scenery.view())
        for axis, name, side in zip((ax.xaxis, ax.yaxis, ax.zaxis), "xzy", size / size.max()):
            axis.set_major_locator(MaxNLocator(nbins=max(3, round(self.ticks * float(side)))))
            axis.set_label_text(name)
        for scene_axis in np.flatnonzero(scenery.flat()):
            at = 0.5 * (scenery.lo[scene_axis] + scenery.hi[scene_axis])
            at = 0.0 if abs(at) < 1e-9 * scenery.span else float(f"{at:.4g}")
            axis = (ax.xaxis, ax.zaxis, ax.yaxis)[scene_axis]
            axis.set_ticks([])
            axis.set_label_text("")
            ax.text2D(0.02, 0.98, f"motion in the plane {'xyz'[scene_axis]} = {at:g}", transform=ax.transAxes,
                      va="top", fontsize=8, color="#59636b")

    def draw(self, k: int) -> np.ndarray:
        """Frame k as an RGB image (H, W, 3) of ``size``, titled with the scene's name and the time."""
        return self.draw_rgba(k)[:, :, :3].copy()

    def draw_rgba(self, k: int) -> np.ndarray:
        """Frame k as the canvas's own RGBA pixels (H, W, 4), valid until the next call.

        The axes, the fixed camera and the still colliders are drawn once; each frame starts from a copy of
        that picture and draws over it what moves and the title, in the order a full draw would."""
        if self.fig is None:
            self.fig = agg_figure(self.size)
            self._ax = self.axes(self.fig)
            self._add(self._ax, 0, part="still")
            self._frame(self._ax)
            self.fig.canvas.draw()
            self._background = self.fig.canvas.copy_from_bbox(self.fig.bbox)
            self._title = self.fig.suptitle("", fontsize=11, y=0.97)
        ax, canvas = self._ax, self.fig.canvas
        canvas.restore_region(self._background)
        before = set(ax.get_children())
        self._add(ax, k, part="moving")
        moving = [a for a in ax.get_children() if a not in before]
        for artist in moving:  # 3-D collections are projected before any is drawn (as Axes3D.draw does)
            if hasattr(artist, "do_3d_projection"):
                artist.do_3d_projection()
        renderer = canvas.get_renderer()
        for artist in sorted(moving, key=lambda a: a.get_zorder()):
            artist.draw(renderer)
            artist.remove()
        self._title.set_text(f"{self.title}   t = {self.traj.t[k]:.3f} s")
        self._title.draw(renderer)
        return np.asarray(canvas.buffer_rgba())


def _frame_indices(traj: Trajectory, fps: float | None):
    """Frames to show for a movie at ``fps`` (default: the trajectory's own rate)."""
    fps = float(fps or traj.fps)
    if traj.frames < 2:
        return np.arange(traj.frames), fps
    times = np.arange(traj.t[0], traj.t[-1] + 1e-9, 1.0 / fps)
    return np.searchsorted(traj.t, times - 1e-9).clip(0, traj.frames - 1), fps


def render(traj: Trajectory, path, fps: float | None = None, size=(960, 720), progress: bool | None = None):
    """Write an MP4 (H.264, yuv420p) or a GIF of every frame; returns the number of frames written.

    The movie's frame at time t shows the first recorded frame at or after t, so an ``fps`` below the run's
    skips frames and one above it repeats them. The file is written atomically: a failed render leaves any
    earlier file in place.

    Args:
        traj: the trajectory to draw.
        path: the movie file, ``.mp4`` (H.264 through imageio-ffmpeg's bundled ffmpeg) or ``.gif`` (Pillow,
            128 colours, looping).
        fps: the movie's frames per second (default: the run's recorded rate).
        size: (width, height), pixels; rounded down to even numbers (H.264 needs them), at least 16.
        progress: a progress bar on stderr (None: when stderr is a terminal).

    Returns:
        The number of frames written.

    Raises:
        InertiaError: the suffix is neither .mp4 nor .gif, or the size is under 16 pixels.

    Example:
        ```python
        from inertia.output.movie import render
        traj = inertia.run("rope", duration=0.5)
        render(traj, "rope.gif", fps=15, size=(480, 360))    # 8 frames
        ```
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise InertiaError(f"{path}: the movie must be .mp4 or .gif")
    w, h = (int(size[0]) // 2 * 2, int(size[1]) // 2 * 2)  # H.264 wants even sizes
    if w < 16 or h < 16:
        raise InertiaError(f"movie size {size[0]}x{size[1]} is too small")
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise InertiaError(f"the movie's fps must be a positive number, got {fps}")
    frames, fps = _frame_indices(traj, fps)
    drawer = FrameDrawer(traj, (w, h))
    if progress is None:
        progress = sys.stderr.isatty()
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(frames), unit="frame", desc=f"render {path.name}", file=sys.stderr, leave=False)
    try:
        with atomic_path(path, keep_suffix=True) as tmp:
            if suffix == ".mp4":
                import imageio_ffmpeg
                # x264's veryfast preset: much faster than the default at about its quality; one encoding
                # thread keeps pace with the drawing, costs less than several and gives the same file on every
                # machine (docs/benchmarks.md)
                writer = imageio_ffmpeg.write_frames(str(tmp), (w, h), fps=fps, codec="libx264",
                                                     pix_fmt_in="rgba", pix_fmt_out="yuv420p", quality=7,
                                                     macro_block_size=2, ffmpeg_log_level="error",
                                                     output_params=["-preset", "veryfast", "-threads", "1"])
                writer.send(None)
                for k in frames:
                    writer.send(drawer.draw_rgba(int(k)))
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
    finally:
        if bar is not None:
            bar.close()
    return len(frames)


def animate(traj: Trajectory, size=(640, 480), interval: float | None = None):
    """A matplotlib FuncAnimation of the run (shows itself in Jupyter with ``.to_jshtml()``).

    Args:
        traj: the trajectory to draw, one animation frame per recorded frame.
        size: (width, height), pixels.
        interval: the time between animation frames, milliseconds (default: 1000 / the run's fps, real time).

    Returns:
        The ``matplotlib.animation.FuncAnimation`` (its figure is closed, so pyplot does not show it twice).

    Example:
        ```python
        from IPython.display import HTML
        HTML(animate(traj).to_jshtml())          # or traj.animate()
        ```
    """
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

    anim = FuncAnimation(fig, update, frames=traj.frames, interval=interval or 1000.0 / traj.fps, blit=True)
    plt.close(fig)
    return anim
