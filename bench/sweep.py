"""issue 15's sweep benchmark: eight cells of the default cloth (grid[0].damping over eight values), run one
after another in this process (serial), then on an embedded Dask LocalCluster of N worker processes.

    python bench/sweep.py [--workers 2] [--duration 3.0]
    python bench/sweep.py --profile [--duration 3.0]

Prints one JSON object: serial_s (the eight cells, compiled first by a one-cell warm-up), startup_s (the
LocalCluster, its Client and the workers' one-frame warm-up), sweep_s (the sweep on it, start-up excluded),
bound_s = 1.2 serial_s / N (the target), per cell the wall and CPU seconds in this process and in the workers,
run_s (the simulation alone), overhead_s (each cell's wall time less its run: scene building, metrics and
output), idle_s (the workers' time not spent in a cell: scheduling and result transfer) and parent_cpu_s
(the CPU seconds this process, which holds the scheduler, the nannies and the client, spent during the sweep).

--profile instead prints the CPU seconds of each part of a cell (scene building and validation, Simulation
set-up, the run, summary.json, frame.npz, the metrics) in this process and in one worker, for the worker's
first cell with and without the warm-up and for its later cells (median)."""
from __future__ import annotations

import argparse
import contextlib
import functools
import json
import os
import statistics
import tempfile
import time

import inertia
from inertia.sweeps.cell import cell_task, run_cell
from inertia.sweeps.engine import execute, local_cluster
from inertia.sweeps.grid import cells, read_scene

DAMPINGS = [0.01, 0.015, 0.02, 0.025, 0.03, 0.035, 0.04, 0.045]


def tasks(out: str, duration: float) -> list[dict]:
    data, name, base = read_scene("cloth")
    data["run"]["duration"] = duration
    return [cell_task(c, name, base, out) for c in cells(data, name, base, {"grid[0].damping": DAMPINGS})]


def _mean(rows: list[dict], key: str) -> float:
    return sum(r[key] for r in rows) / len(rows)


def timing(workers: int, duration: float) -> dict:
    """The serial run and the sweep of the eight cells, timed."""
    with tempfile.TemporaryDirectory() as tmp:
        run_cell(tasks(os.path.join(tmp, "warm"), 1.0 / 30.0)[0])  # compiles the kernels (Numba's disk cache)
        start = time.perf_counter()
        serial = [run_cell(t) for t in tasks(os.path.join(tmp, "serial"), duration)]
        serial_s = time.perf_counter() - start
        sweep_tasks = tasks(os.path.join(tmp, "sweep"), duration)
        start = time.perf_counter()
        with local_cluster(workers, warm=sweep_tasks[0]) as client:
            startup_s = time.perf_counter() - start
            rows = []
            start, cpu = time.perf_counter(), time.process_time()
            execute(client, sweep_tasks, rows.append)
            sweep_s, parent_cpu_s = time.perf_counter() - start, time.process_time() - cpu
    bound = 1.2 * serial_s / workers
    return {"inertia": inertia.__version__, "cells": len(rows), "workers": workers, "duration": duration,
            "serial_s": serial_s, "startup_s": startup_s, "sweep_s": sweep_s, "bound_s": bound,
            "within_bound": sweep_s <= bound, "ratio_to_serial_over_n": sweep_s / (serial_s / workers),
            "serial_wall_s_per_cell": _mean(serial, "wall_s"), "serial_cpu_s_per_cell": _mean(serial, "cpu_s"),
            "serial_run_s_per_cell": _mean(serial, "run_wall_s"),
            "wall_s_per_cell": _mean(rows, "wall_s"), "cpu_s_per_cell": _mean(rows, "cpu_s"),
            "run_s_per_cell": _mean(rows, "run_wall_s"),
            "overhead_s_per_cell": sum(r["wall_s"] - r["run_wall_s"] for r in rows) / len(rows),
            "idle_s_per_cell": (workers * sweep_s - sum(r["wall_s"] for r in rows)) / len(rows),
            "parent_cpu_s": parent_cpu_s,
            "statuses": sorted({r["status"] for r in rows})}


#: the parts of a cell --profile times: (module, attribute, label)
PARTS = [("inertia.sweeps.grid", "build_scene", "scene build + validation"),
         ("inertia.simulation", "Simulation.__init__", "Simulation set-up (stability estimate)"),
         ("inertia.simulation", "Simulation.run", "the run"),
         ("inertia.api", "_write_json", "summary.json"),
         ("numpy", "savez", "frame.npz"),
         ("inertia.sweeps.cell", "max_strain", "max strain"),
         ("inertia.sweeps.cell", "min_distance", "min distances")]


def profiled_cell(task: dict) -> dict:
    """Run ``task`` with each of PARTS timed (CPU seconds of this process); also the cell's total."""
    import importlib
    spent: dict[str, float] = {}

    def timed(f, label):
        @functools.wraps(f)
        def wrapper(*args, **kwargs):
            cpu = time.process_time()
            try:
                return f(*args, **kwargs)
            finally:
                spent[label] = spent.get(label, 0.0) + time.process_time() - cpu
        return wrapper

    with contextlib.ExitStack() as stack:
        for module, attribute, label in PARTS:
            owner = importlib.import_module(module)
            *path, name = attribute.split(".")
            for part in path:
                owner = getattr(owner, part)
            original = getattr(owner, name)
            setattr(owner, name, timed(original, label))
            stack.callback(setattr, owner, name, original)
        cpu = time.process_time()
        row = run_cell(task)
        spent["cell (all of it)"] = time.process_time() - cpu
    spent["the rest"] = spent["cell (all of it)"] - sum(v for k, v in spent.items() if k != "cell (all of it)")
    spent["cell wall s"] = row["wall_s"]
    return spent


def profile(duration: float) -> dict:
    """The CPU seconds of each part of a cell: serially (after a warm-up) and in one worker process."""
    with tempfile.TemporaryDirectory() as tmp:
        run_cell(tasks(os.path.join(tmp, "warm"), 1.0 / 30.0)[0])
        serial = [profiled_cell(t) for t in tasks(os.path.join(tmp, "serial"), duration)[:4]]
        worker = {}
        for warm in (False, True):
            batch = tasks(os.path.join(tmp, f"worker-{warm}"), duration)
            with local_cluster(1, warm=batch[0] if warm else None) as client:
                done = [client.submit(profiled_cell, t, pure=False).result() for t in batch[:4 if warm else 1]]
            worker["first cell, warmed up" if warm else "first cell, fresh worker"] = done[0]
            if warm:
                worker["later cells (median of 3)"] = {k: statistics.median(d[k] for d in done[1:]) for k in done[1]}
    return {"inertia": inertia.__version__, "duration": duration, "unit": "CPU s (wall for 'cell wall s')",
            "serial (median of 4)": {k: statistics.median(s[k] for s in serial) for k in serial[0]},
            **{f"worker, {k}": v for k, v in worker.items()}}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--duration", type=float, default=3.0, help="simulated seconds per cell")
    p.add_argument("--profile", action="store_true", help="the CPU seconds of each part of a cell instead")
    args = p.parse_args()
    result = profile(args.duration) if args.profile else timing(args.workers, args.duration)
    print(json.dumps(_rounded(result), indent=2))


def _rounded(value):
    """``value`` with its floats to 4 decimals (nested dicts)."""
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    return round(value, 4) if isinstance(value, float) else value


if __name__ == "__main__":
    main()
