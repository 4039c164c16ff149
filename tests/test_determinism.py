"""Determinism: the same scene gives bit-identical trajectories in fresh processes and for any thread count of
Numba, OpenMP, MKL and OpenBLAS (1, 2 and 4), with PARDISO or without (docs/promises.md says what is not
promised)."""
import json
import os
import subprocess
import sys

import pytest

# every built-in scene (short), and the drape cloth with contact by backward Euler through PARDISO ("auto" where
# it is installed), SuperLU and local/global iterations
CODE = r"""
import hashlib, json, warnings
import inertia
warnings.simplefilter("ignore")
runs = {name: {"duration": d} for name, d in
        {"cloth": 0.3, "drape": 0.3, "kepler": 5.0, "mouse": 0.5, "nbody": 0.2, "rope": 0.3}.items()}
out = {}
for name, over in runs.items():
    traj = inertia.run(name, **over)
    out[name] = hashlib.sha256(traj.x.tobytes() + traj.v.tobytes()).hexdigest()
data = inertia.load_scene("drape").data
data["grid"][0]["resolution"] = [10, 10]
for label, solve in (("auto", {}), ("lu", {"linear_solver": "lu"}), ("local_global", {"nonlinear_solver": "local_global"})):
    scene = inertia.load_scene(data, {"integrator": "backward_euler", "dt": 1 / 120, "duration": 0.3})
    scene.run.update(solve)
    traj, _, _ = inertia.simulate(scene)
    out["drape_backward_euler_" + label] = hashlib.sha256(traj.x.tobytes() + traj.v.tobytes()).hexdigest()
print(json.dumps(out))
"""

THREADS = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def _fingerprints(threads: int | None) -> dict:
    env = dict(os.environ)
    for key in THREADS:
        env.pop(key, None)
        if threads is not None:
            env[key] = str(threads)
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def reference() -> dict:
    """The fingerprints of a fresh process with the libraries' default thread counts."""
    return _fingerprints(None)


@pytest.mark.parametrize("threads", [1, 2, 4])
def test_trajectories_do_not_depend_on_the_thread_count(threads, reference):
    assert _fingerprints(threads) == reference


def test_a_fresh_process_repeats_this_one(reference):
    here = {}
    exec(compile(CODE.replace("print(json.dumps(out))", "here.update(out)"), "determinism", "exec"),
         {"here": here})
    assert here == reference


def test_every_parallel_kernel_has_a_cache_entry_of_its_own():
    """Numba's disk cache keys a function by module, name and line, not by its options (numba#6845): a
    serial and a parallel build of one function would share one entry, and a process would run the build
    it loaded, not the one it asked for. Every (serial, parallel) pair is compiled from distinct names."""
    import importlib

    pairs = 0
    for module in ("inertia.forces._kernels", "inertia.forces.fused", "inertia.forces._tree",
                   "inertia.forces._gravity_kernels", "inertia.integrators._kernels"):
        mod = importlib.import_module(module)
        for name, parallel in vars(mod).items():
            if not name.endswith("_parallel") or not hasattr(parallel, "py_func"):
                continue
            serial = getattr(mod, name[: -len("_parallel")] + "_serial")
            assert parallel.targetoptions.get("parallel") and not serial.targetoptions.get("parallel"), name
            assert parallel.py_func.__qualname__ != serial.py_func.__qualname__, name
            pairs += 1
    assert pairs >= 9


# a cloth of 13,346 springs (the parallel builds) at a fixed random state: its force and one symplectic Euler
# step with the contact stage
LARGE = r"""
import hashlib, warnings
import numpy as np
import inertia
from inertia.benchmarks import drape_scene
from inertia.contact import ContactStage
warnings.simplefilter("ignore")
system = drape_scene(48).system
rng = np.random.default_rng(0)
x = system.x0 + 0.01 * rng.normal(size=system.x0.shape)
v = rng.normal(size=system.x0.shape)
stepper = inertia.make_integrator("symplectic_euler").bind(system)
state = stepper.start(inertia.State(0.0, x, v))
after = ContactStage(system).apply(stepper, state, stepper.step(state, 1e-5), 1e-5)[0]
print(hashlib.sha256(system.force(x, v, 0.1).tobytes() + after.x.tobytes() + after.v.tobytes()).hexdigest())
"""


def test_kernels_loaded_from_the_disk_cache_compute_what_they_computed_when_compiled(tmp_path):
    """A process that compiles the kernels (an empty Numba cache) and one that loads them from that cache give
    the same bits: the fast-math spring pass's parallel build did not while it was cached (up
    to 9e-13 N per spring), so a first run and its resume in a new process differed."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    runs = [subprocess.run([sys.executable, "-c", LARGE], capture_output=True, text=True, env=env, timeout=600)
            for _ in range(2)]
    for out in runs:
        assert out.returncode == 0, out.stderr[-3000:]
    assert any((tmp_path / "numba").rglob("*.nbc"))  # the second process loaded what the first wrote
    assert runs[0].stdout == runs[1].stdout
