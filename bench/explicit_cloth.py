"""Explicit cloth throughput against a hand-written Numba kernel of the same scene, in one process.

    python bench/explicit_cloth.py --n 128 --steps 200 [--repeat 7] [--no-obstacles] [--threads T] [--clock cpu]

The scene is the drape cloth of docs/reference/benchmark-scenes.md with symplectic Euler at dt = 0.25 x 2 /
omega_max. inertia is timed through its own step, as a run takes it: the stepper's step, the collision stage
(the sphere and the ground, unless --no-obstacles) and the run's divergence check. The hand-written kernel is
what a competent person writes for this one scene: per particle, one parallel gather over its springs (each
spring's force computed at both ends, no scratch arrays), with the same spring law and along-spring damping,
drag, gravity and pins, and the symplectic Euler update, into a second pair of arrays swapped each step; no
collision handling (throughput runs end before the cloth reaches the sphere). Repeats alternate between the
two, compilation excluded. Prints one JSON object: the medians of the repeats in ns per spring per step, their
ratio (inertia / hand-written; the target is at most 1.0) and the largest difference between the two final
positions. ``--clock cpu`` times by the process's CPU time instead of the wall clock: on a shared machine, with
one thread, it is far less sensitive to the other load (with more threads it also counts the workers' waiting)."""
from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import numba
import numpy as np
from numba import njit, prange

import inertia
from inertia.benchmarks import drape_scene
from inertia.contact import ContactStage
from inertia.stability import stiffness_rates


@njit(parallel=True, fastmath=True, cache=True)
def hand_step(x, v, x1, v1, start, nbr, K, L, D, drag, g, inv_mass, mass, h):
    """One symplectic Euler step of the cloth: for each particle, the forces of its springs (start: CSR
    offsets into nbr, K, L, D), drag -drag m v and gravity m g; v1 = v + h F / m, x1 = x + h v1."""
    n = x.shape[0]
    for i in prange(n):
        f0 = mass[i] * g[0] - drag * mass[i] * v[i, 0]
        f1 = mass[i] * g[1] - drag * mass[i] * v[i, 1]
        f2 = mass[i] * g[2] - drag * mass[i] * v[i, 2]
        for p in range(start[i], start[i + 1]):
            j = nbr[p]
            d0 = x[i, 0] - x[j, 0]
            d1 = x[i, 1] - x[j, 1]
            d2 = x[i, 2] - x[j, 2]
            l = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            u0 = d0 / l
            u1 = d1 / l
            u2 = d2 / l
            rate = (v[i, 0] - v[j, 0]) * u0 + (v[i, 1] - v[j, 1]) * u1 + (v[i, 2] - v[j, 2]) * u2
            c = -(K[p] * (l - L[p]) + D[p] * rate) / L[p]
            f0 += c * u0
            f1 += c * u1
            f2 += c * u2
        w = h * inv_mass[i]
        a0 = v[i, 0] + w * f0
        a1 = v[i, 1] + w * f1
        a2 = v[i, 2] + w * f2
        v1[i, 0] = a0
        v1[i, 1] = a1
        v1[i, 2] = a2
        x1[i, 0] = x[i, 0] + h * a0
        x1[i, 1] = x[i, 1] + h * a1
        x1[i, 2] = x[i, 2] + h * a2


@njit(fastmath=True, cache=True)
def rest_lengths(x, start, nbr):
    """Each CSR entry's rest length, the kernel's own arithmetic: l - L is then exactly 0 at rest (the
    benchmark's step is beyond symplectic Euler's along-damping limit, so rounding noise would grow step by
    step, docs/reference/benchmark-scenes.md)."""
    L = np.empty(nbr.shape[0])
    for i in range(x.shape[0]):
        for p in range(start[i], start[i + 1]):
            j = nbr[p]
            d0 = x[i, 0] - x[j, 0]
            d1 = x[i, 1] - x[j, 1]
            d2 = x[i, 2] - x[j, 2]
            L[p] = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    return L


