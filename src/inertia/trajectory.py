"""The trajectory store: frames streamed to HDF5 as they are produced, and read back.

Layout of ``trajectory.h5``: datasets ``t`` (F,), ``x`` (F, N, dim), ``v`` (F, N, dim), ``energy/kinetic``,
``energy/potential`` (F,); ``particles/mass``, ``particles/pinned``, ``topology/springs`` (S, 2) and
``groups/<name>`` (indices); attributes ``scene`` (the resolved scene, JSON), ``settings`` (run settings,
JSON), ``format`` and ``version``. The file is written as ``trajectory.h5.part`` and renamed when the run
ends, so a failed run never replaces a trajectory the user already had; each frame is flushed, so a crash
loses at most the frame in flight.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from .errors import InertiaError
from .system import State, System

FORMAT = "inertia-trajectory"
VERSION = 1


def spring_pairs(system: System) -> np.ndarray:
    """Every particle-particle spring of the system, (S, 2), for drawing."""
    pairs = [f.pairs for f in system.forces if getattr(f, "type_name", None) == "springs"]
    return np.concatenate(pairs) if pairs else np.zeros((0, 2), dtype=np.int64)


@dataclass
class Trajectory:
    """Frames of a run: t (F,), x and v (F, N, dim), plus what describes the run."""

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

    @property
    def frames(self) -> int:
        return len(self.t)

    @property
    def dim(self) -> int:
        return self.x.shape[2]

    @property
    def energy(self) -> np.ndarray | None:
        return None if self.kinetic is None else self.kinetic + self.potential

    @classmethod
    def read(cls, path) -> "Trajectory":
        """Read a trajectory.h5 (raises InertiaError naming the file when it is missing or not one)."""
        path = Path(path)
        if not path.is_file():
            raise InertiaError(f"{path}: no such trajectory file")
        try:
            with h5py.File(path, "r") as f:
                if f.attrs.get("format") != FORMAT:
                    raise InertiaError(f"{path}: not an inertia trajectory (format attribute missing)")
                energy = f.get("energy")
                traj = cls(
                    t=f["t"][()], x=f["x"][()], v=f["v"][()],
                    kinetic=energy["kinetic"][()] if energy is not None else None,
                    potential=energy["potential"][()] if energy is not None else None,
                    mass=f["particles/mass"][()], pinned=f["particles/pinned"][()].astype(bool),
                    springs=f["topology/springs"][()],
                    groups={k: g[()] for k, g in f["groups"].items()} if "groups" in f else {},
                    scene=json.loads(f.attrs["scene"]), settings=json.loads(f.attrs["settings"]))
        except (OSError, KeyError) as exc:
            raise InertiaError(f"{path}: unreadable or corrupt trajectory file ({exc})") from None
        summary = path.with_name("summary.json")
        if summary.is_file():
            traj.summary = json.loads(summary.read_text())
        return traj


class MemoryRecorder:
    """Keeps frames in memory (the Python API's default)."""

    def __init__(self, system: System, scene: dict, settings: dict):
        self.system, self.scene, self.settings = system, scene, settings
        self.t, self.x, self.v, self.ke, self.pe = [], [], [], [], []

    def append(self, state: State, kinetic: float, potential: float) -> None:
        self.t.append(state.t)
        self.x.append(state.x.copy())
        self.v.append(state.v.copy())
        self.ke.append(kinetic)
        self.pe.append(potential)

    def close(self) -> None:
        pass

    def trajectory(self) -> Trajectory:
        s = self.system
        return Trajectory(np.array(self.t), np.array(self.x), np.array(self.v), np.array(self.ke),
                          np.array(self.pe), s.mass.copy(), s.pinned.copy(), spring_pairs(s),
                          {k: v.copy() for k, v in s.groups.items()}, self.scene, self.settings)


class H5Recorder(MemoryRecorder):
    """Streams frames to ``path`` (through ``path.part``, renamed on close)."""

    def __init__(self, path, system: System, scene: dict, settings: dict):
        super().__init__(system, scene, settings)
        self.path = Path(path)
        self.part = self.path.with_name(self.path.name + ".part")
        n, dim = system.n, system.dim
        f = self.file = h5py.File(self.part, "w")
        f.attrs["format"] = FORMAT
        f.attrs["version"] = VERSION
        f.attrs["scene"] = json.dumps(scene)
        f.attrs["settings"] = json.dumps(settings)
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
        g = f.create_group("groups")
        for name, idx in system.groups.items():
            g.create_dataset(name, data=idx)
        self.frames = 0

    def append(self, state, kinetic, potential):
        k = self.frames
        for ds, value in ((self.dt, state.t), (self.dke, kinetic), (self.dpe, potential)):
            ds.resize((k + 1,))
            ds[k] = value
        for ds, arr in ((self.dx, state.x), (self.dv, state.v)):
            ds.resize((k + 1,) + arr.shape)
            ds[k] = arr
        self.frames += 1
        self.file.flush()

    def close(self):
        if self.file:
            self.file.close()
            self.file = None
            os.replace(self.part, self.path)

    def trajectory(self) -> Trajectory:
        self.close()
        return Trajectory.read(self.path)


def read_trajectory(path) -> Trajectory:
    return Trajectory.read(path)
