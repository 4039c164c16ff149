"""The drape cloth of docs/reference/benchmark-scenes.md: explicit throughput, and drape-1s time to solution.

Run it with the Python that has inertia installed (pip install -e . in the repository root):

    python bench/drape.py --n 128 --steps 200 [--integrator symplectic_euler] [--repeat 3] [--no-obstacles]
    python bench/drape.py --n 32 64 --seconds 1                 # the best method: BEST below
    python bench/drape.py --n 32 --seconds 1 --integrator backward_euler --dt 0.0166667 [--solve KEY=VALUE]
    python bench/drape.py --n 32 64 --seconds 1 --reference     # converged Newton at BEST's step: REFERENCE
    python bench/drape.py --n 32 --seconds 1 --jitter 1e-9 --seed 1   # the flat start moved by 1e-9 m noise
    python bench/drape.py --n 32 64 --seconds 1 --solve contact_in_solve=true   # contacts held in the solve
    python bench/drape.py --n 32 --seconds 1 --energy [--solve ...]   # the energy the contact stage adds
    python bench/drape.py --n 32 --residuals 0.9   # one solve's |R| from BEST's state at 0.9 s, held or not
    python bench/drape.py --n 128 --seconds 0.4 --trace --solve contact_in_solve=true   # energy: solve, stage

Prints one JSON object per measurement. Throughput: wall_s is the median over --repeat runs of --steps steps,
timed through the library's own step (forces, integration, the collision stage, divergence check),
compilation excluded (reported as compile_s: the first step, which loads or builds the compiled kernels).
--seconds S: the whole simulated time through inertia.Simulation, with pass = the quality check (no NaN, no
particle deeper than 1e-3 m in the sphere or below y = -1e-3, max y <= 1.01) and max strain <= 0.07, and
the cloth's lowest point and mean height at the end beside those of converged backward Euler at the same
step and contact treatment from the same start (REFERENCE, where measured) and their differences."""
from __future__ import annotations

import argparse
import json
import math
import statistics
import time
import tomllib

import numpy as np

import inertia
from inertia.benchmarks import drape_scene
from inertia.colliders import Sphere
from inertia.contact import ContactStage
from inertia.events import COLLISION
from inertia.solve import SOLVE_KEYS
from inertia.stability import stiffness_rates

#: the contact treatment of BEST, which REFERENCE shares: the friction of resting contacts inside the solve
CONTACT = {"friction_in_solve": True}
#: drape-1s's best (integrator, dt, solver settings): n = 32, 64 and 128 pass from the flat start and from
#: jittered ones (docs/benchmarks.md)
BEST = ("backward_euler", 1 / 240, {"nonlinear_solver": "local_global", "local_global_iterations": 20, **CONTACT})
#: drape-1s's converged answer, backward Euler by Newton (newton_rtol REFERENCE_RTOL, BEST's CONTACT) at BEST's
#: step: (n, dt, seed) -> lowest point and mean height (m) after 1 s, from the flat start (seed 0) and from
#: starts moved by JITTER (seeds 1, 2 at n = 32), measured by --reference [--jitter 1e-9 --seed S]
#: (docs/benchmarks.md)
REFERENCE: dict[tuple[int, float, int], dict[str, float]] = {
    (32, 1 / 240, 0): {"lowest_point": 0.15627327673435143, "mean_height": 0.4229391187617746},
    (32, 1 / 240, 1): {"lowest_point": 0.12664362735733242, "mean_height": 0.4465282096343129},
    (32, 1 / 240, 2): {"lowest_point": 0.1939522146407966, "mean_height": 0.4539570479656792},
    (64, 1 / 240, 0): {"lowest_point": 0.08965135750144891, "mean_height": 0.44872355258161145},
}
REFERENCE_RTOL = 1e-8
#: the noise (m) of REFERENCE's jittered starts
JITTER = 1e-9


def solve_setting(text: str) -> tuple:
    """--solve KEY=VALUE: one implicit-solver setting of a scene's [run] table (KEY one of
    inertia.solve.SOLVE_KEYS), the value written as in TOML."""
    key, _, value = text.partition("=")
    key = key.strip()
    if key not in SOLVE_KEYS:
        raise argparse.ArgumentTypeError(f"{text!r}: unknown solver setting {key!r}; "
                                         f"known: {', '.join(SOLVE_KEYS)}")
    try:
        return key, tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: the value must be TOML ({exc})") from None


