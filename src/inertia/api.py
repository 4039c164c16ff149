"""The one-call Python API and the pieces the CLI shares with it."""
from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from ._version import __version__
from .errors import DivergenceError, InertiaError
from .output._atomic import atomic_path
from .scene import RUN_DEFAULTS, Scene, check_steps, load_scene
from .simulation import Simulation
from .solve import SOLVE_KEYS
from .system import State, System
from .trajectory import H5Recorder, MemoryRecorder, Trajectory


#: the pictures a run's folder can get, and the file each is drawn into
PICTURES = {"preview": "preview.png", "movie": "movie.mp4"}


def _settings(sim: Simulation, folder: str | os.PathLike | None = None) -> dict:
    """The run settings recorded in trajectory.h5 and summary.json; ``folder``, the scene's (Scene.folder),
    is where resume and branch look up its mesh paths and python force modules."""
    settings = {"integrator": sim.integrator.name, "integrator_params": sim.integrator.params, "dt": sim.dt,
                "duration": sim.duration, "fps": sim.fps, "inertia_version": __version__}
    return settings if folder is None else {**settings, "scene_folder": str(Path(folder).resolve())}


def _write_json(path: Path, data: dict) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n")


def simulate(scene: Scene, out: str | os.PathLike | None = None, progress: bool | None = None,
             preview: bool = True, checkpoint_every: int = 1):
    """Run a loaded Scene, streaming trajectory.h5 into ``out`` when it is given.

    The layer [``run``][inertia.api.run] is built on, for a caller that wants a diverged run's frames and
    summary rather than its error (the sweeps); ``inertia run``, ``resume`` and ``branch`` share its code.

    Args:
        scene: the Scene (``inertia.load_scene``).
        out: output folder: trajectory.h5 (with a checkpoint for [``resume``][inertia.api.resume] every
            ``checkpoint_every`` frames and at the last; 0: none), summary.json and, with ``preview``, preview.png.
            None: in memory.
        progress: show a progress bar (None: when the output is a terminal).
        preview: write preview.png into ``out``.
        checkpoint_every: frames between checkpoints (0: none).

    Returns:
        (Trajectory, summary dict, DivergenceError or None): a run that blew up returns its frames so far and
        the error instead of raising it.
    """
    return _execute(scene, out, progress, _preview(preview), checkpoint_every=checkpoint_every)


def _execute(scene: Scene, out, progress, pictures=(), *, worker=None, checkpoint=None, source=None,
             checkpoint_every: int = 1, state=None):
    """Run ``scene`` (from ``state`` when given, or with ``checkpoint`` on from that checkpoint of the file
    ``source``) and with ``out`` write its outputs there, ``pictures`` included: what simulate, resume, branch
    and ``inertia run`` do.

    Args:
        pictures: what to draw into ``out``, in this order: "preview" (preview.png), "movie" (movie.mp4; not
            of a diverged run).
        worker: the DrawingWorker that draws them (``inertia run`` starts one before loading the scene; its
            caller stops it); None: this process draws them.

    Returns:
        (Trajectory, summary dict, DivergenceError or None), as simulate.
    """
    run = scene.run
    sim = Simulation(scene.system, run["integrator"], run["dt"], run["duration"], run["fps"],
                     solve={k: run[k] for k in SOLVE_KEYS if k in run}, safety=run.get("safety", 0.5))
    settings = _settings(sim, scene.folder)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        recorder = H5Recorder(out / "trajectory.h5", scene.system, scene.data, settings,
                              checkpoint_every=checkpoint_every, resume=checkpoint, source=source)
    else:
        recorder = MemoryRecorder(scene.system, scene.data, settings)
    failure = None
    start = time.perf_counter()
    try:
        result = sim.run(recorder, progress=progress, state=state, resume=checkpoint)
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
    if checkpoint is not None:
        summary["resumed_at"] = checkpoint.state.t
    traj.summary = summary
    if out is not None:
        _write_json(out / "summary.json", summary)
        _draw(traj, out, [name for name in pictures if name != "movie" or failure is None], worker, progress)
    return traj, summary, failure


def _preview(wanted: bool) -> tuple:
    """The pictures of simulate, resume and branch: preview.png where ``wanted``."""
    return ("preview",) if wanted else ()


def _draw(traj: Trajectory, out: Path, pictures, worker, progress) -> None:
    """Draw a run's ``pictures`` ("preview", "movie") into the folder ``out`` by ``worker`` (None: here), and
    wait for them; the first picture's error is raised once every one has ended."""
    if not pictures:
        return
    from .output._worker import DrawingWorker
    from .output.preview import run_title
    drawing = worker if worker is not None else DrawingWorker(process=False)
    for name in pictures:
        if name == "preview":
            drawing.submit("preview", traj, out / PICTURES[name], title=run_title(traj.summary))
        else:
            drawing.submit("movie", traj, out / PICTURES[name], progress=progress)
    drawing.results()


