"""Mutual gravity at scale: seconds per leapfrog step and RMS force error, direct summation and the tree.

Run it with the Python that has inertia installed (pip install -e . in the repository root):

    python bench/nbody.py --n 4000 16000 100000 [--method direct tree] [--theta 0.5 0.7] [--repeat 3]
                          [--versus pytreegrav rebound]

Prints one JSON object per (n, method, theta), ours first, then each peer's. Bodies: a uniform ball of
radius 1 and total mass 1 (seed 0), G = 1, Plummer softening --softening. s_per_step is the median over
--repeat steps of staggered_symplectic_euler (one force evaluation each) through the library's own step,
compilation excluded; energy_s the median time of the potential energy a recorded frame computes.
rms_force_error: sqrt(mean |F - F_direct|^2 / |F_direct|^2) against inertia's direct sum (for n above
--check-n, on --check-n bodies drawn at random, their direct forces summed exactly). --versus: the peers'
figures on the same bodies in the same process, where installed: pytreegrav (MIT; Accel with method
"bruteforce" and "tree" at the same theta, parallel, monopole; its softening is a spline kernel, so its error
is against its own direct sum) and REBOUND (GPL, bench only: never a dependency of inertia; its compiled
direct sum and Barnes-Hut tree with opening angle theta, Plummer softening, one thread; its error against
inertia's direct sum). Timings are wall-clock; on a shared machine compare only figures from the same run."""
from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

import inertia
from inertia.forces._gravity_kernels import direct_forces


