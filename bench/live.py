"""inertia live without a browser: how fast each scene steps and how closely it follows the wall clock.

    python bench/live.py [--scenes cloth drape nbody drape-best] [--seconds 10] [--port 8123]

drape-best is the drape with drape-1s's best method (bench/drape.py's BEST: backward Euler by local/global
iterations at dt = 1/240), as the page's integrator menu, dt field and a scene key set it. Prints one JSON
object per scene: capacity (simulated seconds per wall second when the session steps frame
after frame as fast as it can, compilation excluded), then served for --seconds through the Viser app with
no page open: fps (frames the loop sent per wall second; its target is 30), sim_to_wall (simulated seconds
per wall second; 1 is real time) and behind_s (the simulated time given up where it could not keep up)."""
from __future__ import annotations

import argparse
import json
import time
import warnings

from drape import BEST  # bench/drape.py, beside this file

from inertia.liveapp import LiveSession
from inertia.liveapp.app import LiveApp


def session(name: str) -> LiveSession:
    """The session of a scene of --scenes (drape-best: the drape set to BEST)."""
    if name != "drape-best":
        return LiveSession(name)
    integrator, dt, solve = BEST
    s = LiveSession("drape")
    for key, value in solve.items():
        s.set(f"run.{key}", value)
    s.set_integrator(integrator)
    s.set_dt(dt)
    return s


def capacity(scene: str, frames: int) -> float:
    """Simulated seconds per wall second, stepping ``frames`` frames back to back (after one to compile)."""
    s = session(scene)
    s.step()
    start, t0 = time.perf_counter(), s.state.t
    for _ in range(frames):
        s.step()
    return (s.state.t - t0) / (time.perf_counter() - start)


def served(scene: str, seconds: float, port: int) -> dict:
    """fps, sim_to_wall and behind_s of the app serving ``scene`` for ``seconds`` with no page open."""
    live = session(scene)
    live.step()  # compile before the clock starts
    live.reset()
    app = LiveApp(live, port=port)
    try:
        live.play()
        time.sleep(1.0)
        w0, t0, f0 = time.perf_counter(), live.state.t, app.frames_sent
        time.sleep(seconds)
        w1, t1, f1 = time.perf_counter(), live.state.t, app.frames_sent
        return {"fps": (f1 - f0) / (w1 - w0), "sim_to_wall": (t1 - t0) / (w1 - w0),
                "behind_s": live.behind_s + live.lag_s}
    finally:
        app.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", default=["cloth", "drape", "nbody", "drape-best"])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--frames", type=int, default=30, help="frames stepped for the capacity figure")
    parser.add_argument("--port", type=int, default=8123)
    args = parser.parse_args()
    for scene in args.scenes:
        row = {"scene": scene, "capacity_sim_to_wall": capacity(scene, args.frames),
               **served(scene, args.seconds, args.port)}
        warnings.simplefilter("ignore")  # the drape's contact warnings
        print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()}), flush=True)


if __name__ == "__main__":
    main()
