"""The trajectory store: the frames of a run, the recorders the simulation loop writes them through (in
memory, or streamed to HDF5 as they are produced); ``inertia.trajectory_read`` reads the file back.

Layout of ``trajectory.h5``: datasets ``t`` (F,), ``x`` (F, N, dim), ``v`` (F, N, dim), ``energy/kinetic``,
``energy/potential`` (F,); ``particles/mass``, ``particles/pinned``, ``topology/springs`` (S, 2),
``topology/faces`` (Q, 4; the drawn quads) and ``groups/<name>`` (indices); with colliders, ``contacts/`` (one
row per event: ``particle``, ``collider``, ``time``, ``normal``, ``impulse``, ``kind`` 0 collision / 1 contact /
2 interference; ``frame_start`` (F + 1,) gives frame k's rows, the collisions since the previous frame and the
contacts of its last step) and the attribute ``colliders`` (their descriptions, JSON); attributes ``scene``
(the resolved scene, JSON), ``settings`` (run settings, JSON), ``format`` and ``version``.

The file is streamed to ``trajectory.h5.part`` (each frame flushed) and replaces ``trajectory.h5`` only when
the run completed or diverged; an interrupted or crashed run removes the ``.part`` and leaves the trajectory
the user already had untouched.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from .errors import InertiaError
from .events import Events
from .output._atomic import atomic_path
from .trajectory_read import FORMAT, VERSION, read_file

if TYPE_CHECKING:  # pragma: no cover
    from .checkpoint import Checkpoint
    from .system import State, System

#: the frame rate of a trajectory of one frame, which has neither an fps setting nor a spacing of t
DEFAULT_FPS = 30.0


def spring_pairs(system: System) -> np.ndarray:
    """Every particle-particle spring of the system, (S, 2), for drawing."""
    pairs = [f.pairs for f in system.forces if getattr(f, "type_name", None) == "springs"]
    return np.concatenate(pairs) if pairs else np.zeros((0, 2), dtype=np.int64)


@dataclass
class Trajectory:
    """Frames of a run: t (F,), x and v (F, N, dim), plus what describes the run.

    Returned by ``inertia.run`` and read back from trajectory.h5 by ``inertia.read_trajectory``.

    Attributes:
        t: (F,) frame times, s.
        x: (F, N, dim) positions, m.
        v: (F, N, dim) velocities, m/s.
        kinetic: (F,) kinetic energy, J (None when not recorded).
        potential: (F,) potential energy, J.
        mass: (N,) particle masses, kg.
        pinned: (N,) True for pinned particles.
        springs: (S, 2) particle pairs joined by springs (for drawing).
        groups: group name -> particle indices.
        scene: the resolved scene dict.
        settings: the run settings (integrator and its parameters, dt, duration, fps, inertia version).
        summary: the run's summary (the keys of summary.json), where known.
        contacts: every contact event: ``particle``, ``collider``, ``time`` (s), ``normal``, ``impulse`` (m dv,
            N s), ``kind`` (0 collision, 1 contact, 2 interference) and ``frame_start`` (F + 1,).
        colliders: the colliders' descriptions (their scene keys).
        faces: (Q, 4) particle indices of the quads drawn as surfaces (cloth), or None.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    kinetic: np.ndarray | None = None
    potential: np.ndarray | None = None
    mass: np.ndarray | None = None
    pinned: np.ndarray | None = None
    springs: np.ndarray | None = None
    groups: dict = field(default_factory=dict)
    scene: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    #: contact events, arrays of one row per event plus ``frame_start`` (F + 1,); empty without colliders
    contacts: dict = field(default_factory=dict)
    colliders: list = field(default_factory=list)
    #: (Q, 4) particle indices of the quads drawn as surfaces (cloth), or None
    faces: np.ndarray | None = None

    def frame_contacts(self, k: int) -> dict:
        """The events recorded with frame k (collisions since frame k - 1, the contacts of its last step)."""
        if not self.contacts:
            return {}
        a, b = self.contacts["frame_start"][k], self.contacts["frame_start"][k + 1]
        return {key: val[a:b] for key, val in self.contacts.items() if key != "frame_start"}

    def _repr_html_(self) -> str:
        """Jupyter shows a trajectory as the browser viewer (self-contained, decimated when large)."""
        from .output.viewer import html
        return html(self, budget=1_000_000, full_html=False)

    def animate(self, size=(640, 480)):
        """A matplotlib FuncAnimation of the run (in Jupyter: ``HTML(traj.animate().to_jshtml())``).

        Args:
            size: (width, height) in pixels.
        """
        from .output.movie import animate
        return animate(self, size)

    @property
    def frames(self) -> int:
        """The number of frames F."""
        return len(self.t)

    @property
    def dim(self) -> int:
        """The dimension, 2 or 3."""
        return self.x.shape[2]

    @property
    def fps(self) -> float:
        """Frames per second: the run's ``fps`` setting when recorded, else 1 / the median spacing of ``t``,
        else (one frame) DEFAULT_FPS."""
        if self.settings.get("fps"):
            return float(self.settings["fps"])
        return 1.0 / float(np.median(np.diff(self.t))) if self.frames > 1 else DEFAULT_FPS

    @property
    def energy(self) -> np.ndarray | None:
        """(F,) total energy, J: kinetic plus potential (None when not recorded)."""
        return None if self.kinetic is None else self.kinetic + self.potential

    @classmethod
    def read(cls, path) -> "Trajectory":
        """Read a trajectory.h5 (raises InertiaError naming the file when it is missing or not one).

        Args:
            path: a trajectory.h5.
        """
        return read_file(cls, path)