def ball(n: int, seed: int = 0) -> np.ndarray:
    """n points uniform in the unit ball."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    return u * rng.uniform(0.0, 1.0, n)[:, None] ** (1.0 / 3.0)


def reference(x, m, eps2, sample):
    """Direct-sum accelerations of the bodies ``sample`` (all bodies as sources)."""
    out = np.zeros((len(x), 3))
    if len(sample) == len(x):
        direct_forces(x, m, np.arange(len(x), dtype=np.int64), 1.0, eps2, out)
        return out / m[:, None]
    acc = np.zeros((len(sample), 3))
    for k, i in enumerate(sample):
        d = x[i] - x
        s2 = np.einsum("ij,ij->i", d, d) + eps2
        w = m / (s2 * np.sqrt(s2))
        w[i] = 0.0
        acc[k] = -(w[:, None] * d).sum(axis=0)
    return acc


def rms_error(acc, ref) -> float:
    return float(np.sqrt(np.mean(np.sum((acc - ref) ** 2, axis=1) / np.sum(ref ** 2, axis=1))))


def timed(fn, repeat: int) -> float:
    """Median wall time of ``repeat`` calls of fn() after one untimed call (compilation)."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def ours(x, m, eps, method, theta, repeat, sample):
    system = inertia.System(dim=3)
    system.add_particles(x, mass=m)
    force = system.add_force(inertia.MutualGravity(G=1.0, softening=eps, method=method, theta=theta))
    system.finalize()
    stepper = inertia.make_integrator("staggered_symplectic_euler").bind(system)
    state = [stepper.start(system.initial_state())]

    def step():
        state[0] = stepper.step(state[0], 1e-6)

    s_step = timed(step, repeat)
    s_energy = timed(lambda: force.energy(state[0].x, 0.0), max(1, repeat // 2))
    acc = np.zeros_like(x)
    force.add_forces(x, np.zeros_like(x), 0.0, acc)
    return s_step, s_energy, acc[sample] / m[sample, None]


def pytreegrav_rows(x, m, eps, theta, repeat, sample, methods):
    """pytreegrav's brute force and tree (monopole, its defaults otherwise), parallel. Its softening is a
    spline kernel of length ``eps`` (Newtonian beyond it), not Plummer's, so its error is against its own
    direct sum on the sample."""
    import pytreegrav
    h = np.full(len(x), eps)
    own = pytreegrav.AccelTarget(x[sample], x, m, softening_target=h[sample], softening_source=h,
                                 method="bruteforce", parallel=True)
    rows = []
    for method in methods:
        peer = {"direct": "bruteforce", "tree": "tree"}[method]

        def call():
            return pytreegrav.Accel(x, m, h, method=peer, parallel=True, G=1.0, theta=theta)

        s = timed(call, repeat)
        rows.append({"peer": "pytreegrav", "method": peer, "s_per_step": round(s, 5),
                     "rms_force_error": rms_error(call()[sample], own)})
    return rows


def rebound_rows(x, m, eps, theta, repeat, sample, methods):
    """REBOUND's compiled direct sum ("basic") and Barnes-Hut tree (opening angle theta), Plummer softening,
    one leapfrog step each (its error against inertia's direct sum at the positions of its last evaluation)."""
    import rebound
    rows = []
    for method in methods:
        if method == "direct" and len(x) > 20000:
            continue
        sim = rebound.Simulation()
        sim.G = 1.0
        sim.softening = eps
        sim.integrator = "leapfrog"
        sim.dt = 1e-6
        if method == "tree":
            sim.gravity = "tree"
            sim.opening_angle2 = theta ** 2
            sim.root_size = 4.0  # one root cell holding the ball
        else:
            sim.gravity = "basic"
        for p, mass in zip(x, m):
            sim.add(m=float(mass), x=float(p[0]), y=float(p[1]), z=float(p[2]))

        def step():
            sim.steps(1)

        s = timed(step, repeat)
        acc = np.zeros((sim.N, 3))
        sim.steps(1)
        for k in range(sim.N):  # the accelerations of the last step's force evaluation, at its positions
            acc[k] = sim.particles[k].ax, sim.particles[k].ay, sim.particles[k].az
        at = np.array([[q.x, q.y, q.z] for q in sim.particles])
        mine = reference(at, m, eps * eps, sample)
        rows.append({"peer": "rebound", "method": "tree" if method == "tree" else "basic (direct)",
                     "s_per_step": round(s, 5), "rms_force_error": rms_error(acc[sample], mine),
                     "note": "one thread; the step includes its leapfrog drift and kick"})
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, nargs="+", default=[4000, 16000, 100000])
    p.add_argument("--method", nargs="+", choices=["direct", "tree"], default=["direct", "tree"])
    p.add_argument("--theta", type=float, nargs="+", default=[0.5], help="the tree's opening angles")
    p.add_argument("--softening", type=float, default=0.01)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--check-n", type=int, default=2000, help="bodies whose force error is measured (n larger)")
    p.add_argument("--max-direct-n", type=int, default=20000, help="direct summation only up to this n")
    p.add_argument("--versus", nargs="*", choices=["pytreegrav", "rebound"], default=[])
    args = p.parse_args(argv)
    for n in args.n:
        x = ball(n)
        m = np.full(n, 1.0 / n)
        eps = args.softening
        rng = np.random.default_rng(1)
        sample = np.arange(n) if n <= args.check_n else np.sort(rng.choice(n, args.check_n, replace=False))
        ref = reference(x, m, eps * eps, sample)
        methods = [k for k in args.method if k == "tree" or n <= args.max_direct_n]
        runs = [("direct", None)] * ("direct" in methods)
        runs += [("tree", theta) for theta in args.theta] * ("tree" in methods)
        for method, theta in runs:
            s_step, s_energy, acc = ours(x, m, eps, method, theta or 0.5, args.repeat, sample)
            row = {"n": n, "method": method, "theta": theta, "softening": eps, "s_per_step": round(s_step, 5),
                   "energy_s": round(s_energy, 5), "rms_force_error": rms_error(acc, ref)}
            print(json.dumps(row), flush=True)
        for peer in args.versus:
            for method, theta in runs:
                try:
                    rows = (pytreegrav_rows if peer == "pytreegrav" else rebound_rows)(
                        x, m, eps, theta or 0.5, args.repeat, sample, [method])
                except ImportError:
                    print(json.dumps({"n": n, "peer": peer, "skipped": "not installed"}), flush=True)
                    break
                for row in rows:
                    print(json.dumps({"n": n, "theta": theta, **row}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