def max_strain(system, x) -> float:
    return max(float(np.max(np.abs(f.strain(x)))) for f in system.forces if isinstance(f, inertia.Springs))


def time_to_solution(n, seconds, integrator, dt, solve=None, jitter=0.0, seed=0):
    """drape-S: run S simulated seconds; one JSON line. ``jitter``: the start's positions moved by normal
    noise of that size (m), drawn with ``seed``, which breaks the flat cloth's symmetry."""
    from inertia.simulation import Simulation
    from inertia.trajectory import MemoryRecorder
    system = drape_scene(n).system
    if jitter:
        system.x0 = system.x0 + jitter * np.random.default_rng(seed).normal(size=system.x0.shape)
    sphere = next(c for c in system.colliders if isinstance(c, Sphere))
    omega, _ = stiffness_rates(system)
    if dt is None:  # the mixed methods' position limit omega h < 2, with a margin
        dt = 0.9 * 2.0 / omega
    sim = Simulation(system, integrator, dt, seconds, 1.0 / seconds, solve=solve)
    # compile the kernels first, on a cloth of more than PARALLEL_MIN_WORK springs (their parallel builds too)
    warm = Simulation(drape_scene(48).system, integrator, 1e-3, 2e-3, 1000.0, solve=solve)
    t0 = time.perf_counter()
    warm.run(MemoryRecorder(warm.system, {}, {}), progress=False)
    compile_s = time.perf_counter() - t0
    rec = MemoryRecorder(system, {}, {})
    t0, c0 = time.perf_counter(), time.process_time()
    error = None
    try:
        result = sim.run(rec, progress=False)
    except inertia.DivergenceError as exc:
        error, result = str(exc)[:300], exc.result
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    stats = result.statistics()
    contact = stats.pop("contact")
    x = rec.x[-1]
    finite = bool(np.all(np.isfinite(x)))
    depth = float(np.min(np.linalg.norm(x - sphere.center, axis=1)) - sphere.radius) if finite else None
    strain = max_strain(system, x) if finite else None
    heights = {"lowest_point": float(x[:, 1].min()), "mean_height": float(x[:, 1].mean())} if finite else {}
    same = integrator == "backward_euler" and seconds == 1 and jitter in (0.0, JITTER) \
        and all((solve or {}).get(k, False) == v for k, v in CONTACT.items()) \
        and not (solve or {}).get("contact_in_solve", False)
    start = seed if jitter else 0  # REFERENCE's key: 0 is the flat start, so a jittered seed 0 has none
    reference = REFERENCE.get((n, dt, start)) if same and not (jitter and seed == 0) else None
    versus = {f"{k}_difference": heights[k] - reference[k] for k in heights} if reference and heights else {}
    quality = finite and error is None and depth >= -1e-3 and float(x[:, 1].min()) >= -1e-3 \
        and float(x[:, 1].max()) <= 1.01
    return {"tool": "inertia", "scene": f"drape-{seconds:g}s", "n": n, "particles": system.n,
            "integrator": sim.integrator.name, "solve": solve or {}, "dt": dt, "jitter": jitter, "seed": seed,
            "steps": result.steps,
            "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
            "compile_s": round(compile_s, 3), "pass": bool(quality and strain <= 0.07),
            "max_strain": strain, "min_sphere_distance": depth,
            "min_y": float(x[:, 1].min()) if finite else None, "max_y": float(x[:, 1].max()) if finite else None,
            **heights, "reference": reference, **versus,
            **stats, **contact, "error": error}


def _step(stepper, stage, state, dt):
    new = stepper.step(state, dt)
    return stage.apply(stepper, state, new, dt)[0] if stage else new


def _stepper(system, integrator, solve):
    from inertia.solve import SolveSettings
    return inertia.make_integrator(integrator).with_solve(SolveSettings().updated(solve)).bind(system)


def energy_trace(n, seconds, integrator, dt, solve):
    """The cloth's energy (kinetic + gravity + springs, J) after each step and its contact stage: the start,
    the largest, the largest rise in one step and every 0.05 s."""
    system = drape_scene(n).system
    stepper, stage = _stepper(system, integrator, solve), ContactStage(system)
    state = stepper.start(system.initial_state())
    energy = [sum(system.energy(state))]
    for _ in range(round(seconds / dt)):
        state = _step(stepper, stage, state, dt)
        energy.append(sum(system.energy(state)))
    rise = np.diff(energy)
    return {"scene": f"drape-{seconds:g}s", "n": n, "integrator": integrator, "solve": solve, "dt": dt,
            "energy_start": energy[0], "energy_max": max(energy), "step_of_max": int(np.argmax(energy)),
            "largest_rise": float(rise.max()), "step_of_largest_rise": int(np.argmax(rise)) + 1,
            "energy_end": energy[-1], "every_0.05s": [round(e, 3) for e in energy[::max(1, round(0.05 / dt))]]}