class Recorder(Protocol):
    """What a run is recorded through. [``Simulation.run``][inertia.simulation.Simulation.run] calls ``append_events``
    (with colliders) and ``append`` once per frame; its caller then calls ``finish`` when the run completed or
    diverged, ``discard`` when it was interrupted, and reads the frames with ``trajectory``."""

    def append(self, state: State, kinetic: float, potential: float) -> None:
        """Record a frame: the state and its kinetic and potential energy."""

    def append_events(self, events: Events) -> None:
        """Record the contact events that belong to the frame appended next."""

    #: a checkpoint every this many frames (and at the last); 0: none
    checkpoint_every: int

    def checkpoint(self, checkpoint: Checkpoint) -> None:
        """Keep ``checkpoint``, what the run needs to continue from the frame appended last."""

    def finish(self) -> None:
        """The run ended (completed or diverged): keep what was recorded."""

    def discard(self) -> None:
        """The run was interrupted: drop what was recorded, leaving any earlier output untouched."""

    def trajectory(self) -> Trajectory:
        """The recorded frames."""


class MemoryRecorder:
    """Keeps frames in memory (the Python API's default); ``trajectory()`` gives them as a Trajectory.

    ``t``, ``x``, ``v``, ``ke``, ``pe`` and ``events`` are the lists of what was appended; ``checkpoints``
    (frame -> Checkpoint) those asked for with ``checkpoint_every``.

    Args:
        system: the System being run.
        scene: the scene dict to record with the frames ({} for a system built in code).
        settings: the run settings to record ({} is fine).
        checkpoint_every: keep a checkpoint every this many frames (0: none).
    """

    def __init__(self, system: System, scene: dict, settings: dict, checkpoint_every: int = 0):
        self.system, self.scene, self.settings = system, scene, settings
        self.t, self.x, self.v, self.ke, self.pe = [], [], [], [], []
        self.events: list[Events] = []
        self.checkpoint_every = checkpoint_every
        self.checkpoints: dict[int, Checkpoint] = {}

    def checkpoint(self, checkpoint: Checkpoint) -> None:
        """Keep ``checkpoint`` under its frame (see Recorder.checkpoint)."""
        self.checkpoints[checkpoint.frame] = checkpoint

    def append(self, state: State, kinetic: float, potential: float) -> None:
        """Keep ``state`` (copied), ``kinetic`` and ``potential`` (J) (see Recorder.append)."""
        self.t.append(state.t)
        self.x.append(state.x.copy())
        self.v.append(state.v.copy())
        self.ke.append(kinetic)
        self.pe.append(potential)

    def append_events(self, events: Events) -> None:
        """Keep ``events`` for the next frame (see Recorder.append_events)."""
        self.events.append(events)

    def finish(self) -> None:
        """Nothing to do (see Recorder.finish)."""
        pass

    def discard(self) -> None:
        """Nothing to do (see Recorder.discard)."""

    def _contacts(self) -> dict:
        if not self.events:
            return {}
        out = Events.concat(self.events, self.system.dim).as_dict()
        out["frame_start"] = np.concatenate([[0], np.cumsum([len(e) for e in self.events])]).astype(np.int64)
        return out

    def trajectory(self) -> Trajectory:
        """The frames recorded so far, as a Trajectory."""
        s = self.system
        return Trajectory(np.array(self.t), np.array(self.x), np.array(self.v), np.array(self.ke),
                          np.array(self.pe), s.mass.copy(), s.pinned.copy(), spring_pairs(s),
                          {k: v.copy() for k, v in s.groups.items()}, self.scene, self.settings,
                          contacts=self._contacts(), colliders=[c.describe() for c in s.colliders],
                          faces=s.faces.copy())


