"""The first thing a user sees: how long ``import inertia``, ``inertia --help`` and the default ``inertia run``
(the built-in cloth, preview and movie included) take, and how fast the movie is drawn and encoded.

Run it with the Python that has inertia installed (pip install -e . in the repository root):

    python bench/firstrun.py                      # this tree as installed
    python bench/firstrun.py --src /other/src     # another source tree (PYTHONPATH), e.g. a baseline
    python bench/firstrun.py --repeat 5
    python bench/firstrun.py --same-frames /base/src   # and: the movie's frames of every built-in scene
                                                       # against another tree's, pixel for pixel

Every figure is the median of ``--repeat`` fresh processes, after one warm-up run (Numba's cache filled, the
files in the page cache). Prints one JSON object: import_s (inside the process, around ``import inertia``),
help_s and run_s (wall time of the whole command), run_cpu_s (its processor time, user + system, with the
processes it waits for: the drawing worker and ffmpeg), movie_fps (frames drawn and encoded per second by
``inertia render`` of the run's trajectory, the process's start-up excluded), draw_ms (one frame drawn, no
encoding) and what was measured; with --same-frames, frames_max_pixel_difference (0: identical)."""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

IMPORT = "import time; t = time.perf_counter(); import inertia; print(time.perf_counter() - t)"
RENDER = """
import sys, time
from inertia.output.movie import render
from inertia.trajectory import Trajectory
traj = Trajectory.read(sys.argv[1])
t = time.perf_counter()
n = render(traj, sys.argv[2], progress=False)
print(n, n / (time.perf_counter() - t))
"""
DRAW = """
import sys, time
from inertia.output.movie import FrameDrawer
from inertia.trajectory import Trajectory
traj = Trajectory.read(sys.argv[1])
drawer = FrameDrawer(traj, (960, 720))
drawer.draw(0)
t = time.perf_counter()
for k in range(traj.frames):
    drawer.draw(k)
print((time.perf_counter() - t) / traj.frames)
"""
FRAMES = """
import sys, numpy as np, inertia
from inertia.output.movie import FrameDrawer
from inertia.scene import builtin_scenes
out = {}
for name in sorted(builtin_scenes()):
    traj = inertia.run(name, duration=0.4)
    drawer = FrameDrawer(traj, (960, 720))
    for k in sorted({0, traj.frames // 2, traj.frames - 1}):
        out[f"{name}_{k}"] = drawer.draw(k)
np.savez(sys.argv[1], **out)
"""


def _env(src: str | None) -> dict:
    env = dict(os.environ)
    if src:
        env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _wall(cmd: list[str], env: dict) -> float:
    return _timed(cmd, env)[0]


def _timed(cmd: list[str], env: dict) -> tuple[float, float]:
    """(wall s, CPU s): the command's wall time, and the user + system time of it and every process it waited
    for (the drawing worker, ffmpeg)."""
    t = time.perf_counter()
    if not hasattr(os, "wait4"):  # not POSIX: no processor time
        subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return time.perf_counter() - t, float("nan")
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise subprocess.CalledProcessError(proc.returncode, cmd)
    return wall, usage.ru_utime + usage.ru_stime


def _printed(cmd: list[str], env: dict) -> float:
    return float(subprocess.run(cmd, check=True, env=env, capture_output=True, text=True).stdout.split()[-1])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--src", help="a source tree to measure instead of the installed one (put first on PYTHONPATH)")
    p.add_argument("--repeat", type=int, default=3, help="fresh processes per figure (default 3)")
    p.add_argument("--same-frames", metavar="SRC", help="compare the movie's frames with this source tree's")
    args = p.parse_args(argv)
    env, py = _env(args.src), sys.executable
    extra = {}
    with tempfile.TemporaryDirectory() as tmp:
        if args.same_frames:
            import numpy as np
            ours, theirs = Path(tmp) / "ours.npz", Path(tmp) / "theirs.npz"
            subprocess.run([py, "-c", FRAMES, str(ours)], check=True, env=env, capture_output=True)
            subprocess.run([py, "-c", FRAMES, str(theirs)], check=True, env=_env(args.same_frames),
                           capture_output=True)
            a, b = np.load(ours), np.load(theirs)
            extra["frames_compared"] = len(a.files)
            extra["frames_max_pixel_difference"] = max(int(np.abs(a[f].astype(int) - b[f]).max()) for f in a.files)
        out = Path(tmp) / "cloth"
        run = [py, "-m", "inertia", "run", "-o", str(out), "-q"]
        _wall(run, env)  # warm-up: Numba's cache, the page cache
        timed = [_timed(run, env) for _ in range(args.repeat)]
        runs = [wall for wall, _ in timed]
        imports = [_printed([py, "-c", IMPORT], env) for _ in range(args.repeat)]
        helps = [_wall([py, "-m", "inertia", "--help"], env) for _ in range(args.repeat)]
        render = [py, "-c", RENDER, str(out / "trajectory.h5"), str(Path(tmp) / "movie.mp4")]
        movies = [subprocess.run(render, check=True, env=env, capture_output=True, text=True).stdout.split()
                  for _ in range(args.repeat)]
        draws = [_printed([py, "-c", DRAW, str(out / "trajectory.h5")], env) for _ in range(args.repeat)]
    print(json.dumps({
        "src": args.src or "installed", "repeat": args.repeat, "cpus": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "import_s": round(statistics.median(imports), 3), "help_s": round(statistics.median(helps), 3),
        "run_s": round(statistics.median(runs), 3), "run_s_all": [round(z, 3) for z in runs],
        "run_cpu_s": round(statistics.median(cpu for _, cpu in timed), 3),
        "movie_fps": round(statistics.median(float(m[1]) for m in movies), 1), "movie_frames": int(movies[0][0]),
        "draw_ms": round(1e3 * statistics.median(draws), 1), **extra,
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
