"""Explicit cloth throughput against a hand-written Numba kernel of the same scene, in one process.

    python bench/explicit_cloth.py --n 128 --steps 200 [--repeat 7] [--no-obstacles] [--threads T] [--clock cpu]

The scene is the drape cloth of docs/reference/benchmark-scenes.md with symplectic Euler at dt = 0.25 x 2 /
omega_max. inertia is timed through its own step, as a run takes it: the stepper's step, the collision stage
(the sphere and the ground, unless --no-obstacles) and the run's divergence check. The hand-written kernel is
what a competent person writes for this one scene: per particle, one parallel gather over its springs (each
spring's force computed at both ends, no scratch arrays), with the same spring law and along-spring damping,
drag, gravity and pins, and the symplectic Euler update, into a second pair of arrays swapped each step; and,
in the same loop, the scene's obstacles as the scene asks (restitution, Coulomb friction, particles projected
out of interference): a particle that ends the step inside the sphere or below the ground is moved onto its
surface along the normal and an approaching one gets the seed's response (``hand_step_contact``). The same
kernel without collision handling (``hand_step``) is timed too, as a second anchor: throughput runs end before
the cloth reaches the sphere, so the two differ only by the cost of the tests. Repeats alternate between the
three, compilation excluded. Prints one JSON object: the medians of the repeats in ns per spring per step,
``ratio`` (inertia / the hand-written kernel with its collision handling: the target is at most 1.0),
``ratio_no_collisions`` (inertia / the kernel without), and the largest differences between the final
positions (``max_abs_dx``, ``max_abs_dx_no_collisions``). With --no-obstacles the scene has no obstacles and
its hand-written kernel is the collision-free one: both columns are the same. ``--clock cpu`` times by the
process's CPU time instead of the wall clock: on a shared machine, with one thread, it is far less sensitive
to the other load (with more threads it also counts the workers' waiting)."""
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
from inertia.colliders import Plane, Sphere
from inertia.contact import ContactStage
from inertia.simulation import DivergenceMonitor
from inertia.stability import stiffness_rates


@njit(fastmath=True, cache=True, inline="always")
def _hand_particle(i, x, v, start, nbr, K, L, D, drag, g, inv_mass, mass, h):
    """Particle i's symplectic Euler step: the forces of its springs (start: CSR offsets into nbr, K, L, D),
    drag -drag m v and gravity m g; returns v1 = v + h F / m and x1 = x + h v1, component by component."""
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
    return a0, a1, a2, x[i, 0] + h * a0, x[i, 1] + h * a1, x[i, 2] + h * a2


@njit(fastmath=True, cache=True, inline="always")
def _keep(vn, vt, eps, mu):
    """The seed's tangential factor at an impact: max(0, 1 - mu (1 + eps) |v_N| / |v_T|) (0 when v_T = 0)."""
    return max(0.0, 1.0 - mu * (1.0 + eps) * abs(vn) / vt) if vt > 0.0 else 0.0


@njit(fastmath=True, cache=True, inline="always")
def _store(i, x1, v1, a0, a1, a2, b0, b1, b2):
    """Particle i's new velocity (a0, a1, a2) and position (b0, b1, b2)."""
    v1[i, 0] = a0
    v1[i, 1] = a1
    v1[i, 2] = a2
    x1[i, 0] = b0
    x1[i, 1] = b1
    x1[i, 2] = b2


@njit(parallel=True, fastmath=True, cache=True)
def hand_step(x, v, x1, v1, start, nbr, K, L, D, drag, g, inv_mass, mass, h):
    """One symplectic Euler step of the cloth, no collision handling: per particle ``_hand_particle``."""
    for i in prange(x.shape[0]):
        a0, a1, a2, b0, b1, b2 = _hand_particle(i, x, v, start, nbr, K, L, D, drag, g, inv_mass, mass, h)
        _store(i, x1, v1, a0, a1, a2, b0, b1, b2)


@njit(parallel=True, fastmath=True, cache=True)
def hand_step_contact(x, v, x1, v1, start, nbr, K, L, D, drag, g, inv_mass, mass, h, obstacles):
    """hand_step with the scene's obstacles in the same loop: after its update, a free particle that ends
    inside the sphere (obstacles[0:3] its centre, [3] its radius) is projected onto its surface, and one below
    the ground y = obstacles[4] onto it; an approaching one then gets the seed's response, v_N' = -eps v_N
    and v_T' = max(0, 1 - mu (1 + eps) |v_N| / |v_T|) v_T, with eps, mu = obstacles[5:7] (the sphere's) and
    obstacles[7:9] (the ground's)."""
    c0, c1, c2, R, ground = obstacles[0], obstacles[1], obstacles[2], obstacles[3], obstacles[4]
    eps_s, mu_s, eps_g, mu_g = obstacles[5], obstacles[6], obstacles[7], obstacles[8]
    for i in prange(x.shape[0]):
        a0, a1, a2, b0, b1, b2 = _hand_particle(i, x, v, start, nbr, K, L, D, drag, g, inv_mass, mass, h)
        if inv_mass[i] > 0.0:
            e0 = b0 - c0
            e1 = b1 - c1
            e2 = b2 - c2
            r2 = e0 * e0 + e1 * e1 + e2 * e2
            if r2 < R * R:  # inside the sphere: onto its surface along the radius
                r = math.sqrt(r2)
                if r > 0.0:
                    n0, n1, n2 = e0 / r, e1 / r, e2 / r
                else:
                    n0, n1, n2 = 0.0, 1.0, 0.0
                b0, b1, b2 = c0 + R * n0, c1 + R * n1, c2 + R * n2
                vn = a0 * n0 + a1 * n1 + a2 * n2
                if vn < 0.0:
                    t0, t1, t2 = a0 - vn * n0, a1 - vn * n1, a2 - vn * n2
                    k = _keep(vn, math.sqrt(t0 * t0 + t1 * t1 + t2 * t2), eps_s, mu_s)
                    a0, a1, a2 = k * t0 - eps_s * vn * n0, k * t1 - eps_s * vn * n1, k * t2 - eps_s * vn * n2
            if b1 < ground:  # below the ground: onto it
                b1 = ground
                if a1 < 0.0:
                    k = _keep(a1, math.sqrt(a0 * a0 + a2 * a2), eps_g, mu_g)
                    a0, a1, a2 = k * a0, -eps_g * a1, k * a2
        _store(i, x1, v1, a0, a1, a2, b0, b1, b2)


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


