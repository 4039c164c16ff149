"""bench/explicit_cloth.py's hand-written kernel: its collision handling (the anchor of issue 16's throughput
target) does what the scene asks, checked on single particles against the closed forms."""
import atexit
import importlib.util
import math
import shutil
import tempfile
from pathlib import Path

import numba
import numpy as np
import pytest

from inertia.benchmarks import drape_scene



def _load_bench():
    """The script as a module, its compiled kernels cached in a directory of their own: a disk-cache entry
    written by a module loaded from a path records a module name that the script, run as __main__, cannot
    import back."""
    spec = importlib.util.spec_from_file_location(
        "explicit_cloth", Path(__file__).resolve().parents[1] / "bench" / "explicit_cloth.py")
    module = importlib.util.module_from_spec(spec)
    saved = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = tempfile.mkdtemp(prefix="inertia-bench-cache-")
    atexit.register(shutil.rmtree, numba.config.CACHE_DIR, ignore_errors=True)
    try:
        spec.loader.exec_module(module)
    finally:
        numba.config.CACHE_DIR = saved
    return module


bench = _load_bench()

G = np.array([0.0, -9.81, 0.0])
H = 1e-3
MU = 0.3
#: the drape scene's obstacles, as hand_obstacles lays them out
OBSTACLES = np.array([0.5, 0.3, 0.5, 0.3, 0.0, 0.0, MU, 0.0, MU])


def _step(x, v, steps=1, contact=True):
    """``steps`` hand-written steps of free particles without springs or drag (unit masses)."""
    k = len(x)
    arrays = (np.zeros(k + 1, dtype=np.int64), np.zeros(0, dtype=np.int32), np.zeros(0), np.zeros(0),
              np.zeros(0), 0.0, G, np.ones(k), np.ones(k))
    x, v = np.array(x, dtype=float), np.array(v, dtype=float)
    x1, v1 = np.empty_like(x), np.empty_like(v)
    for _ in range(steps):
        if contact:
            bench.hand_step_contact(x, v, x1, v1, *arrays, H, OBSTACLES)
        else:
            bench.hand_step(x, v, x1, v1, *arrays, H)
        x, x1, v, v1 = x1, x, v1, v
    return x, v


def _response(w, n):
    """The seed's response with restitution 0 at unit normal n: the normal part removed, the tangential one
    scaled by max(0, 1 - mu |v_N| / |v_T|)."""
    vn = w @ n
    vt = w - vn * n
    speed = np.linalg.norm(vt)
    return max(0.0, 1.0 - MU * abs(vn) / speed) * vt if speed > 0.0 else 0.0 * vt


def test_hand_obstacles_are_the_drape_scenes():
    assert np.array_equal(bench.hand_obstacles(drape_scene(4).system), OBSTACLES)
    assert bench.hand_obstacles(drape_scene(4, obstacles=False).system) is None


def test_a_particle_falling_onto_the_ground_ends_on_it_at_rest_in_the_normal_and_slides_by_coulomb():
    x0, v0 = np.array([[2.0, 0.0005, 2.0]]), np.array([[2.0, -1.0, 0.0]])  # far from the sphere
    x, v = _step(x0, v0)
    w = v0[0] + H * G  # the velocity before the response; the free end is below the ground
    assert x0[0, 1] + H * w[1] < 0.0
    assert x[0, 1] == 0.0 and v[0, 1] == 0.0
    assert v[0] == pytest.approx(_response(w, np.array([0.0, 1.0, 0.0])), rel=1e-12)
    assert x[0, 0] == pytest.approx(x0[0, 0] + H * w[0], rel=1e-15)  # projected along the normal only
    # resting on it afterwards: pressed by gravity, it stays on y = 0 and friction slows it by mu g h a step
    x, v = _step(x, v, steps=10)
    assert x[0, 1] == 0.0 and v[0, 1] == 0.0
    assert v[0, 0] == pytest.approx(_response(w, np.array([0.0, 1.0, 0.0]))[0] - 10 * MU * 9.81 * H, rel=1e-12)


def test_without_contact_the_same_particle_goes_through_the_ground():
    x, v = _step([[2.0, 0.0005, 2.0]], [[2.0, -1.0, 0.0]], contact=False)
    assert x[0, 1] < 0.0 and v[0, 1] < -1.0


@pytest.mark.parametrize("offset", [0.0, 0.1])
def test_a_particle_falling_onto_the_sphere_ends_on_its_surface_with_no_normal_velocity(offset):
    c, R = OBSTACLES[:3], OBSTACLES[3]
    x0 = np.array([[c[0] + offset, 0.0, c[2]]])
    x0[0, 1] = c[1] + math.sqrt(R * R - offset * offset) + 0.0005  # just above the surface
    v0 = np.array([[0.0, -1.0, 0.0]])
    x, v = _step(x0, v0)
    w = v0[0] + H * G
    free_end = x0[0] + H * w
    assert np.linalg.norm(free_end - c) < R  # the free step ends inside
    n = (free_end - c) / np.linalg.norm(free_end - c)
    assert np.linalg.norm(x[0] - c) == pytest.approx(R, rel=1e-15)
    assert x[0] == pytest.approx(c + R * n, rel=1e-15)  # projected along the radius
    assert abs(v[0] @ n) < 1e-15
    assert v[0] == pytest.approx(_response(w, n), rel=1e-12, abs=1e-15)
    if offset == 0.0:  # straight down on the top: no tangential velocity, so at rest
        assert np.all(v[0] == 0.0)
