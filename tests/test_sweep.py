"""inertia sweep on a real Dask LocalCluster of two worker processes, on a ProcessPoolExecutor, and on a
scheduler and two workers started here as `dask scheduler` / `dask worker` processes."""
from __future__ import annotations

import copy
import json
import os
import socket
import subprocess
import sys
import time
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import nullcontext
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")
pytest.importorskip("pandas")

import inertia  # noqa: E402
from inertia.cli import main  # noqa: E402
from inertia.errors import SceneError  # noqa: E402
from inertia.sweeps import report  # noqa: E402
from inertia.sweeps.cell import ONE_THREAD, cell_task  # noqa: E402
from inertia.sweeps.engine import local_cluster  # noqa: E402
from inertia.sweeps.grid import cells, set_key  # noqa: E402

SCENE = {"name": "tiny", "dim": 2, "run": {"dt": 1e-3, "duration": 0.1, "fps": 20},
         "chain": [{"name": "r", "start": [0.0, 1.0], "end": [0.5, 1.0], "count": 6, "mass": 0.1,
                    "stiffness": 100.0, "pinned": [0]}],
         "forces": [{"type": "gravity"}],
         "colliders": [{"type": "plane", "point": [0.0, 0.0], "normal": [0.0, 1.0]}]}
AXES = {"chain[0].stiffness": [100.0, 400.0], "integrator": ["rk4", "implicit_euler", "symplectic_euler"]}


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    # warmed up by one frame of the first cell of AXES: the grid test's cells then run on warm workers
    first = cells(SCENE, "tiny", None, AXES)[0]
    with local_cluster(2, warm=cell_task(first, "tiny", None, tmp_path_factory.mktemp("warm"))) as client:
        yield client


def _scene_file(folder: Path, stiffness: float = 100.0, force: str = "") -> Path:
    """SCENE without its collider as a TOML file (inline tables), with one more force table ``force``."""
    path = folder / "tiny.toml"
    path.write_text('name = "tiny"\ndim = 2\nrun = { dt = 1e-3, duration = 0.1, fps = 20 }\n'
                    f'chain = [{{ name = "r", start = [0.0, 1.0], end = [0.5, 1.0], count = 6, mass = 0.1, '
                    f'stiffness = {stiffness}, pinned = [0] }}]\n'
                    f'forces = [{{ type = "gravity" }}{", " + force if force else ""}]\n')
    return path


def test_a_grid_of_six_cells_equals_six_separate_runs_bit_for_bit(cluster, tmp_path):
    df = inertia.sweep(SCENE, AXES, out=tmp_path, client=cluster, keep_trajectories=True)
    assert len(df) == 6 and set(df["status"]) == {"ok"}
    assert sorted(zip(df["chain[0].stiffness"], df["integrator"])) == \
        sorted((k, i) for k in AXES["chain[0].stiffness"] for i in AXES["integrator"])
    assert len(set(df["worker_pid"])) == 2  # both worker processes ran cells
    for row in df.to_dict("records"):
        data = copy.deepcopy(SCENE)
        set_key(data, "chain[0].stiffness", row["chain[0].stiffness"])
        alone = inertia.run(data, integrator=row["integrator"])
        kept = inertia.read_trajectory(tmp_path / "runs" / row["cell"] / "trajectory.h5")
        assert np.array_equal(kept.x[-1], alone.x[-1])
        assert row["steps"] == alone.summary["steps"]
        assert row["force_evaluations"] == alone.summary["force_evaluations"]
        assert row["contact_collisions"] == alone.summary["contact"]["collisions"]
        assert row["energy_final"] == alone.summary["energy_final"]
        assert row["min_distance_0"] == pytest.approx(float(alone.x[:, :, 1].min()), abs=1e-12)
        assert np.isfinite(row["max_strain"]) and row["max_strain"] > 0
    assert (tmp_path / "sweep.csv").read_text().count("\n") == 7
    assert "plotly" in (tmp_path / "sweep.html").read_text()[:200000].lower()
    # the contact sheet: the first axis down, the second across, one tile of report.TILE pixels per cell
    from PIL import Image
    with Image.open(tmp_path / "contact-sheet.png") as image:
        assert image.size == (3 * report.TILE[0], 2 * report.TILE[1])
    assert report.sheet_shape(6, AXES, False) == (2, 3)


