"""Explicit throughput on the drape cloth of reference/benchmark-scenes.md (obstacles come with the contact
issue; this is the throughput configuration, which stops before contact).

    python bench/drape.py --n 128 --steps 200 [--integrator symplectic_euler] [--repeat 3]

Prints one JSON object per measurement; wall_s is the median over --repeat runs of --steps steps, timed
through the library's own integrator step (forces, integration, divergence check), compilation excluded
(reported as compile_s: the first step, which loads or builds the compiled kernels)."""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

import inertia  # noqa: E402
from inertia.stability import stiffness_rates  # noqa: E402


def drape_system(n: int, pinned=()) -> inertia.System:
    """n x n cloth, 1 m x 1 m at y = 1, mass 0.5 kg, K 2000/2000/200 per unit strain, along-spring damping
    0.5 N s, air drag F = -0.1 m v, gravity."""
    s = inertia.System(3)
    inertia.add_grid(s, "cloth", origin=[0.0, 1.0, 0.0], size=[1.0, 1.0], resolution=[n, n], plane="xz",
                     mass=0.5, stiffness={"structural": 2000.0, "shear": 2000.0, "bending": 200.0},
                     damping=0.5, pinned=pinned)
    s.add_force(inertia.Gravity())
    s.add_force(inertia.Drag(0.1, mass_proportional=True))
    return s.finalize()


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, nargs="+", default=[128])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--integrator", default="symplectic_euler")
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args(argv)
    for n in args.n:
        system = drape_system(n)
        springs = sum(f.count for f in system.forces if isinstance(f, inertia.Springs))
        omega, _ = stiffness_rates(system)
        dt = 0.25 * 2.0 / omega
        integ = inertia.make_integrator(args.integrator)
        state = integ.start(system, system.initial_state())
        t0 = time.perf_counter()
        state = integ.step(system, state, dt)
        compile_s = time.perf_counter() - t0
        walls = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            for _ in range(args.steps):
                state = integ.step(system, state, dt)
                if not math.isfinite(float(np.sum(state.v))):  # the simulation loop's divergence check
                    break
            walls.append(time.perf_counter() - t0)
        wall = statistics.median(walls)
        ok = bool(np.all(np.isfinite(state.x)))
        print(json.dumps({"tool": "inertia", "scene": "drape", "n": n, "particles": system.n, "springs": springs,
                          "steps": args.steps, "dt": dt, "integrator": integ.name, "wall_s": round(wall, 4),
                          "walls": [round(w, 4) for w in walls],
                          "ns_per_spring_step": round(wall / (args.steps * springs) * 1e9, 2),
                          "compile_s": round(compile_s, 3), "ok": ok}), flush=True)


if __name__ == "__main__":
    main()