def step_trace(n, seconds, integrator, dt, solve, rise=0.2, every=20):
    """Stepping by hand: per step the energy (J) at its start, of the solve's own answer (x + h u, u: before
    the solve hands anything back to the contact stage; backward Euler's positions) and after the stage, the
    solve's |R| (free directions) at its start and end, the candidate contacts (touching, held, held of the
    speculative), how many of those held speculative particles the stage recorded a collision for
    (impacted_again, and so far in the run) and the max strain. A line for each step whose energy rose by more than ``rise`` J, and every
    ``every`` steps."""
    system = drape_scene(n).system
    stepper, stage = _stepper(system, integrator, solve), ContactStage(system)
    solver, answer = stepper.solver, {}
    hold, finish = solver.hold, solver.hold.finish

    def recording(u, R):  # the solve's answer, then the hold's own hand-back
        answer["u"] = u.copy()
        return finish(u, R)

    hold.finish = recording
    state = stepper.start(system.initial_state())

    def energy(x, v):
        return system.kinetic_energy(v) + system.potential_energy(x, 0.0)

    again_total = 0
    for k in range(1, round(seconds / dt) + 1):
        start = energy(state.x, state.v)
        new = stepper.step(state, dt)
        u = answer.get("u", new.v)
        solved = energy(state.x + dt * u, u)
        landed = hold.particles[hold.held & ~hold.touching]  # the speculative particles the solve held
        state, events = stage.apply(stepper, state, new, dt)
        hit = np.unique(events.particle[events.kind == COLLISION])
        again = int(np.isin(landed, hit).sum())
        again_total += again
        end = energy(state.x, state.v)
        if end - start > rise or k % every == 0:
            norms = (solver.local_global or solver.newton).last_residuals
            yield {"n": n, "step": k, "energy_start": round(start, 4), "energy_solved": round(solved, 4),
                   "energy_after_stage": round(end, 4), "residual_start": norms[0], "residual_end": norms[-1],
                   "candidates": len(hold.rows), "touching": int(hold.touching.sum()), "held": int(hold.held.sum()),
                   "held_speculative": int((hold.held & ~hold.touching).sum()), "impacted_again": again,
                   "impacted_again_so_far": again_total, "max_y": float(state.x[:, 1].max()),
                   "max_strain": round(max_strain(system, state.x), 4)}