class _Refuses(Executor):
    def submit(self, fn, *args, **kwargs):  # pragma: no cover - a rerun of a finished sweep submits nothing
        raise AssertionError("a finished cell was submitted again")


def test_a_process_pool_runs_a_sweep_and_a_rerun_skips_the_finished_cells(tmp_path):
    axes = {"integrator": ["rk4", "symplectic_euler"], "dt": [1e-3, 2e-3]}
    with ProcessPoolExecutor(2) as pool:
        first = inertia.sweep(SCENE, axes, out=tmp_path, client=pool, outputs=("csv",))
    assert len(first) == 4 and set(first["status"]) == {"ok"}
    again = inertia.sweep(SCENE, axes, out=tmp_path, client=_Refuses(), outputs=("csv",))
    assert list(again["cell"]) == list(first["cell"])
    assert list(again["steps"]) == list(first["steps"])
    zipped = inertia.sweep(SCENE, axes, out=tmp_path, client=_Refuses(), zip=True, outputs=("csv",))
    assert len(zipped) == 2  # (rk4, 1e-3) and (symplectic_euler, 2e-3): both done already


@pytest.mark.parametrize("item, words", [("chain[3].stiffness=1,2", "chain[3]: no such item"),
                                         ("chain[0].stiffness=100,-5", "chain[0].stiffness=-5"),
                                         ("chain[0].stifness=1", "chain[0].stifness: unknown key")])
def test_a_bad_cell_is_exit_2_before_anything_runs(tmp_path, capsys, item, words):
    out = tmp_path / "out"
    code = main(["sweep", str(_scene_file(tmp_path)), "--set", item, "--integrator", "rk4", "-o", str(out)])
    assert code == 2
    assert words in capsys.readouterr().err
    assert not out.exists()


def test_axis_values_may_be_toml_arrays_and_tables_and_integrators_take_parameters(tmp_path):
    """The axes' commas inside [...], {...} and strings belong to one value, and --integrator takes
    NAME:KEY=VALUE,... as `inertia run` does (a piece with = and no : is the previous integrator's):
    each cell is the run of its scene."""
    out = tmp_path / "out"
    assert main(["sweep", str(_scene_file(tmp_path)), "--integrator", "rk4,newmark:beta=0.3,gamma=0.6",
                 "--set", "forces[0].g=[0.0, -9.81],[0.0, -1.0]", "--zip", "-o", str(out), "--workers", "1",
                 "-q"]) == 0
    import pandas
    rows = pandas.read_csv(out / "sweep.csv")
    assert list(rows["status"]) == ["ok", "ok"]
    for row, integrator, g in zip(rows.itertuples(), ["rk4", {"name": "newmark", "beta": 0.3, "gamma": 0.6}],
                                  [-9.81, -1.0]):
        scene = {**SCENE, "run": {**SCENE["run"], "integrator": integrator}, "forces": [{"type": "gravity",
                                                                                        "g": [0.0, g]}]}
        del scene["colliders"]
        alone = inertia.run(scene)
        assert row.energy_final == alone.summary["energy_final"] and row.steps == alone.summary["steps"]


def test_the_dt_option_is_the_run_dt_axis_and_the_table_keeps_the_step_each_cell_took(tmp_path):
    """--dt is the axis run.dt, so it replaces a sweep file's run.dt (two axes of one key had run both) and
    the metric dt, the step the run took, keeps its column (the axis value "auto" had taken it)."""
    _scene_file(tmp_path)
    (tmp_path / "wedge.toml").write_text('[sweep]\nscene = "tiny.toml"\noutputs = ["csv"]\n'
                                         '[sweep.axes]\n"run.dt" = [1e-3, 5e-4]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(tmp_path / "wedge.toml"), "--dt", "auto,1e-3", "-o", str(out), "--workers", "1",
                 "-q"]) == 0
    import pandas
    rows = pandas.read_csv(out / "sweep.csv")
    assert list(rows["run.dt"]) == ["auto", "0.001"]
    assert rows["dt"][0] == inertia.run(tmp_path / "tiny.toml", dt="auto").summary["dt"] and rows["dt"][1] == 1e-3


