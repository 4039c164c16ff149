"""issue 15's sweep benchmark: eight cells of the default cloth (grid[0].damping over eight values), run one
after another in this process (serial), then on an embedded Dask LocalCluster of N worker processes.

    python bench/sweep.py [--workers 2] [--duration 3.0]

Prints one JSON object: serial_s (the eight cells, compiled first by a one-cell warm-up), startup_s (the
LocalCluster and its Client), sweep_s (the sweep on it, start-up excluded), bound_s = 1.2 serial_s / N (the
target), per-cell run_s (the simulation alone) and overhead_s (each cell's wall time less its run: scene
loading, metrics and output)."""
from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import inertia
from inertia.sweeps.cell import run_cell
from inertia.sweeps.engine import execute, local_cluster
from inertia.sweeps.grid import cells, read_scene

DAMPINGS = [0.01, 0.015, 0.02, 0.025, 0.03, 0.035, 0.04, 0.045]


def tasks(out: str, duration: float) -> list[dict]:
    data, name, base = read_scene("cloth")
    data["run"]["duration"] = duration
    return [{"id": c.id, "index": c.index, "values": c.values, "data": c.data, "name": name, "base_dir": str(base),
             "out": out, "keep": False, "frame_time": None}
            for c in cells(data, name, base, {"grid[0].damping": DAMPINGS})]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--duration", type=float, default=3.0, help="simulated seconds per cell")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        serial_dir, sweep_dir = os.path.join(tmp, "serial"), os.path.join(tmp, "sweep")
        warm = tasks(os.path.join(tmp, "warm"), 1.0 / 30.0)[0]
        run_cell(warm)  # compiles the kernels (and fills Numba's disk cache the workers share)
        start = time.perf_counter()
        serial = [run_cell(t) for t in tasks(serial_dir, args.duration)]
        serial_s = time.perf_counter() - start
        start = time.perf_counter()
        with local_cluster(args.workers) as client:
            startup_s = time.perf_counter() - start
            rows = []
            start = time.perf_counter()
            execute(client, tasks(sweep_dir, args.duration), rows.append)
            sweep_s = time.perf_counter() - start
    run_s = sum(r["run_wall_s"] for r in rows) / len(rows)
    print(json.dumps({"inertia": inertia.__version__, "cells": len(rows), "workers": args.workers,
                      "duration": args.duration, "serial_s": serial_s, "startup_s": startup_s, "sweep_s": sweep_s,
                      "bound_s": 1.2 * serial_s / args.workers, "within_bound": sweep_s <= 1.2 * serial_s / args.workers,
                      "serial_run_s_per_cell": sum(r["run_wall_s"] for r in serial) / len(serial),
                      "run_s_per_cell": run_s,
                      "overhead_s_per_cell": sum(r["wall_s"] - r["run_wall_s"] for r in rows) / len(rows),
                      "statuses": sorted({r["status"] for r in rows})}, indent=2))


if __name__ == "__main__":
    main()
