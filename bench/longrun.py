"""Long runs hold: memory and the cost per frame stay flat over a run of many steps and one of many frames.

    python bench/longrun.py [--steps 1000000] [--frames 100000]

Runs the built-in rope (30 particles, staggered symplectic Euler) through the simulation loop into an HDF5
recorder with a checkpoint at every frame: once for --steps steps at 30 frames per second, once for --frames
frames. Prints one JSON line per run: the peak resident memory after 10 %, 50 % and 100 % of the frames
(ru_maxrss, MB), the wall time per frame over the first and the last tenth of the frames, and the file size.
Run it with the Python that has inertia installed."""
from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time
from pathlib import Path

import inertia
from inertia.simulation import Simulation
from inertia.trajectory import H5Recorder


class _Watched(H5Recorder):
    """An H5Recorder that notes the peak memory and the time at given frames."""

    def __init__(self, *args, marks=(), **kwargs):
        super().__init__(*args, **kwargs)
        self.marks, self.seen = set(marks), {}

    def append(self, state, kinetic, potential):
        super().append(state, kinetic, potential)
        if self.frames in self.marks:
            self.seen[self.frames] = (time.perf_counter(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)


def measure(label: str, duration: float, fps: float, dt: float = 2e-4) -> dict:
    scene = inertia.load_scene("rope")
    frames = int(duration * fps) + 1
    tenth = max(frames // 10, 1)
    marks = (1, tenth, frames // 2, frames - tenth, frames)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "trajectory.h5"
        sim = Simulation(scene.system, "staggered_symplectic_euler", dt, duration, fps)
        rec = _Watched(path, scene.system, scene.data, {}, marks=marks)
        result = sim.run(rec, progress=False)
        rec.finish()
        size = path.stat().st_size
    s = rec.seen
    per_frame = lambda a, b: (s[b][0] - s[a][0]) / (b - a) * 1e3  # noqa: E731
    return {"run": label, "steps": result.steps, "frames": frames,
            "peak_rss_mb": {"10%": round(s[tenth][1], 1), "50%": round(s[frames // 2][1], 1),
                            "100%": round(s[frames][1], 1)},
            "ms_per_frame_first_tenth": round(per_frame(1, tenth), 3),
            "ms_per_frame_last_tenth": round(per_frame(frames - tenth, frames), 3), "file_mb": round(size / 1e6, 1)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--frames", type=int, default=100_000)
    args = p.parse_args(argv)
    print(json.dumps(measure("steps", args.steps * 2e-4, 30.0)), flush=True)
    print(json.dumps(measure("frames", args.frames / 1000.0, 1000.0)), flush=True)


if __name__ == "__main__":
    main()