class H5Recorder:
    """Streams frames to ``path`` through ``path.part``, which ``finish`` publishes onto ``path``;
    ``discard`` closes it and leaves it beside an earlier ``path``, untouched, for ``inertia resume``.
    A checkpoint (inertia.checkpoint) is written every ``checkpoint_every`` frames and at the last, in two
    slots written in turn, so that a run killed while writing one still has the other."""

    def __init__(self, path, system: System, scene: dict, settings: dict, checkpoint_every: int = 1,
                 resume: Checkpoint | None = None, source=None):
        self.system = system
        self.path = Path(path)
        self._target = atomic_path(self.path)
        self.part = self._target.part
        self.checkpoint_every = checkpoint_every
        self.frames = 0
        self.contact_rows = 0
        self.finished = False
        self._slot = 0
        if resume is not None:
            self._reopen(Path(source), resume)
            return
        n, dim = system.n, system.dim
        import h5py
        f = self.file = h5py.File(self.part, "w")
        try:
            f.attrs["format"] = FORMAT
            f.attrs["version"] = VERSION
            f.attrs["scene"] = json.dumps(scene)
            f.attrs["settings"] = json.dumps(settings)
            f.attrs["colliders"] = json.dumps([c.describe() for c in system.colliders])
            self.dt = f.create_dataset("t", (0,), maxshape=(None,), dtype="f8", chunks=(1024,))
            chunk = (1, n, dim)
            self.dx = f.create_dataset("x", (0, n, dim), maxshape=(None, n, dim), dtype="f8", chunks=chunk)
            self.dv = f.create_dataset("v", (0, n, dim), maxshape=(None, n, dim), dtype="f8", chunks=chunk)
            e = f.create_group("energy")
            self.dke = e.create_dataset("kinetic", (0,), maxshape=(None,), dtype="f8", chunks=(1024,))
            self.dpe = e.create_dataset("potential", (0,), maxshape=(None,), dtype="f8", chunks=(1024,))
            f.create_dataset("particles/mass", data=system.mass)
            f.create_dataset("particles/pinned", data=system.pinned.astype(np.uint8))
            f.create_dataset("topology/springs", data=spring_pairs(system))
            f.create_dataset("topology/faces", data=system.faces)
            g = f.create_group("groups")
            for name, idx in system.groups.items():
                g.create_dataset(name, data=idx)
        except BaseException:
            self.discard()
            raise

    def _reopen(self, source: Path, cp: Checkpoint) -> None:
        """Continue ``source`` (a finished trajectory.h5, or the .part of an interrupted run) from the
        checkpoint ``cp``: its frames up to cp.frame are kept, later ones dropped (the run repeats them)."""
        if source.resolve() != self.part.resolve():
            import shutil
            shutil.copyfile(source, self.part)
        import h5py
        f = self.file = h5py.File(self.part, "r+")
        keep = cp.frame + 1
        self.dt, self.dx, self.dv = f["t"], f["x"], f["v"]
        self.dke, self.dpe = f["energy/kinetic"], f["energy/potential"]
        for ds in (self.dt, self.dx, self.dv, self.dke, self.dpe):
            ds.resize((keep,) + ds.shape[1:])
        self.frames = keep
        if "contacts" in f:
            g = f["contacts"]
            fs = g["frame_start"]
            fs.resize((keep + 1,))
            self.contact_rows = int(fs[-1])
            for name in ("particle", "collider", "time", "normal", "impulse", "kind"):
                g[name].resize((self.contact_rows,) + g[name].shape[1:])
        # the slot not holding cp is written next
        slot = next((i for i, name in enumerate("ab") if f.get(f"checkpoint/{name}") is not None
                     and f[f"checkpoint/{name}"].attrs.get("frame") == cp.frame), 1)
        self._slot = 1 - slot
        f.flush()

    def checkpoint(self, checkpoint: Checkpoint) -> None:
        """Write ``checkpoint`` into the slot not written last (see Recorder.checkpoint)."""
        checkpoint.write(self.file.require_group(f"checkpoint/{'ab'[self._slot]}"))
        self.file.flush()
        self._slot = 1 - self._slot

    def append(self, state: State, kinetic: float, potential: float) -> None:
        """Write ``state``, ``kinetic`` and ``potential`` (J) as the next frame (see Recorder.append)."""
        k = self.frames
        for ds, value in ((self.dt, state.t), (self.dke, kinetic), (self.dpe, potential)):
            ds.resize((k + 1,))
            ds[k] = value
        for ds, arr in ((self.dx, state.x), (self.dv, state.v)):
            ds.resize((k + 1,) + arr.shape)
            ds[k] = arr
        self.frames += 1
        self.file.flush()

    def append_events(self, events: Events) -> None:
        """Append ``events`` to the file's contacts group (see Recorder.append_events)."""
        f = self.file
        dim = self.system.dim
        if "contacts" not in f:
            g = f.create_group("contacts")
            for name, shape, dtype in (("particle", (), "i8"), ("collider", (), "i8"), ("time", (), "f8"),
                                       ("normal", (dim,), "f8"), ("impulse", (dim,), "f8"), ("kind", (), "i1")):
                g.create_dataset(name, (0,) + shape, maxshape=(None,) + shape, dtype=dtype,
                                 chunks=(4096,) + shape)
            g.create_dataset("frame_start", data=np.zeros(1, np.int64), maxshape=(None,), chunks=(1024,))
        g = f["contacts"]
        k, m = self.contact_rows, len(events)
        for name, arr in events.as_dict().items():
            ds = g[name]
            ds.resize((k + m,) + ds.shape[1:])
            ds[k:k + m] = arr
        self.contact_rows = k + m
        fs = g["frame_start"]
        fs.resize((len(fs) + 1,))
        fs[-1] = self.contact_rows

    def finish(self) -> None:
        """Close the file and publish ``path.part`` onto ``path`` (see Recorder.finish)."""
        if self.file:
            self.file.close()
            self.file = None
            self._target.commit()
            self.finished = True

    def discard(self) -> None:
        """Close the partial file, leaving it beside any earlier output (see Recorder.discard)."""
        if self.file:
            self.file.close()
            self.file = None

    def trajectory(self) -> Trajectory:
        """The frames read back from ``path`` (finishing the recording if it is still open)."""
        self.finish()
        if not self.finished:
            raise InertiaError(f"{self.path}: this recording was discarded")
        return Trajectory.read(self.path)


def read_trajectory(path) -> Trajectory:
    """Read a run's trajectory.h5 back as a Trajectory.

    Args:
        path: the file.

    Raises:
        InertiaError: it is missing or not an inertia trajectory.
    """
    return Trajectory.read(path)
