"""A sweep's outputs: sweep.csv (and sweep.parquet where pyarrow imports), the contact sheet (one labelled
thumbnail per cell on the grid of the first two axes) and sweep.html (the table and a plot of any metric
against the first axis, self-contained)."""
from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np

from ..output._atomic import atomic_path
from .cell import FRAME_FILE

#: one contact-sheet tile, pixels (width, height)
TILE = (260, 220)
DIVERGED_RED, FAILED_GREY = "#c0392b", "#7f7f7f"


def write_table(df, out: Path) -> list[Path]:
    """Write sweep.csv, and sweep.parquet when pyarrow is installed.

    Args:
        df: The sweep's table (a pandas DataFrame).
        out: The sweep's folder.

    Returns:
        The files written.
    """
    written = [out / "sweep.csv"]
    with atomic_path(written[0], keep_suffix=True) as tmp:
        df.to_csv(tmp, index=False)
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return written
    written.append(out / "sweep.parquet")
    with atomic_path(written[1], keep_suffix=True) as tmp:
        df.astype({c: str for c in df.columns if df[c].dtype == object}).to_parquet(tmp, index=False)
    return written


def sheet_shape(count: int, axes: dict, zip_axes: bool) -> tuple[int, int]:
    """(rows, columns) of the contact sheet: the second axis across, the rest down (zip: nearly square).

    Args:
        count: The number of cells.
        axes: ``{key path: values}``.
        zip_axes: Whether the axes were zipped.

    Returns:
        The sheet's rows and columns of tiles.
    """
    if len(axes) >= 2 and not zip_axes:
        cols = len(list(axes.values())[1])
    else:
        cols = max(1, math.ceil(math.sqrt(count)))
    return math.ceil(count / cols), cols


def _frame(path: Path):
    """The one-frame Trajectory a cell kept for its thumbnail."""
    from ..trajectory import Trajectory
    z = np.load(path)
    faces = z["faces"] if len(z["faces"]) else None
    return Trajectory(t=z["t"], x=z["x"], v=np.zeros_like(z["x"]), mass=z["mass"], pinned=z["pinned"],
                      springs=z["springs"], faces=faces, colliders=json.loads(str(z["colliders"])),
                      scene={"name": str(z["name"])})


def label(row: dict, keys: list[str]) -> str:
    """A tile's label: ``key=value`` for each of ``keys`` the row gives (the last part of each key path).

    Args:
        row: One row of the sweep's table, as a dict.
        keys: The axes' key paths.

    Returns:
        The label, comma-separated.
    """
    def fmt(v):
        return f"{v:g}" if isinstance(v, float) else str(v)
    return ", ".join(f"{k.split('.')[-1]}={fmt(row[k])}" for k in keys if _given(row.get(k)))


def _given(value) -> bool:
    """An axis value that says something (None, a key left at its default, or NaN are left out of labels)."""
    return value is not None and not (isinstance(value, float) and math.isnan(value))


