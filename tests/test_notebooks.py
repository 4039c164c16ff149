"""The course's notebooks (notebooks/*.ipynb) execute top to bottom, and the numbers each computes agree with
the closed forms and with what the integrators declare: a notebook's last cell (tagged ``results``) prints
its measurements as JSON, which each test reads and checks here.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

import inertia  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
G = 9.81


def execute(name: str, tmp_path: Path) -> dict:
    """Run notebooks/NAME.ipynb in a fresh kernel (cwd: tmp_path); the JSON its ``results`` cell prints."""
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    cells = [c for c in nb.cells if "results" in c.metadata.get("tags", [])]
    assert len(cells) == 1, f"{name}.ipynb should have exactly one cell tagged 'results'"
    text = "".join(o["text"] for o in cells[0].outputs if o.get("name") == "stdout")
    return json.loads(text)


def test_every_notebook_is_tested_and_committed_without_outputs():
    tested = {n.removeprefix("test_").replace("_", "-") for n in globals() if n.startswith("test_")}
    for path in sorted(NOTEBOOKS.glob("*.ipynb")):
        assert path.stem in tested, f"{path.name} has no test here"
        nb = nbformat.read(path, as_version=4)
        assert all(not c.get("outputs") and c.get("execution_count") is None for c in nb.cells
                   if c.cell_type == "code"), f"{path.name} is committed with outputs"


def _same_limit(measured: float, declared: float) -> bool:
    if math.isinf(declared) or declared == 0:
        return measured == declared
    return measured == pytest.approx(declared, rel=1e-3)


def test_test_equations(tmp_path):
    r = execute("test-equations", tmp_path)
    assert set(r) == set(inertia.INTEGRATORS)
    for name, m in r.items():
        integ = inertia.make_integrator(name)
        p = integ.properties
        assert abs(m["order"] - integ.order) < 0.15, name
        assert (m["constant_acceleration_error"] < 1e-9) == p.exact_constant_acceleration, name
        for key in ("stability_omega_h", "stability_Dh", "monotone_Dh"):
            assert _same_limit(m[key], getattr(p, key)), (name, key, m[key], getattr(p, key))
        kept = m["damping_per_period"]
        expected = {"none": abs(kept - 1) < 1e-9, "grows": kept > 1 + 1e-6, "slight": 0.9 < kept < 1 - 1e-6,
                    "strong": kept < 0.5}
        assert expected[p.damping], (name, p.damping, kept)


def test_stiffness(tmp_path):
    r = execute("stiffness", tmp_path)
    leap = r["limits"]["staggered_symplectic_euler"]
    assert leap["dt_spring"] == pytest.approx(2.0 / r["omega_max"])
    assert leap["dt_damping"] == pytest.approx(2.0 / r["damping_rate"])
    assert r["damping_over_spring"] > 2.0                      # the damping limit is the stricter one
    mixed = ("central_differencing", "staggered_implicit_explicit")
    for name in mixed:
        assert math.isinf(r["limits"][name]["dt_damping"])
        assert r["limits"][name]["dt_spring"] == pytest.approx(leap["dt_spring"])
    assert leap["dt_damping"] < r["dt"] < leap["dt_spring"]
    assert r["diverged"] == {"staggered_symplectic_euler": True, "symplectic_euler": True,
                             "central_differencing": False, "staggered_implicit_explicit": False}


def test_springs(tmp_path):
    r = execute("springs", tmp_path)
    z = r["zero_rest"]
    assert z["period"] == pytest.approx(2 * math.pi * math.sqrt(z["m"] / z["K"]), rel=1e-4)
    n = r["rest_length"]
    mu = n["m1"] * n["m2"] / (n["m1"] + n["m2"])
    assert n["period"] == pytest.approx(2 * math.pi * math.sqrt(mu * n["L"] / n["K"]), rel=1e-3)
    assert n["centre_drift"] < 1e-12
    rot = r["rotation"]
    assert rot["kept"]["along"] == pytest.approx(1.0, abs=1e-4)     # along-spring damping leaves rotation alone
    assert rot["kept"]["simple"] == pytest.approx(math.exp(-rot["D"] * rot["T"] / rot["mu"]), rel=1e-3)
    c = r["critical"]
    omega = math.sqrt(c["K"] / c["m"])
    for key, overshoot in c["overshoot"].items():
        zeta = float(key)
        if zeta < 1:
            assert overshoot == pytest.approx(math.exp(-zeta * math.pi / math.sqrt(1 - zeta * zeta)), rel=1e-2)
        else:
            assert overshoot < 1e-9
        rate = omega * (zeta if zeta <= 1 else zeta - math.sqrt(zeta * zeta - 1))
        assert c["decay_rate"][key] == pytest.approx(rate, rel=0.05), key
    assert max(c["decay_rate"], key=c["decay_rate"].get) == "1.0"   # critical damping is the fastest


def test_orbits(tmp_path):
    r = execute("orbits", tmp_path)
    short = r["short"]
    bounded = ("symplectic_euler", "staggered_symplectic_euler", "trapezoidal", "newmark", "central_differencing",
               "staggered_implicit_explicit", "implicit_compromise")
    for name in bounded:
        assert short[name]["periods"] == pytest.approx(20.0) and short[name]["max"] < 0.15, name
    assert short["forward_euler"]["final"] > 0.5
    assert short["rk4"]["max"] < 1e-3
    assert short["staggered_symplectic_euler"]["max"] < short["midpoint"]["max"] / 5
    for name, run in r["long"].items():                        # 1000 periods: the error does not grow
        assert run["periods"] == pytest.approx(1000.0)
        assert run["max_last_100"] < 1.01 * run["max_first_100"], name
    nb = r["nbody"]
    assert nb["bodies"] == 300
    assert nb["momentum_max"] < 1e-12 * nb["momentum_scale"]
    assert nb["energy_drift"] < 1e-3


def test_drag_wind(tmp_path):
    r = execute("drag-wind", tmp_path)
    assert r["max_error_v"] < 1e-4
    for c, v in zip(r["sections"], r["final_v"]):
        tau = r["m"] / (r["D"] * c)
        decay = 1 - math.exp(-r["T"] / tau)
        assert v[0] == pytest.approx(r["wind"][0] * decay, rel=1e-4)
        assert v[1] == pytest.approx(-r["g"] * tau * decay, rel=1e-4)
    drop = r["sheet_drop"]
    assert drop["face_on"] < 0.5 * drop["edge_on"] < 0.5 * drop["free_fall"]


def test_collisions(tmp_path):
    r = execute("collisions", tmp_path)
    b = r["bounce"]
    assert len(b["apex"]) >= 5
    for k, (apex, from_times) in enumerate(zip(b["apex"], b["from_times"]), start=1):
        assert apex == pytest.approx(b["eps"] ** (2 * k) * b["h0"], rel=1e-4)
        assert from_times == pytest.approx(b["eps"] ** (2 * k) * b["h0"], rel=1e-6)
    assert b["first_impact"] == pytest.approx(math.sqrt(2 * b["h0"] / G), rel=1e-9)
    f = r["friction"]
    for v, d in zip(f["speeds"], f["distances"]):
        assert d == pytest.approx(v * v / (2 * f["mu"] * G), rel=1e-3)
    s = r["slope"]
    for deg, d in zip(s["angles"], s["distances"]):
        th = math.radians(deg)
        if math.tan(th) <= s["mu_static"]:
            assert d < 1e-12, deg
        else:
            assert d == pytest.approx(0.5 * G * (math.sin(th) - s["mu"] * math.cos(th)) * s["T"] ** 2, rel=1e-3)
    rest = r["resting"]
    assert rest["collisions"] > 3 and rest["collisions_after_2s"] == 0
    assert rest["max_abs_y_after_2s"] < 1e-12 and rest["max_abs_vy_after_2s"] < 1e-12
    t = r["tunnelling"]
    slow = [v * t["dt"] < t["w"] / 2 for v in t["speeds"]]
    assert not any(t["passed"]["continuous"])
    assert not any(p for p, s_ in zip(t["passed"]["interference"], slow) if s_)
    assert t["passed"]["interference"][-1]                      # the fastest goes through the wall


def test_repulsion(tmp_path):
    r = execute("repulsion", tmp_path)
    for key, p in r["penalty"].items():
        K = float(key)
        assert p["centre_at_rest"] == pytest.approx(-G / K, rel=1e-2)
        assert p["deepest_from_1m"] == pytest.approx(-(G + math.sqrt(G * G + 2 * K * G)) / K, rel=2e-2)
    for key, p in r["linear"].items():
        assert p["rest"] == pytest.approx(float(key) - G / p["K"], abs=1e-5)
    stiff = r["stiff"]
    assert stiff["staggered_symplectic_euler 3e+06"]["energy_gain"] < 1.001
    assert stiff["staggered_symplectic_euler 6e+06"]["energy_gain"] > 2     # omega h > 2: thrown out
    assert stiff["backward_euler 6e+06"]["energy_gain"] < 1.001
    inv = r["inverse"]
    assert not any(run["diverged"] for run in inv.values())      # the law's tangent below y0/100: finite
    for v in ("2", "5"):
        assert inv[f"staggered_symplectic_euler {v}"]["lowest"] > 0
    leap = inv["staggered_symplectic_euler 20"]
    assert leap["lowest"] < 0 and leap["energy_gain"] > 100       # inside unseen, thrown out by the stiff tangent
    assert inv["backward_euler 20"]["lowest"] > 0                 # the implicit step stops it above the ground
    assert all(inv[f"backward_euler {v}"]["energy_gain"] <= 1.0 + 1e-12 for v in ("2", "5", "20"))
