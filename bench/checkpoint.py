"""What a checkpoint at every frame costs a run whose solver keeps PARDISO's analysed matrix: the hang cloth
(bench/hang.py's scene), backward Euler at h = 1/60 through PARDISO, one frame a step.

Run it with the Python that has inertia and pypardiso installed (pip install -e '.[pardiso]'):

    python bench/checkpoint.py --n 32 [--seconds 1]

Prints one JSON object: per checkpoint the median time of its write and flush ("write_ms"), the median bytes
it passes to write(2) ("written_bytes", from /proc/self/io, Linux only), the bytes the two slots and what they
share hold in the finished file ("stored_bytes"), and the file's size with a checkpoint every frame and without
("file_bytes", "file_bytes_without")."""
from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from inertia.benchmarks import hang_scene
from inertia.simulation import Simulation
from inertia.trajectory import H5Recorder


def _wchar() -> int:
    for line in Path("/proc/self/io").read_text().splitlines():
        if line.startswith("wchar:"):
            return int(line.split()[1])
    return 0  # pragma: no cover - not Linux


def _stored(group) -> int:
    import h5py
    total = 0

    def visit(_, obj):
        nonlocal total
        if isinstance(obj, h5py.Dataset):
            total += obj.id.get_storage_size()
    group.visititems(visit)
    return total


def measure(n: int, seconds: float) -> dict:
    """The figures of the module docstring for the ``n`` x ``n`` hang cloth run for ``seconds``."""
    import h5py
    scene = hang_scene(n)
    out = {"n": n, "frames": 0}
    with tempfile.TemporaryDirectory() as tmp:
        sizes = {}
        for every in (1, 0):
            path = Path(tmp) / f"every{every}" / "trajectory.h5"
            path.parent.mkdir()
            sim = Simulation(scene.system, "backward_euler", 1 / 60, seconds, 60,
                             solve={"linear_solver": "pardiso"})
            rec = H5Recorder(path, scene.system, scene.data, {}, checkpoint_every=every)
            times, written = [], []
            real = rec.checkpoint

            def timed(cp, real=real):
                w0, t0 = _wchar(), time.perf_counter()
                real(cp)
                times.append(time.perf_counter() - t0)
                written.append(_wchar() - w0)
            rec.checkpoint = timed
            sim.run(rec, progress=False)
            rec.finish()
            sizes[every] = path.stat().st_size
            if every:
                with h5py.File(path, "r") as f:
                    out["stored_bytes"] = _stored(f["checkpoint"])
                out.update(frames=len(times), write_ms=round(1e3 * statistics.median(times), 3),
                           written_bytes=int(statistics.median(written)))
    out.update(file_bytes=sizes[1], file_bytes_without=sizes[0])
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, nargs="+", default=[32])
    p.add_argument("--seconds", type=float, default=1.0)
    args = p.parse_args()
    for n in args.n:
        print(json.dumps(measure(n, args.seconds)))


if __name__ == "__main__":
    main()
