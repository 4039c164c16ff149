"""The integrator lab and the step advisor from the command line."""
import json

import pytest

import inertia
from inertia import analysis
from inertia.cli import main


def test_analyze_all_reproduces_the_declared_properties(tmp_path, capsys):
    assert main(["analyze", "--all", "-o", str(tmp_path), "--no-plots"]) == 0
    rows = json.loads((tmp_path / "analysis.json").read_text())
    assert len(rows) == len(inertia.INTEGRATORS)
    for row in rows:
        declared = row["declared"]
        for key in ("stability_omega_h", "stability_Dh", "monotone_Dh"):
            measured, expected = float(row[key]), float(declared[key])
            if expected in (0.0, float("inf")):
                assert measured == expected, (row["integrator"], key)
            else:
                assert abs(measured - expected) <= 0.01 * expected, (row["integrator"], key, measured)
        assert abs(row["order"] - declared["order"]) < 0.1
    out = capsys.readouterr().out
    assert "staggered_implicit_explicit" in out and "always" in out


def test_analyze_newmark_parameters_and_plots(tmp_path, capsys):
    assert main(["analyze", "newmark", "--beta", "0.1666666667", "--gamma", "0.5", "-o", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "3.46" in out  # omega h limit sqrt(12) of the linear-acceleration method
    pngs = list(tmp_path.glob("*.png"))
    assert len(pngs) == 1 and pngs[0].stat().st_size > 20_000


def test_analyze_bad_input():
    assert main(["analyze", "no_such_method"]) == 2
    assert main(["analyze", "rk4", "--beta", "0.2"]) == 2
    assert main(["analyze"]) == 2


def test_analyze_refuses_a_parameter_given_twice_and_a_name_with_all(tmp_path, capsys):
    """The option had silently won over NAME:KEY=VALUE, and --all had silently dropped the name."""
    assert main(["analyze", "newmark:beta=0.3", "--beta", "0.2", "--no-plots", "-o", str(tmp_path)]) == 2
    assert "beta is given twice" in capsys.readouterr().err
    assert main(["analyze", "newmark", "--all", "--no-plots", "-o", str(tmp_path)]) == 2
    assert "not both" in capsys.readouterr().err and list(tmp_path.iterdir()) == []


def test_drag_factor_shows_sign_flips():
    assert analysis.drag_factor("symplectic_euler", 1.5) == pytest.approx(-0.5)
    assert analysis.drag_factor("staggered_implicit_explicit", 50.0) == pytest.approx(1 / 51)
    assert analysis.drag_factor("trapezoidal", 4.0) == pytest.approx((1 - 2) / (1 + 2))


def test_advise_prints_every_integrator_with_limits_from_lanczos(capsys):
    assert main(["advise", "rope"]) == 0
    out = capsys.readouterr().out
    for name in inertia.INTEGRATORS:
        assert name in out
    sc = inertia.load_scene("rope")
    from inertia.stability import eigen_rates
    omega, rate = eigen_rates(sc.system)
    import numpy as np
    import scipy.linalg
    J = sc.system.jacobians(sc.system.x0, sc.system.v0, 0.0)
    free = np.repeat(sc.system.free, 2)
    K = -J[0].toarray()[np.ix_(free, free)]
    m = np.repeat(sc.system.mass[sc.system.free], 2)
    w2 = scipy.linalg.eigvalsh(K, np.diag(m)).max()
    assert omega == pytest.approx(np.sqrt(w2), rel=1e-5)
    assert f"{2 / omega:.3g}" in out  # symplectic Euler's omega h <= 2


def test_dt_auto_runs_at_a_stable_step():
    scene = {"dim": 2, "run": {"integrator": "symplectic_euler", "dt": "auto", "duration": 0.5, "fps": 10},
             "chain": [{"name": "r", "start": [0, 0], "end": [1, 0], "count": 10, "mass": 0.1,
                        "stiffness": 1000.0, "pinned": [0]}], "forces": [{"type": "gravity"}]}
    traj = inertia.run(scene)
    assert traj.frames == 6
    with pytest.raises(inertia.SceneError, match="unstable on this scene's springs"):
        inertia.run({**scene, "run": {**scene["run"], "integrator": "forward_euler"}})


def test_the_lanczos_estimates_repeat_bit_for_bit():
    """eigsh starts from a fixed vector: the estimates behind dt = "auto" and advise repeat exactly."""
    from inertia.benchmarks import hang_scene
    from inertia.stability import eigen_rates
    s = hang_scene(10).system
    first = eigen_rates(s)
    assert all(eigen_rates(s) == first for _ in range(3))