def _source(path: Path) -> Path:
    """The trajectory file a folder holds (an unfinished run's .part first), or the file itself."""
    if not path.exists():
        raise InertiaError(f"{path}: no such folder or file, so no trajectory.h5 to resume")
    candidates = [path] if path.is_file() else [path / "trajectory.h5.part", path / "trajectory.h5"]
    source = next((c for c in candidates if c.is_file()), None)
    if source is None:
        raise InertiaError(f"{path}: no trajectory.h5 or trajectory.h5.part to resume")
    return source


def branch(path, at: float, changes: dict, out, until: float | None = None, *, progress: bool = False,
           preview: bool = True, allow_python: bool = False) -> Trajectory:
    """A variation of a recorded run from one of its frames, written into the folder ``out``.

    The run's scene with ``changes``, started from the recorded frame at time ``at`` (its x and v; the method
    starts afresh there). A run saved from ``inertia live`` branches with the scene and the method as they were
    at ``at`` (its settings' ``segments`` and ``changes``: inertia.liveapp.history).

    Args:
        path: the recorded run's folder or trajectory file.
        at: the time of the frame to start from, s (must be a recorded frame time).
        changes: scene key path -> value, spelt as ``inertia sweep --set`` spells them
            (``{"forces[1].D": 0.5}``).
        out: the branch's output folder.
        until: the time to run to, s (default the run's duration).
        progress: show a progress bar.
        preview: write preview.png.
        allow_python: let the scene's ``type = "python"`` forces import their module.

    Returns:
        The branch's Trajectory, from ``at`` on.
    """
    import copy

    from .sweeps.grid import set_key
    source = _source(Path(path))
    if Path(out).resolve() == source.parent.resolve():
        raise InertiaError(f"-o {out}: the branch's outputs would replace the run it branches from; name "
                           f"another folder")
    traj = Trajectory.read(source)
    if not traj.scene:
        raise InertiaError(f"{source}: a run of a System built in Python: it holds no scene to branch from")
    frame = int(np.argmin(np.abs(traj.t - at)))
    if not (np.isfinite(at) and abs(traj.t[frame] - at) <= 1e-9 * max(1.0, abs(at))):
        raise InertiaError(f"{source}: no frame at t = {at:g} s (the nearest is at t = {traj.t[frame]:g} s)")
    data = copy.deepcopy(traj.scene)
    settings = traj.settings
    t0 = float(traj.t[frame])
    # a live run's scene is saved as tuned at its end: undo the page's later changes, take the method then in force
    for change in reversed(settings.get("changes", [])):
        if change["t"] > t0:
            set_key(data, change["key"], copy.deepcopy(change["before"]))
    method = max((s for s in settings.get("segments", []) if s["t_start"] <= t0), key=lambda s: s["t_start"],
                 default=settings)
    data.setdefault("run", {}).update({"integrator": {"name": method["integrator"], **method["integrator_params"]},
                                       "dt": method["dt"], "fps": settings["fps"]})
    for key, value in changes.items():
        set_key(data, key, value)
    duration = settings["duration"] if until is None else float(until)
    if not duration > traj.t[frame]:
        raise InertiaError(f"--until: the branch starts at t = {traj.t[frame]:g} s and must run past it")
    scene = load_scene(data, {"duration": duration}, allow_python=allow_python, folder=settings.get("scene_folder"))
    if (scene.system.n, scene.system.dim) != traj.x.shape[1:]:
        raise InertiaError(f"{source}: the branch's scene has {scene.system.n} particles in {scene.system.dim}-D, "
                           f"the frame at t = {t0:g} s has {traj.x.shape[1]} in {traj.x.shape[2]}-D; a branch "
                           f"starts from that frame's x and v")
    start = State(float(traj.t[frame]), traj.x[frame].copy(), traj.v[frame].copy())
    result, _, failure = _execute(scene, Path(out), progress, _preview(preview), state=start)
    if failure is not None:
        raise failure
    return result