def hand_obstacles(system) -> np.ndarray | None:
    """hand_step_contact's obstacles read off the scene's colliders, a fixed sphere and the ground y = const
    with no thickness: [sphere centre (3), radius, ground height, sphere eps and mu, ground eps and mu];
    None without colliders."""
    if not system.colliders:
        return None
    spheres = [c for c in system.colliders if isinstance(c, Sphere)]
    planes = [c for c in system.colliders if isinstance(c, Plane)]
    assert len(spheres) == 1 and len(planes) == 1 and len(system.colliders) == 2
    (sphere,), (ground,) = spheres, planes
    assert sphere.motion.static and ground.motion.static and sphere.thickness == ground.thickness == 0.0
    assert np.array_equal(ground.normal, [0.0, 1.0, 0.0])
    return np.array([*sphere.center, sphere.radius, ground.point[1], sphere.restitution, sphere.friction,
                     ground.restitution, ground.friction])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=128)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--no-obstacles", action="store_true", help="the scene without the sphere and the ground")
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
            if DivergenceMonitor.after_step(state, stepper) is not None:  # the run's divergence check
                break
        return state

    arrays = hand_scene(system)
    obstacles = hand_obstacles(system)

    def hand_runner(contact):
        def run(x, v, steps):
            x1, v1 = np.empty_like(x), np.empty_like(v)
            for _ in range(steps):
                if contact:
                    hand_step_contact(x, v, x1, v1, *arrays, dt, obstacles)
                else:
                    hand_step(x, v, x1, v1, *arrays, dt)
                x, x1, v, v1 = x1, x, v1, v
            return x, v
        return run

    # hand: the kernel with the scene's collision handling (the target's anchor); free: without any
    runs = {"inertia": run_inertia, "hand": hand_runner(obstacles is not None)}
    if obstacles is not None:
        runs["free"] = hand_runner(False)
    states, compile_s = {}, {}
    for key, run in runs.items():
        t0 = time.perf_counter()
        states[key] = run(stepper.start(system.initial_state()), 1) if key == "inertia" else \
            run(system.x0.copy(), system.v0.copy(), 1)
        compile_s[key] = round(time.perf_counter() - t0, 3)
    clock = time.perf_counter if args.clock == "wall" else time.process_time
    walls = {key: [] for key in runs}
    for _ in range(args.repeat):
        for key, run in runs.items():
            t0 = clock()
            states[key] = run(states[key], args.steps) if key == "inertia" else run(*states[key], args.steps)
            walls[key].append(clock() - t0)
    per = {k: statistics.median(w) / (args.steps * springs) * 1e9 for k, w in walls.items()}
    per.setdefault("free", per["hand"])  # no obstacles: the scene's kernel is the collision-free one
    walls.setdefault("free", walls["hand"])
    x = {"inertia": states["inertia"].x, **{k: states[k][0] for k in runs if k != "inertia"}}
    x.setdefault("free", x["hand"])
    print(json.dumps({
        "scene": "drape", "n": args.n, "particles": system.n, "springs": springs, "steps": args.steps,
        "repeat": args.repeat, "dt": dt, "obstacles": bool(stage), "threads": numba.get_num_threads(),
        "clock": args.clock,
        "inertia_ns_per_spring_step": round(per["inertia"], 2), "hand_ns_per_spring_step": round(per["hand"], 2),
        "hand_no_collisions_ns_per_spring_step": round(per["free"], 2),
        "ratio": round(per["inertia"] / per["hand"], 3),
        "ratio_no_collisions": round(per["inertia"] / per["free"], 3),
        "inertia_walls": [round(w, 4) for w in walls["inertia"]], "hand_walls": [round(w, 4) for w in walls["hand"]],
        "hand_no_collisions_walls": [round(w, 4) for w in walls["free"]],
        "max_abs_dx": float(np.max(np.abs(x["inertia"] - x["hand"]))),
        "max_abs_dx_no_collisions": float(np.max(np.abs(x["inertia"] - x["free"]))),
        "compile_s": compile_s,
        "ok": bool(all(np.all(np.isfinite(a)) for a in x.values()))}), flush=True)


if __name__ == "__main__":
    main()
