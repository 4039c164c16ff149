"""Bit-for-bit fingerprints of fixed runs, to show that a refactor changes no result.

    python bench/fingerprint.py record OUT.npz      # every built-in scene (short), a contact scene under
                                                    # every integrator, the rope on the ground implicitly
    python bench/fingerprint.py compare A.npz B.npz # prints "identical" or each difference (max |a - b|)

Records the frames x and the final x, v of each run and its counters (steps, solver work, contact counts) in
A.npz and A.npz.json. Run it with the Python that has inertia installed."""
from __future__ import annotations

import argparse
import json
import tomllib
import warnings

import numpy as np

import inertia

SHORT = {"cloth": 0.5, "drape": 0.5, "kepler": 10.0, "mouse": 2.0, "nbody": 0.3, "rope": 1.0}
COUNTERS = ("steps", "newton_iterations", "local_global_iterations", "linear_solves", "linear_iterations",
            "factorizations", "halved_steps", "output_linear_solves", "contact", "diverged", "energy_final")
CONTACT = {
    "name": "contact_mix", "dim": 3,
    "run": {"integrator": "rk4", "dt": 2e-3, "duration": 1.5, "fps": 30},
    "particles": [
        {"name": "ball", "x": [[0.0, 1.0, 0.0]], "v": [[1.0, 0.0, 0.3]], "mass": 1.0},
        {"name": "slider", "x": [[0.5, 0.0, 0.0]], "v": [[2.0, 0.0, 0.0]], "mass": 0.5},
        {"name": "bob", "x": [[1.0, 0.8, 0.0], [1.2, 0.8, 0.0]], "mass": 0.3},
    ],
    "forces": [{"type": "gravity"},
               {"type": "anchor", "particles": ["bob"], "K": 30.0, "target": [1.0, 1.2, 0.0], "damping": 0.3},
               {"type": "drag", "D": 0.05}],
    "colliders": [{"type": "ground", "restitution": 0.5, "friction": 0.3},
                  {"type": "sphere", "center": [1.1, 0.3, 0.0], "radius": 0.2, "restitution": 0.8,
                   "friction": 0.1}],
}
METHODS = ["forward_euler", "symplectic_euler", "staggered_symplectic_euler", "midpoint", "rk4", "backward_euler",
           "trapezoidal", "central_differencing", "staggered_implicit_explicit", "implicit_compromise",
           {"name": "newmark", "preset": "linear_acceleration"}, {"name": "newmark", "beta": 0.3, "gamma": 0.6}]


def _runs():
    """(label, scene) of every fingerprinted run."""
    for name, duration in SHORT.items():
        data = tomllib.loads(inertia.builtin_scenes()[name].read_text())
        data["run"]["duration"] = duration
        yield name, data
    for spec in METHODS:
        label = spec if isinstance(spec, str) else \
            "newmark_" + "_".join(f"{k}{v}" for k, v in spec.items() if k != "name")
        yield "contact." + label, {**json.loads(json.dumps(CONTACT)), "run": {**CONTACT["run"], "integrator": spec}}
    rope = tomllib.loads(inertia.builtin_scenes()["rope"].read_text())
    rope["colliders"] = [{"type": "ground", "point": [0.0, 0.2], "restitution": 0.2, "friction": 0.4}]
    for solve in ({"nonlinear_solver": "local_global"}, {}, {"newton_fixed_iterations": 1}):
        run = {**rope["run"], "integrator": "backward_euler", "dt": 1 / 240, "duration": 1.0, **solve}
        yield f"rope_ground.backward_euler.{'_'.join(solve) or 'newton'}", {**rope, "run": run}


def record(path: str) -> None:
    arrays, counters = {}, {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for label, scene in _runs():
            traj, summary, failure = inertia.simulate(inertia.load_scene(scene, {}))
            arrays[label + ".x"], arrays[label + ".v"], arrays[label + ".xall"] = traj.x[-1], traj.v[-1], traj.x
            counters[label] = {k: summary.get(k) for k in COUNTERS}
    np.savez(path, **arrays)
    with open(path + ".json", "w") as f:
        json.dump(counters, f, indent=1, default=str)
    print(f"recorded {len(counters)} runs in {path}")


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path), np.load(b_path)
    with open(a_path + ".json") as fa, open(b_path + ".json") as fb:
        ca, cb = json.load(fa), json.load(fb)
    differences = []
    for key in sorted(set(a.files) | set(b.files)):
        if key not in a.files or key not in b.files:
            differences.append(f"only in one: {key}")
        elif a[key].shape != b[key].shape:
            differences.append(f"{key}: shapes {a[key].shape} and {b[key].shape}")
        elif not np.array_equal(a[key], b[key]):
            differences.append(f"{key}: max |a - b| = {np.max(np.abs(a[key] - b[key])):.3g}")
    differences += [f"{k}: counters {ca.get(k)} and {cb.get(k)}" for k in sorted(set(ca) | set(cb))
                    if ca.get(k) != cb.get(k)]
    print("\n".join(differences) if differences else "identical")
    return 1 if differences else 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("record").add_argument("out")
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    args = p.parse_args(argv)
    if args.command == "record":
        record(args.out)
        return 0
    return compare(args.a, args.b)


if __name__ == "__main__":
    raise SystemExit(main())