def contact_sheet(rows: list[dict], axes: dict, zip_axes: bool, out: Path) -> Path:
    """Write DIR/contact-sheet.png: each cell's kept frame as a tile of TILE pixels, labelled with its axis values.

    A diverged cell's title is red; a failed cell is a grey tile saying so.

    Args:
        rows: The cells' rows, in grid order.
        axes: ``{key path: values}``.
        zip_axes: Whether the axes were zipped.
        out: The sweep's folder.

    Returns:
        The image's path.
    """
    from PIL import Image
    from ..output.drawing import agg_figure
    from ..output.movie import FrameDrawer
    keys = list(axes)
    nrows, ncols = sheet_shape(len(rows), axes, zip_axes)
    fig = agg_figure((ncols * TILE[0], nrows * TILE[1]))
    grid = fig.add_gridspec(nrows, ncols, left=0.0, right=1.0, bottom=0.0, top=1.0 - 32.0 / (nrows * TILE[1]),
                            wspace=0.05, hspace=0.25)
    for slot, row in enumerate(rows):
        spot = grid[slot // ncols, slot % ncols]
        path = out / "runs" / str(row["cell"]) / FRAME_FILE
        text = textwrap.fill(label(row, keys), 44, break_on_hyphens=False)
        if row.get("status") == "failed" or not path.is_file():
            ax = fig.add_subplot(spot)
            ax.set_axis_off()
            ax.text(0.5, 0.5, "FAILED", ha="center", va="center", color=FAILED_GREY, fontsize=14)
            ax.set_title(text, fontsize=7, color=FAILED_GREY)
            continue
        traj = _frame(path)
        drawer = FrameDrawer(traj)
        drawer.sizes, drawer.ticks = drawer.sizes * 0.25, 0
        ax = drawer.axes(fig, spot)
        drawer.draw_into(ax, 0)
        ax.set_axis_off()
        diverged = row.get("status") == "diverged"
        ax.set_title(("DIVERGED " if diverged else "") + f"{text}\nt = {traj.t[0]:.3g} s", fontsize=7,
                     color=DIVERGED_RED if diverged else "black")
    fig.canvas.draw()
    image = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[:, :, :3])
    target = out / "contact-sheet.png"
    with atomic_path(target, keep_suffix=True) as tmp:
        image.save(tmp, format="PNG", optimize=True)
    return target


def metric_columns(df, axes: dict) -> list[str]:
    """The table's numeric columns other than the axes, ``cell`` and ``worker_pid``: the metrics the HTML plot offers.

    Args:
        df: The sweep's table (a pandas DataFrame).
        axes: ``{key path: values}``.

    Returns:
        The column names.
    """
    skip = set(axes) | {"cell", "worker_pid"}
    return [c for c in df.columns if c not in skip and df[c].dtype.kind in "fiu"]


def write_html(df, axes: dict, out: Path) -> Path:
    """Write DIR/sweep.html: a metric (chosen in a menu) against the first axis, one line per value of the others.

    The table follows the plot; plotly's JavaScript is embedded (no network needed).

    Args:
        df: The sweep's table (a pandas DataFrame).
        axes: ``{key path: values}``.
        out: The sweep's folder.

    Returns:
        The page's path.
    """
    import plotly.graph_objects as go
    keys = list(axes)
    metrics = metric_columns(df, axes) or ["wall_s"]
    first, rest = keys[0], keys[1:]
    # an axis of arrays or tables (lists, dicts: unhashable) is grouped by its values' text
    keyed = df.astype({k: str for k in rest if df[k].dtype == object})
    groups = keyed.groupby(rest, sort=False, dropna=False) if rest else [((), df)]
    fig = go.Figure()
    for name, part in groups:
        name = name if isinstance(name, tuple) else (name,)
        text = ", ".join(f"{k}={v}" for k, v in zip(rest, name)) or first
        fig.add_trace(go.Scatter(x=part[first].astype(str) if part[first].dtype == object else part[first],
                                 y=part[metrics[0]], mode="lines+markers", name=text,
                                 customdata=part[metrics], hovertext=part["status"]))
    buttons = [dict(label=m, method="update",
                    args=[{"y": [part[m] for _, part in groups]}, {"yaxis": {"title": {"text": m}}}])
               for m in metrics]
    fig.update_layout(title="sweep: metric against " + first, xaxis_title=first, yaxis_title=metrics[0],
                      updatemenus=[dict(buttons=buttons, direction="down", x=1.0, y=1.15)], height=520)
    plot = fig.to_html(include_plotlyjs=True, full_html=False)
    table = df.to_html(index=False, na_rep="", float_format=lambda z: f"{z:.6g}", border=0)
    page = ("<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>inertia sweep</title><style>"
            "body{font-family:sans-serif} table{border-collapse:collapse;font-size:12px}"
            "td,th{padding:2px 6px;border-bottom:1px solid #ddd}</style></head><body>\n"
            f"<h1>inertia sweep: {len(df)} cells</h1>\n{plot}\n<h2>cells</h2>\n{table}\n</body></html>\n")
    target = out / "sweep.html"
    with atomic_path(target, keep_suffix=True) as tmp:
        tmp.write_text(page)
    return target
