"""Sweeps: many runs of one scene over a grid of scene values, integrators and steps, on Dask.

    import inertia
    df = inertia.sweep("cloth", {"forces[1].K": [200, 400], "integrator": ["rk4", "implicit_euler"]},
                       out="out/wedge")

Each cell's scene is validated before anything runs; each cell runs in a worker process (an embedded Dask
LocalCluster by default, or the given Dask Client or concurrent.futures.Executor) and writes
DIR/runs/CELL/; the table, DIR/sweep.csv, has one row per cell. See docs/sweeps.md."""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from .. import _lazy

__all__ = ["sweep", "SHORT_KEYS", "Cell", "cells"]
# the grid's names load the scene machinery (SciPy, Numba) on first use, so that the command line's parser,
# which imports this package, stays fast
_LAZY = {"SHORT_KEYS": "grid", "Cell": "grid", "cells": "grid"}
__getattr__, __dir__ = _lazy.lazy(__name__, globals(), _LAZY)

OUTPUTS = ("csv", "contact-sheet", "html")


def sweep(scene, axes: dict, out: str | os.PathLike = "out/sweep", client=None, zip: bool = False,
          keep_trajectories: bool = False, workers: int | None = None, frame_time: float | None = None,
          outputs=OUTPUTS, progress: bool | None = None, allow_python: bool = False):
    """Run one scene at every cell of a grid of scene values; returns the table, one row per cell.

    Cells already done in ``out`` (same resolved scene) are not run again.

    Args:
        scene: A TOML path, a built-in scene name or a scene dict.
        axes: ``{key path: values}``: ``"forces[1].K"``, ``"run.dt"`` (s), or the short ``"integrator"``, ``"dt"``.
        out: The sweep's folder: DIR/runs/CELL/ per cell and DIR/sweep.csv.
        client: A Dask Client or any concurrent.futures.Executor; None starts a LocalCluster of ``workers``
            processes for the call.
        zip: Pair the axes' values element by element instead of taking every combination.
        keep_trajectories: Keep each cell's trajectory.h5.
        workers: The LocalCluster's processes (default: the physical cores); unused with ``client``.
        frame_time: The simulated time (s) of each cell's frame in the contact sheet (None: the last frame).
        outputs: Which of ``"contact-sheet"`` and ``"html"`` to write (the table, sweep.csv, always is).
        progress: Show a progress bar over cells (None: when stderr is a terminal).
        allow_python: Let the scene's ``type = "python"`` forces import their module.

    Returns:
        A pandas DataFrame, one row per cell (also written to DIR/sweep.csv).

    Raises:
        SceneError: Before anything runs, if any cell's scene is invalid.
    """
    require_extra()
    import pandas as pd

    from . import report
    from .cell import ROW_FILE, cell_task
    from .grid import cells, read_scene
    from .engine import execute, local_cluster, physical_cores
    data, name, base_dir = read_scene(scene)
    grid = cells(data, name, base_dir, axes, zip, allow_python)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows: dict[int, dict] = {}
    tasks = []
    for cell in grid:
        done = out / "runs" / cell.id / ROW_FILE
        if done.is_file():
            rows[cell.index] = {**json.loads(done.read_text()), **cell.values}
            continue
        tasks.append(cell_task(cell, name, base_dir, out, keep_trajectories, frame_time, allow_python))
    index_of = {task["id"]: task["index"] for task in tasks}
    bar = _Progress(len(grid), len(rows), progress)

    def on_row(row):
        rows[index_of[row["cell"]]] = row
        bar.update(row["status"])

    try:
        if tasks and client is None:
            with local_cluster(min(workers or physical_cores(), len(tasks)), warm=tasks[0]) as own:
                execute(own, tasks, on_row)
        else:
            execute(client, tasks, on_row)
    finally:
        bar.close()
        df = pd.DataFrame([rows[i] for i in sorted(rows)])
        if len(df):
            report.write_table(df, out)
    finished = [rows[i] for i in sorted(rows)]
    if "contact-sheet" in outputs:
        report.contact_sheet(finished, axes, zip, out)
    if "html" in outputs:
        report.write_html(df, axes, out)
    return df


def require_extra() -> None:
    """An InertiaError naming the pip command when the sweep extra (Dask distributed, pandas, plotly) is
    missing."""
    import importlib.util

    from ..errors import InertiaError
    missing = [m for m in ("pandas", "dask", "distributed", "plotly") if importlib.util.find_spec(m) is None]
    if missing:
        raise InertiaError(f"sweeps need {', '.join(missing)}: pip install 'inertia[sweep]' (Dask distributed, "
                           f"pandas and plotly)")


class _Progress:
    """A tqdm bar over cells, its postfix counting ok / diverged / failed (off when stderr is no terminal)."""

    def __init__(self, total: int, skipped: int, enabled: bool | None):
        self.counts = {"ok": 0, "diverged": 0, "failed": 0}
        self.bar = None
        if enabled if enabled is not None else sys.stderr.isatty():
            from tqdm import tqdm
            self.bar = tqdm(total=total, initial=skipped, unit="cell", desc="sweep", file=sys.stderr)

    def update(self, status: str) -> None:
        self.counts[status] = self.counts.get(status, 0) + 1
        if self.bar is not None:
            self.bar.set_postfix(self.counts, refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
