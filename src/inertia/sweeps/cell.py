"""One cell of a sweep, run in a worker process: a plain top-level function (picklable for any executor)
that runs the cell's scene and returns its row of the sweep's table."""
from __future__ import annotations

import json
import os
import time
import traceback
import warnings
from pathlib import Path

import numpy as np

from ..output._atomic import atomic_path

#: one thread for each library that starts a pool, set in a worker's environment before it starts
ONE_THREAD = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "OPENBLAS_NUM_THREADS": "1"}
ROW_FILE, FRAME_FILE = "row.json", "frame.npz"


def cell_task(cell, name: str, base_dir: Path | None, out: Path, keep: bool = False,
              frame_time: float | None = None, allow_python: bool = False) -> dict:
    """The task ``run_cell`` takes for one cell.

    Args:
        cell: The ``grid.Cell``.
        name: The scene's name.
        base_dir: The scene file's folder, or None.
        out: The sweep's folder.
        keep: Keep the cell's trajectory.h5.
        frame_time: The simulated time (s) of the contact sheet's frame (None: the last).
        allow_python: Let ``type = "python"`` forces import their module.

    Returns:
        A plain dict (picklable, JSON-able) describing the cell's run.
    """
    return {"id": cell.id, "index": cell.index, "values": cell.values, "data": cell.data, "name": name,
            "base_dir": None if base_dir is None else str(base_dir), "out": str(Path(out).resolve()),
            "keep": keep, "frame_time": frame_time, "allow_python": allow_python}


def dask_setup(worker) -> None:
    """Dask's preload hook: a worker that preloads this module imports the simulation as it starts."""
    from .. import api  # noqa: F401


def run_cell(task: dict) -> dict:
    """Run one cell: ``task`` has the cell's ``id``, ``values``, scene ``data``, ``name``, ``base_dir``, the
    sweep's ``out`` folder, ``keep`` (trajectory.h5) and ``frame_time`` (the contact sheet's). Writes
    runs/ID/summary.json, frame.npz and row.json; returns the row. A diverged or failed run is a row too."""
    from threadpoolctl import threadpool_limits
    folder = Path(task["out"]) / "runs" / task["id"]
    folder.mkdir(parents=True, exist_ok=True)
    row = {"cell": task["id"], **task["values"], "status": "failed", "message": ""}
    start, cpu = time.perf_counter(), time.process_time()
    try:
        with threadpool_limits(1), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            row.update(_run(task, folder))
        # the row says what a stability warning foretold; the worker's stderr need not
        row["warnings"] = "; ".join(dict.fromkeys(str(w.message) for w in caught))
    except Exception as exc:  # a failed cell is data: the message says why
        row["message"] = f"{type(exc).__name__}: {exc}"
        (folder / "error.txt").write_text(traceback.format_exc())
    row["wall_s"], row["cpu_s"] = time.perf_counter() - start, time.process_time() - cpu
    row["worker_pid"] = os.getpid()
    if row["status"] != "failed":  # a finished cell is skipped by a rerun; a failed one is tried again
        with atomic_path(folder / ROW_FILE) as tmp:
            tmp.write_text(json.dumps(row, indent=1, default=float) + "\n")
    return row


def warm_cell(task: dict) -> None:
    """Run ``task``'s scene for one frame in a folder thrown away afterwards (a worker's warm-up: the imports,
    the kernels loaded from Numba's cache, the first calls)."""
    import copy
    import tempfile

    from ..scene import resolve
    from .grid import set_key
    data = copy.deepcopy(task["data"])
    set_key(data, "run.duration", 1.0 / resolve(data, task["name"])["run"]["fps"])
    with tempfile.TemporaryDirectory(prefix="inertia-warm-") as tmp:
        run_cell({**task, "data": data, "out": tmp})


def _run(task: dict, folder: Path) -> dict:
    from ..api import _write_json, simulate
    from .grid import build_scene
    base_dir = None if task["base_dir"] is None else Path(task["base_dir"])
    scene = build_scene(task["data"], task["name"], base_dir, task.get("allow_python", False))
    traj, summary, failure = simulate(scene, folder if task["keep"] else None, progress=False, preview=False)
    if not task["keep"]:
        _write_json(folder / "summary.json", summary)
    k = _frame_index(traj.t, task.get("frame_time"))
    np.savez(folder / FRAME_FILE, t=traj.t[k:k + 1], x=traj.x[k:k + 1], mass=traj.mass,
             pinned=traj.pinned if traj.pinned is not None else np.zeros(0, bool),
             springs=traj.springs if traj.springs is not None else np.zeros((0, 2), np.int64),
             faces=traj.faces if traj.faces is not None else np.zeros((0, 4), np.int64),
             colliders=json.dumps(traj.colliders), name=scene.name, final_x=traj.x[-1])
    row = {"status": "diverged" if failure is not None else "ok",
           "message": "" if failure is None else str(failure).split(". ")[0],
           "steps": summary["steps"], "frames": summary["frames"], "t_end": float(traj.t[-1]),
           "run_wall_s": summary["wall_s"]}
    for name, value in summary.items():  # the solver's counters (RunResult.statistics)
        if name == "contact" and isinstance(value, dict):
            row.update({f"contact_{k}": v for k, v in value.items()})
        elif name not in row and name not in ("scene", "platform", "divergence", "diverged", "wall_s") \
                and isinstance(value, (int, float)):
            row[name] = value
    e0, e1 = summary["energy_initial"], summary["energy_final"]
    row["energy_drift"] = e1 - e0
    row["energy_drift_rel"] = (e1 - e0) / abs(e0) if e0 else float("nan")
    row["max_strain"] = max_strain(scene.system, traj.x)
    for i, col in enumerate(scene.system.colliders):
        row[f"min_distance_{i}"] = min_distance(col, traj.x, traj.t)
    return row


def _frame_index(t: np.ndarray, at: float | None) -> int:
    """The frame nearest to time ``at`` (None: the last)."""
    return len(t) - 1 if at is None else int(np.argmin(np.abs(t - at)))


def max_strain(system, x: np.ndarray) -> float:
    """The largest |length / rest length - 1| of any spring over every finite frame.

    Args:
        system: The run's system (its ``Springs`` forces are measured; zero rest lengths are skipped).
        x: Positions (m), shape (frames, N, dim).

    Returns:
        The largest strain (dimensionless), nan with no springs.
    """
    from ..forces import Springs
    worst = float("nan")
    for force in system.forces:
        if not isinstance(force, Springs) or not len(force.pairs):
            continue
        pos = force.L > 0
        a, b = force.pairs[pos, 0], force.pairs[pos, 1]
        length = np.linalg.norm(x[:, a] - x[:, b], axis=-1)
        strain = np.abs(length / force.L[pos] - 1.0)
        strain = strain[np.isfinite(strain)]
        if strain.size:
            worst = float(strain.max()) if not np.isfinite(worst) else max(worst, float(strain.max()))
    return worst


def min_distance(collider, x: np.ndarray, t: np.ndarray) -> float:
    """The smallest signed distance of any particle to ``collider`` over every finite frame.

    Args:
        collider: The collider, its distance taken at each frame's time.
        x: Positions (m), shape (frames, N, dim).
        t: The frames' times (s), shape (frames,).

    Returns:
        The smallest distance (m; negative inside), inf when no frame is finite.
    """
    best = float("inf")
    for k in range(len(t)):
        xk = x[k]
        if not np.all(np.isfinite(xk)):
            continue
        phi, _ = collider.distance(xk, float(t[k]))
        best = min(best, float(np.min(phi)))
    return best