def hand_scene(system):
    """The hand-written kernel's arrays, read off the scene's springs, drag and gravity: per particle its
    springs as a CSR list (both ends), drag rate d (F = -d m v) and g."""
    springs = [f for f in system.forces if isinstance(f, inertia.Springs)]
    drag = [f for f in system.forces if isinstance(f, inertia.Drag)]
    gravity = [f for f in system.forces if isinstance(f, inertia.Gravity)]
    assert len(drag) == 1 and drag[0].mass_proportional and len(gravity) == 1 and len(springs) >= 1
    pairs = np.concatenate([s.pairs for s in springs])
    K = np.concatenate([s.K for s in springs])
    D = np.concatenate([s.D for s in springs])
    owner = np.concatenate([pairs[:, 0], pairs[:, 1]])
    order = np.argsort(owner, kind="stable")
    nbr = np.concatenate([pairs[:, 1], pairs[:, 0]])[order].astype(np.int32)
    start = np.zeros(system.n + 1, dtype=np.int64)
    np.cumsum(np.bincount(owner, minlength=system.n), out=start[1:])
    assert all(s.damping_model == "along" and np.all(s.L > 0) for s in springs)
    K, D = (np.ascontiguousarray(np.concatenate([a, a])[order]) for a in (K, D))  # per CSR entry
    return (start, nbr, K, rest_lengths(system.x0, start, nbr), D, float(drag[0].D),
            np.asarray(gravity[0].g, dtype=float), np.ascontiguousarray(system.inv_mass),
            np.ascontiguousarray(system.mass))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=128)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--no-obstacles", action="store_true", help="inertia without the sphere and the ground")
    p.add_argument("--threads", type=int, default=None, help="Numba threads for both (default: Numba's)")
    p.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                   help="wall clock (default) or the process's CPU time (use with --threads 1 on a shared machine)")
    args = p.parse_args(argv)
    if args.threads is not None:
        numba.set_num_threads(args.threads)
    system = drape_scene(args.n, obstacles=not args.no_obstacles).system
    springs = sum(f.count for f in system.forces if isinstance(f, inertia.Springs))
    omega, _ = stiffness_rates(system)
    dt = 0.25 * 2.0 / omega

    stage = ContactStage(system)
    stepper = inertia.make_integrator("symplectic_euler").bind(system)

    def run_inertia(state, steps):
        for _ in range(steps):
            new = stepper.step(state, dt)
            state = stage.apply(stepper, state, new, dt)[0] if stage else new
            if not math.isfinite(float(np.sum(state.v))):  # the run's divergence check
                break
        return state

    arrays = hand_scene(system)

    def run_hand(x, v, steps):
        x1, v1 = np.empty_like(x), np.empty_like(v)
        for _ in range(steps):
            hand_step(x, v, x1, v1, *arrays, dt)
            x, x1, v, v1 = x1, x, v1, v
        return x, v

    t0 = time.perf_counter()
    state = run_inertia(stepper.start(system.initial_state()), 1)
    compile_inertia = time.perf_counter() - t0
    t0 = time.perf_counter()
    hx, hv = run_hand(system.x0.copy(), system.v0.copy(), 1)
    compile_hand = time.perf_counter() - t0
    clock = time.perf_counter if args.clock == "wall" else time.process_time
    walls = {"inertia": [], "hand": []}
    for _ in range(args.repeat):
        t0 = clock()
        state = run_inertia(state, args.steps)
        walls["inertia"].append(clock() - t0)
        t0 = clock()
        hx, hv = run_hand(hx, hv, args.steps)
        walls["hand"].append(clock() - t0)
    per = {k: statistics.median(w) / (args.steps * springs) * 1e9 for k, w in walls.items()}
    print(json.dumps({
        "scene": "drape", "n": args.n, "particles": system.n, "springs": springs, "steps": args.steps,
        "repeat": args.repeat, "dt": dt, "obstacles": bool(stage), "threads": numba.get_num_threads(),
        "clock": args.clock,
        "inertia_ns_per_spring_step": round(per["inertia"], 2), "hand_ns_per_spring_step": round(per["hand"], 2),
        "ratio": round(per["inertia"] / per["hand"], 3),
        "inertia_walls": [round(w, 4) for w in walls["inertia"]], "hand_walls": [round(w, 4) for w in walls["hand"]],
        "max_abs_dx": float(np.max(np.abs(state.x - hx))),
        "compile_s": {"inertia": round(compile_inertia, 3), "hand": round(compile_hand, 3)},
        "ok": bool(np.all(np.isfinite(state.x)) and np.all(np.isfinite(hx)))}), flush=True)


if __name__ == "__main__":
    main()
