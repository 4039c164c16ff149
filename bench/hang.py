"""hang-1s of docs/reference/benchmark-scenes.md: the drape cloth pinned at grid (0, 0) and (n-1, 0), no obstacles,
1 simulated second from rest. Pass: no NaN and max spring strain at the end <= 0.07.

Run it with the Python that has inertia installed (pip install -e . in the repository root):

    python bench/hang.py --n 64 --integrator backward_euler [--dt 0.0166667] [--solve linear_solver=\"cholesky\"]
    python bench/hang.py --n 64 128 --integrator backward_euler --dt 0.0333333333333333 \\
                         --solve newton_fixed_iterations=1          # one Newton iteration per step
    python bench/hang.py --n 64          # each implicit and mixed method at its best step, one row each
    python bench/hang.py --n 16 --integrator symplectic_euler     # explicit, at 0.9 of its stable step
    python bench/hang.py --n 32 --integrator backward_euler --dt 0.0333333333333333 \\
                         --solve newton_fixed_iterations=1 --versus symplectic_euler   # speedup, one process

Prints one JSON object per run: wall_s (the whole second, compilation excluded: a 1-step warm-up run on the
same scene first), pass, max_strain, steps and the solver counts."""
from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

import inertia
from drape import solve_setting  # bench/drape.py: the script's folder is on sys.path
from inertia.benchmarks import hang_scene
from inertia.stability import eigen_rates, step_limits
from inertia.trajectory import MemoryRecorder

#: (integrator, step, solver settings): each method's largest step tried that passes; None: 0.9 of the
#: method's stability limit on the scene (the mixed methods are explicit in position)
BEST = [("backward_euler", 1 / 60, {}), ("backward_euler", 1 / 30, {"newton_fixed_iterations": 1}),
        ("backward_euler", 1 / 30, {"nonlinear_solver": "local_global"}),
        ("implicit_compromise", 1 / 240, {}), ("trapezoidal", 1 / 240, {}),
        ("central_differencing", None, {}), ("staggered_implicit_explicit", None, {})]


def hang(n, integrator, dt, solve=None):
    system = hang_scene(n).system
    springs = next(f for f in system.forces if isinstance(f, inertia.Springs))
    omega, rate = eigen_rates(system)
    integ = inertia.make_integrator(integrator)
    if dt is None:  # 0.9 of the estimated stability limit (position and damping); 1/60 if there is none
        dt = 0.9 * step_limits(system, integ, (omega, rate))["dt_stable"]
        dt = dt if math.isfinite(dt) else 1 / 60
    try:  # compile and warm up on one step
        inertia.Simulation(system, integ, dt, dt, 1.0 / dt, solve=solve).run(MemoryRecorder(system, {}, {}),
                                                                            progress=False)
    except inertia.InertiaError:
        pass
    integ = inertia.make_integrator(integrator)
    sim = inertia.Simulation(system, integ, dt, 1.0, 1.0, solve=solve)
    rec = MemoryRecorder(system, {}, {})
    t0 = time.perf_counter()
    error = None
    try:
        result = sim.run(rec, progress=False)
        state = result.state
    except inertia.InertiaError as exc:
        error, result = str(exc)[:300], getattr(exc, "result", None)
        state = None
    wall = time.perf_counter() - t0
    ok = state is not None and bool(np.all(np.isfinite(state.x)))
    strain = float(np.max(np.abs(springs.strain(state.x)))) if ok else math.inf
    return {"scene": "hang-1s", "n": n, "particles": system.n, "springs": springs.count, "integrator": integ.name,
            "dt": dt, "steps": None if result is None else result.steps, "wall_s": round(wall, 3),
            "pass": bool(ok and strain <= 0.07), "max_strain": strain,
            **({} if result is None else result.statistics()), "solve": solve or {},
            "omega_max": omega, "damping_rate_max": rate, "error": error}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, nargs="+", default=[32])
    p.add_argument("--integrator")
    p.add_argument("--dt", type=float)
    p.add_argument("--solve", type=solve_setting, action="append", default=[], metavar="KEY=VALUE",
                   help="an implicit-solver setting of a scene's [run] table, e.g. newton_fixed_iterations=1")
    p.add_argument("--versus", metavar="NAME",
                   help="also run NAME at its default step first (e.g. symplectic_euler) and add to every row "
                        "speedup = its wall_s / the row's wall_s, from the same process")
    args = p.parse_args(argv)
    for n in args.n:
        runs = [(args.integrator, args.dt, dict(args.solve))] if args.integrator else BEST
        versus = None
        if args.versus:
            versus = hang(n, args.versus, None)
            print(json.dumps(versus), flush=True)
        for name, dt, solve in runs:
            row = hang(n, name, dt, solve)
            if versus is not None:
                row.update(speedup=round(versus["wall_s"] / row["wall_s"], 2), versus=args.versus)
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
