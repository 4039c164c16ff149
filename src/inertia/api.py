"""The one-call Python API and the pieces the CLI shares with it."""
from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

from ._version import __version__
from .errors import DivergenceError
from .output._atomic import atomic_path
from .scene import Scene, load_scene
from .simulation import Simulation
from .solve import SOLVE_KEYS
from .trajectory import H5Recorder, MemoryRecorder, Trajectory


def _settings(scene: Scene, sim: Simulation) -> dict:
    return {"integrator": sim.integrator.name, "integrator_params": sim.integrator.params, "dt": sim.dt,
            "duration": sim.duration, "fps": sim.fps, "inertia_version": __version__}


def _write_json(path: Path, data: dict) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n")


def simulate(scene: Scene, out: str | os.PathLike | None = None, progress: bool | None = None,
             preview: bool = True):
    """Run a loaded Scene. With ``out`` a folder, stream trajectory.h5 there and write summary.json (and
    preview.png). Returns (Trajectory, summary dict, DivergenceError or None)."""
    run = scene.run
    sim = Simulation(scene.system, run["integrator"], run["dt"], run["duration"], run["fps"],
                     solve={k: run[k] for k in SOLVE_KEYS if k in run}, safety=run.get("safety", 0.5))
    settings = _settings(scene, sim)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        recorder = H5Recorder(out / "trajectory.h5", scene.system, scene.data, settings)
    else:
        recorder = MemoryRecorder(scene.system, scene.data, settings)
    failure = None
    start = time.perf_counter()
    try:
        result = sim.run(recorder, progress=progress)
    except DivergenceError as exc:
        failure = exc
        result = exc.result
    except BaseException:  # interrupted or crashed: the outputs the user already had stay as they were
        recorder.discard()
        raise
    recorder.finish()
    wall = time.perf_counter() - start
    traj = recorder.trajectory()
    summary = {
        "scene": scene.name, "integrator": sim.integrator.name, "dt": sim.dt, "duration": sim.duration,
        "fps": sim.fps, "particles": scene.system.n, "frames": traj.frames, "steps": result.steps,
        "wall_s": wall, "diverged": failure is not None, "divergence": None if failure is None else str(failure),
        **result.statistics(),
        "energy_initial": float(traj.energy[0]), "energy_final": float(traj.energy[-1]),
        "platform": platform.platform(),
    }
    traj.summary = summary
    if out is not None:
        _write_json(out / "summary.json", summary)
        if preview:
            from .output.preview import write_preview
            write_preview(traj, out / "preview.png", title=f"{scene.name} ({sim.integrator.name})")
    return traj, summary, failure


def run(scene, out=None, *, integrator=None, dt=None, duration=None, fps=None, progress: bool = False,
        allow_python: bool = False) -> Trajectory:
    """Run a scene (a TOML path, a built-in scene name, or a dict with the TOML keys) and return its
    Trajectory (``t``, ``x``, ``v`` arrays). Raises SceneError on bad input, DivergenceError if it blew up.
    ``allow_python=True`` lets the scene's ``type = "python"`` forces import their module (see load_scene)."""
    loaded = load_scene(scene, {"integrator": integrator, "dt": dt, "duration": duration, "fps": fps},
                        allow_python=allow_python)
    traj, _, failure = simulate(loaded, out, progress=progress, preview=out is not None)
    if failure is not None:
        raise failure
    return traj