def resume(path, until: float | None = None, *, progress: bool = False, preview: bool = True,
           allow_python: bool = False) -> Trajectory:
    """Continue a run from its last checkpoint, bit for bit as if it had not stopped.

    Writes the folder's outputs as ``run`` does.

    Args:
        path: the run's output folder (an interrupted or killed run continues from trajectory.h5.part, a
            finished one from trajectory.h5) or one of those files.
        until: the time to run to, s (default the run's duration).
        progress: show a progress bar.
        preview: write preview.png.
        allow_python: let the scene's ``type = "python"`` forces import their module.

    Returns:
        The whole run's Trajectory.

    Raises:
        InertiaError: there is nothing to continue (no checkpoint, another inertia version, already complete).
    """
    import h5py

    from .checkpoint import CHECKPOINT_VERSION, latest, older_layouts
    from .trajectory_read import FORMAT, VERSION
    path = Path(path)
    source = _source(path)
    folder = source.parent
    try:
        with h5py.File(source, "r") as f:
            if f.attrs.get("format") != FORMAT or f.attrs.get("version") != VERSION:
                raise InertiaError(f"{source}: not an inertia trajectory of format version {VERSION}")
            data, settings = json.loads(f.attrs["scene"]), json.loads(f.attrs["settings"])
            checkpoint, older = latest(f), older_layouts(f)
    except OSError as exc:
        raise InertiaError(f"{source}: not a readable HDF5 file ({exc})") from None
    if not data:
        raise InertiaError(f"{source}: a run of a System built in Python: it holds no scene to resume from")
    if checkpoint is None and older:
        raise InertiaError(f"{source}: its checkpoints are of layout {older[-1]}, which this inertia does not read "
                           f"(it writes layout {CHECKPOINT_VERSION}); run the scene again")
    if checkpoint is None:
        raise InertiaError(f"{source}: it holds no complete checkpoint to resume from")
    if settings.get("inertia_version") != __version__:
        raise InertiaError(f"{source} was written by inertia {settings.get('inertia_version')}, this is "
                           f"{__version__}: a resumed run would not repeat it bit for bit")
    duration = settings["duration"] if until is None else float(until)
    if not duration > checkpoint.state.t:
        raise InertiaError(f"{source}: the run is complete at t = {checkpoint.state.t:g} s; give a later time "
                           f"to run until (--until)")
    spec = {"name": settings["integrator"], **settings["integrator_params"]}
    scene = load_scene(data, {"integrator": spec, "dt": settings["dt"], "duration": duration,
                              "fps": settings["fps"]}, allow_python=allow_python,
                       folder=settings.get("scene_folder"))
    traj, _, failure = _execute(scene, folder, progress, _preview(preview), checkpoint=checkpoint,
                                source=source)
    if failure is not None:
        raise failure
    return traj


def run(scene, out=None, *, integrator=None, dt=None, duration=None, fps=None, progress: bool = False,
        allow_python: bool = False) -> Trajectory:
    """Run a scene, or a System built in Python, and return its Trajectory; with ``out`` a folder, also write
    its outputs there.

    The run is [``Simulation``][inertia.simulation.Simulation]'s: steps of at most ``dt`` landing on the frame
    times k / fps, the contact stage of the system's colliders after each step.

    Args:
        scene: a TOML path, a built-in scene name (``inertia.builtin_scenes()``), a dict with the TOML keys, or
            a System with its forces and colliders (``System.add_collider``; finalized here if it is not yet),
            run as a scene whose ``[run]`` table is the keywords below (the scene defaults for those not given).
        out: output folder for trajectory.h5, summary.json and preview.png (None: keep the frames in memory).
            A System's trajectory.h5 holds no scene to rebuild it from: it cannot be resumed or branched.
        integrator: override ``[run] integrator``: a name, a dict ``{"name": ..., **parameters}`` or (for a
            System) an Integrator.
        dt: override ``[run] dt``, the step in s, or ``"auto"``.
        duration: override ``[run] duration``, s.
        fps: override ``[run] fps``, recorded frames per second.
        progress: show a progress bar.
        allow_python: let the scene's ``type = "python"`` forces import their module (see load_scene).

    Returns:
        The Trajectory: ``t`` (F,), ``x`` and ``v`` (F, N, dim) arrays, energies, the contacts, and in
        ``summary`` the keys of summary.json: the steps and what they cost (force evaluations, solves,
        halvings, contacts).

    Raises:
        SceneError: bad input (the message names the file, the key and, where it can, the line).
        DivergenceError: the run blew up (its ``result`` holds the state it reached).

    Example:
        ```python
        traj = inertia.run("rope", duration=0.5)
        traj.x.shape          # (16, 30, 2): frames, particles, dim

        from inertia.colliders import Plane
        s = inertia.System(dim=2)
        s.add_particles([[0.0, 1.0]], mass=1.0)
        s.add_force(inertia.Gravity([0.0, -9.81]))
        s.add_collider(Plane([0.0, 0.0], [0.0, 1.0], restitution=0.5))
        traj = inertia.run(s, integrator="rk4", dt=1e-3, duration=2.0, fps=100)
        traj.x[:, 0, 1].max()     # 1.0 m, then bounces of 0.25 m, 0.0625 m, ...
        ```
    """
    overrides = {"integrator": integrator, "dt": dt, "duration": duration, "fps": fps}
    if isinstance(scene, System):
        # a System is its own scene: no data to record or rebuild it from, the run settings given or the defaults
        given = {key: value for key, value in overrides.items() if value is not None}
        loaded, every = Scene("system", {}, scene, {**RUN_DEFAULTS, **given}), 0
        check_steps(loaded.run)
    else:
        loaded, every = load_scene(scene, overrides, allow_python=allow_python), 1
    traj, _, failure = simulate(loaded, out, progress=progress, preview=out is not None, checkpoint_every=every)
    if failure is not None:
        raise failure
    return traj