def residual_histories(n, at, iterations=(10, 30, 100)):
    """BEST's state at ``at`` s, then one step's solve from it with and without contact_in_solve, K local/global
    iterations for each K of ``iterations``: |R| (on the free directions) at the start and the end, and for
    the first particle of the most strained spring (``worst``) its strain, the solve's velocity into the sphere
    and along it, and its speed after the contact stage (0: the stage's friction holds it where it was)."""
    integrator, dt, solve = BEST
    system = drape_scene(n).system
    stepper, stage = _stepper(system, integrator, solve), ContactStage(system)
    state = stepper.start(system.initial_state())
    for _ in range(round(at / dt)):
        state = _step(stepper, stage, state, dt)
    springs = next(f for f in system.forces if isinstance(f, inertia.Springs))
    strain = springs.strain(state.x)
    worst = int(springs.pairs[int(np.argmax(np.abs(strain))), 0])
    sphere = next(c for c in system.colliders if isinstance(c, Sphere))
    normal = (state.x[worst] - sphere.center) / np.linalg.norm(state.x[worst] - sphere.center)
    for held in (False, True):
        for k in iterations:
            other = _stepper(system, integrator, {**solve, "contact_in_solve": held, "local_global_iterations": k,
                                                  "newton_rtol": 1e-14})
            new = other.step(state, dt)
            hold, norms = other.solver.hold, other.solver.local_global.last_residuals
            after = ContactStage(system).apply(other, state, new, dt)[0]
            inward = float(new.v[worst] @ normal)
            yield {"scene": "drape", "n": n, "t": state.t, "contact_in_solve": held, "iterations": k,
                   "residual_start": norms[0], "residual_end": norms[-1],
                   "candidates": len(hold.rows) if hold else 0, "held": int(hold.held.sum()) if hold else 0,
                   "worst": worst, "worst_strain": float(strain[np.argmax(np.abs(strain))]),
                   "worst_normal_speed": inward,
                   "worst_tangential_speed": float(np.linalg.norm(new.v[worst] - inward * normal)),
                   "worst_speed_after_stage": float(np.linalg.norm(after.v[worst]))}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, nargs="+", default=[128])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--integrator", default=None,
                   help="default: symplectic_euler for throughput; for --seconds BEST (its dt and settings "
                        "unless --dt, --solve say otherwise)")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--seconds", type=float, default=None, help="time to solution over S simulated seconds")
    p.add_argument("--dt", type=float, default=None,
                   help="--seconds: step (default BEST's, or 0.9 * 2 / omega_max with --integrator)")
    p.add_argument("--reference", action="store_true",
                   help="--seconds: converged backward Euler by Newton (newton_rtol REFERENCE_RTOL, BEST's contact "
                        "treatment) at BEST's step")
    p.add_argument("--jitter", type=float, default=0.0, metavar="M",
                   help="--seconds: move the start's positions by normal noise of M m (REFERENCE has M = 0 and 1e-9)")
    p.add_argument("--seed", type=int, default=0, help="--jitter's random seed")
    p.add_argument("--no-obstacles", action="store_true", help="throughput without the sphere and ground")
    p.add_argument("--energy", action="store_true",
                   help="--seconds: the energy after each step and its contact stage instead of the timing")
    p.add_argument("--trace", action="store_true",
                   help="--seconds: stepping by hand, the energy of each step's solve and stage (step_trace)")
    p.add_argument("--residuals", type=float, default=None, metavar="T",
                   help="|R| of one solve from BEST's state at T s, with and without contact_in_solve")
    p.add_argument("--solve", type=solve_setting, action="append", default=[], metavar="KEY=VALUE",
                   help="--seconds: an implicit-solver setting, e.g. newton_fixed_iterations=1 (repeatable); "
                        f"KEY one of {', '.join(SOLVE_KEYS)}")
    args = p.parse_args(argv)
    if args.residuals is not None:
        for n in args.n:
            for line in residual_histories(n, args.residuals):
                print(json.dumps(line), flush=True)
        return
    if args.seconds is not None:
        integrator, dt, solve = args.integrator, args.dt, dict(args.solve)
        if args.reference:
            integrator, dt, solve = BEST[0], BEST[1], {"newton_rtol": REFERENCE_RTOL, **CONTACT, **solve}
        elif integrator is None:
            integrator, dt, solve = BEST[0], BEST[1] if dt is None else dt, {**BEST[2], **solve}
        for n in args.n:
            if args.trace:
                for line in step_trace(n, args.seconds, integrator, dt, solve):
                    print(json.dumps(line), flush=True)
                continue
            line = energy_trace(n, args.seconds, integrator, dt, solve) if args.energy else \
                time_to_solution(n, args.seconds, integrator, dt, solve, args.jitter, args.seed)
            print(json.dumps(line), flush=True)
        return
    args.integrator = args.integrator or "symplectic_euler"
    for n in args.n:
        system = drape_scene(n, obstacles=not args.no_obstacles).system
        stage = ContactStage(system)
        springs = sum(f.count for f in system.forces if isinstance(f, inertia.Springs))
        omega, _ = stiffness_rates(system)
        dt = 0.25 * 2.0 / omega
        stepper = inertia.make_integrator(args.integrator).bind(system)
        state = stepper.start(system.initial_state())
        t0 = time.perf_counter()
        state = _step(stepper, stage, state, dt)
        compile_s = time.perf_counter() - t0
        walls = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            for _ in range(args.steps):
                state = _step(stepper, stage, state, dt)
                if not math.isfinite(float(np.sum(state.v))):  # the simulation loop's divergence check
                    break
            walls.append(time.perf_counter() - t0)
        wall = statistics.median(walls)
        ok = bool(np.all(np.isfinite(state.x)))
        print(json.dumps({"tool": "inertia", "scene": "drape", "n": n, "particles": system.n, "springs": springs,
                          "steps": args.steps, "dt": dt, "integrator": stepper.integrator.name, "wall_s": round(wall, 4),
                          "walls": [round(w, 4) for w in walls],
                          "ns_per_spring_step": round(wall / (args.steps * springs) * 1e9, 2),
                          "compile_s": round(compile_s, 3), "obstacles": bool(stage), "ok": ok}), flush=True)


if __name__ == "__main__":
    main()