@pytest.mark.parametrize("command", ["sweep", "compare"])
@pytest.mark.parametrize("option, value, words", [("--workers", "0", "--workers: must be a whole number >= 1"),
                                                   ("--workers", "-2", "--workers: must be a whole number >= 1"),
                                                   ("--scheduler", "nonsense", "--scheduler: cannot reach")])
def test_a_bad_cluster_option_is_exit_2(command, option, value, words, tmp_path, capsys):
    """--workers -2 had left the sweep waiting for ever (0 silently meant the default), and a scheduler address
    without a port raised distributed's ValueError."""
    axes = ["--set", "run.duration=0.05"] if command == "sweep" else []
    with pytest.raises(SystemExit) if option == "--workers" else nullcontext() as exit_:
        code = main([command, str(_scene_file(tmp_path)), *axes, "-o", str(tmp_path / "out"), option, value,
                     "-q"])
    assert (exit_.value.code if option == "--workers" else code) == 2
    assert words in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_a_bad_value_in_the_api_is_a_scene_error(tmp_path):
    with pytest.raises(SceneError, match="run.dt"):
        inertia.sweep(SCENE, {"dt": [1e-3, -1.0]}, out=tmp_path, client=_Refuses())


def test_a_killed_workers_cell_is_retried_and_a_diverged_cell_is_data(cluster, tmp_path):
    # a python force (loaded from the scene's folder) that ends its own worker process the first time
    (tmp_path / "killer.py").write_text(
        "import os\nfrom pathlib import Path\nimport inertia\n"
        "class Killer(inertia.Force):\n"
        "    def __init__(self, marker):\n"
        "        self.marker = Path(marker)\n"
        "    def add_forces(self, x, v, t, out):\n"
        "        if not self.marker.exists():\n"
        "            self.marker.write_text(str(os.getpid()))\n"
        "            os._exit(1)\n")
    marker = tmp_path / "died"
    killer = f'{{ type = "python", class = "killer:Killer", params = {{ marker = "{marker}" }} }}'
    scene = _scene_file(tmp_path, 1e4, killer)
    out = tmp_path / "out"
    df = inertia.sweep(scene, {"integrator": ["rk4", "symplectic_euler"], "dt": [1e-4, 0.01]}, out=out,
                       allow_python=True, client=cluster, outputs=("csv", "contact-sheet"))
    assert marker.exists()  # one worker died ...
    assert len(df) == 4 and "failed" not in set(df["status"])  # ... and its cell ran again elsewhere
    assert set(df["status"]) == {"ok", "diverged"}  # dt = 0.01 blows up: data too
    assert (out / "contact-sheet.png").is_file()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_sweep_runs_on_a_dask_scheduler_and_workers_started_by_hand(tmp_path):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, **ONE_THREAD,
           "PYTHONPATH": os.pathsep.join([str(Path(inertia.__file__).parents[1]), os.environ.get("PYTHONPATH", "")])}
    dask = [sys.executable, "-m", "dask"]
    procs = [subprocess.Popen(dask + ["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path)]
    try:
        time.sleep(1.0)
        procs += [subprocess.Popen(dask + ["worker", address, "--nthreads", "1", "--nworkers", "1",
                                           "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL, cwd=tmp_path) for _ in range(2)]
        from distributed import Client
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        out = tmp_path / "out"
        code = main(["sweep", str(_scene_file(tmp_path)), "--set", "chain[0].stiffness=100,200",
                     "--integrator", "rk4,symplectic_euler", "-o", str(out), "--scheduler", address, "-q"])
        assert code == 0
        rows = (out / "sweep.csv").read_text().splitlines()
        assert len(rows) == 5 and all(",ok," in r for r in rows[1:])
        assert len({json.loads((p / "row.json").read_text())["worker_pid"] for p in (out / "runs").iterdir()}) >= 1
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs[::-1]:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_a_sweep_file_names_the_scene_axes_and_outputs(tmp_path, capfd):
    _scene_file(tmp_path)
    (tmp_path / "wedge.toml").write_text('[sweep]\nscene = "tiny.toml"\noutput = "out"\nworkers = 2\n'
                                         'outputs = ["csv"]\n[sweep.axes]\n"run.dt" = [1e-3, 5e-4]\n')
    os.chdir(tmp_path)
    assert main(["sweep", "wedge.toml", "-q"]) == 0
    assert (tmp_path / "out" / "sweep.csv").read_text().count("\n") == 3
    assert not (tmp_path / "out" / "contact-sheet.png").exists()
    assert len(list((tmp_path / "out" / "runs").iterdir())) == 2  # the workers' warm-up left nothing there
    # the embedded cluster started, warmed up and closed without a log line (its workers' stderr included)
    assert capfd.readouterr().err == ""


def test_compare_runs_every_integrator_and_solver_variant_and_prints_the_table(tmp_path, capsys):
    from inertia.integrators import INTEGRATORS
    out = tmp_path / "cmp"
    assert main(["compare", str(_scene_file(tmp_path, 300.0)), "-o", str(out), "--workers", "2", "-q"]) == 0
    table = capsys.readouterr().out
    import pandas as pd
    df = pd.read_csv(out / "compare.csv")
    assert set(df["run.integrator"]) == set(INTEGRATORS)
    assert {"backward_euler (newton, 1 iteration)", "backward_euler (local/global)"} <= set(df["variant"])
    assert set(df["dt"]) > {1e-3}  # the scene's step and the advised ones
    assert not df.loc[df["run.integrator"] == "forward_euler", "stable"].any()  # undamped springs: never stable
    assert "damping: energy lost beyond the reference run (rk4" in table
    assert (out / "contact-sheet.png").is_file()


def test_compare_prints_its_table_when_a_variant_fails(tmp_path, capsys):
    """local/global refuses point gravity: those cells fail, so the steps column holds NaN (floats); the table
    prints their numbers blank and the others' steps as whole numbers (format "d" of a float had raised)."""
    scene = tmp_path / "orbit.toml"
    scene.write_text('name = "orbit"\nrun = { dt = 0.01, duration = 0.1, fps = 10 }\n[[particles]]\nname = "p"\n'
                     'x = [[1.0, 0.0, 0.0]]\nv = [[0.0, 1.0, 0.0]]\nmass = 1.0\n'
                     '[[forces]]\ntype = "point_gravity"\ncenter = [0.0, 0.0, 0.0]\nGM = 1.0\n')
    assert main(["compare", str(scene), "-o", str(tmp_path / "cmp"), "--workers", "1", "-q"]) == 0
    lines = capsys.readouterr().out.splitlines()
    failed = [line for line in lines if line.startswith("backward_euler (local/global)")]
    assert failed and all(line.split()[2:3] == ["NO"] and len(line.split()) == 4 for line in failed)  # + wall s
    assert next(line for line in lines if line.startswith("rk4 ")).split()[4] == "10"


def test_zipped_axes_need_as_many_values_each(tmp_path):
    with pytest.raises(SceneError, match="--zip pairs the axes"):
        inertia.sweep(SCENE, {"integrator": ["rk4", "symplectic_euler"], "dt": [1e-3]}, out=tmp_path, zip=True,
                      client=_Refuses())


def test_without_the_sweep_extra_the_message_names_the_pip_command(monkeypatch, capsys, tmp_path):
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pandas" else real(name, *a))
    with pytest.raises(inertia.InertiaError, match=r"pip install 'inertia\[sweep\]'"):
        inertia.sweep("rope", {"dt": [1e-3]}, out=tmp_path)
    assert main(["sweep", "rope", "--dt", "0.001", "-o", str(tmp_path / "cli")]) == 2
    assert "pip install 'inertia[sweep]'" in capsys.readouterr().err
