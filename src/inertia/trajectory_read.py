"""Reading a trajectory.h5 back: the file's format marker, its datasets into a Trajectory (the layout of
``inertia.trajectory``'s docstring), the frames every dataset holds, and the checks that turn a foreign or
damaged file into an InertiaError naming it."""
from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import InertiaError

if TYPE_CHECKING:  # pragma: no cover
    from .trajectory import Trajectory

FORMAT = "inertia-trajectory"
VERSION = 1


def read_file(cls: type[Trajectory], path) -> Trajectory:
    """Read a trajectory.h5 into a ``cls`` (raises InertiaError naming the file when it is missing or not one);
    what ``Trajectory.read`` does.

    Args:
        cls: the Trajectory class.
        path: a trajectory.h5; a summary.json beside it (not beside a .part) is read into ``summary``.
    """
    path = Path(path)
    if not path.is_file():
        raise InertiaError(f"{path}: no such trajectory file")
    try:
        import h5py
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
                scene=json.loads(f.attrs["scene"]), settings=json.loads(f.attrs["settings"]),
                colliders=json.loads(f.attrs.get("colliders", "[]")))
            # files written before faces were recorded: the quads of the scene's [[grid]] tables
            traj.faces = f["topology/faces"][()] if "topology/faces" in f else \
                _grid_faces(traj.scene, traj.groups)
            if "contacts" in f:
                traj.contacts = {k: d[()] for k, d in f["contacts"].items()}
        _complete_frames(traj)
        _check_layout(traj)
    # what a foreign or damaged file raises: a missing or mistyped item, bad JSON, a broken HDF5 structure
    except (OSError, KeyError, ValueError, TypeError, AttributeError, IndexError, RuntimeError) as exc:
        raise InertiaError(f"{path}: unreadable or corrupt trajectory file ({exc})") from None
    summary = path.with_name("summary.json")
    if summary.is_file() and not path.name.endswith(".part"):  # a .part is a run the summary is not of
        try:
            traj.summary = json.loads(summary.read_text())
        except (OSError, ValueError) as exc:
            raise InertiaError(f"{summary}: unreadable or corrupt summary ({exc})") from None
    return traj


def _complete_frames(traj: Trajectory) -> None:
    """Keep the frames every dataset has: a run killed while appending a frame leaves it partly written."""
    n = min(len(a) for a in (traj.t, traj.x, traj.v, traj.kinetic, traj.potential) if a is not None)
    if "frame_start" in traj.contacts:
        n = min(n, len(traj.contacts["frame_start"]) - 1)
        rows = int(traj.contacts["frame_start"][n])
        traj.contacts = {k: (d[:n + 1] if k == "frame_start" else d[:rows]) for k, d in traj.contacts.items()}
    traj.t, traj.x, traj.v = traj.t[:n], traj.x[:n], traj.v[:n]
    if traj.kinetic is not None:
        traj.kinetic, traj.potential = traj.kinetic[:n], traj.potential[:n]


def _check_layout(traj: Trajectory) -> None:
    """ValueError unless the arrays of a read trajectory have the layout of ``inertia.trajectory``'s docstring
    (shapes, finite numbers, indices in range), so that every command can draw, export or plot it."""
    if traj.x.ndim != 3 or traj.x.shape[2] not in (2, 3) or traj.x.shape[0] < 1:
        raise ValueError(f"x has shape {traj.x.shape}, not (frames >= 1, particles, 2 or 3)")
    frames, n, _ = traj.x.shape
    expect = {"t": (traj.t, (frames,)), "v": (traj.v, traj.x.shape), "particles/mass": (traj.mass, (n,)),
              "particles/pinned": (traj.pinned, (n,))}
    if traj.kinetic is not None:
        expect.update({"energy/kinetic": (traj.kinetic, (frames,)), "energy/potential": (traj.potential, (frames,))})
    for name, (a, shape) in expect.items():
        if a.shape != shape or a.dtype.kind not in "fiub":
            raise ValueError(f"{name} has shape {a.shape} ({a.dtype}), expected {shape} of numbers")
    if not (isinstance(traj.scene, dict) and isinstance(traj.settings, dict) and isinstance(traj.colliders, list)):
        raise ValueError("the scene, settings or colliders attribute is not the JSON it should be")
    for name, idx, width in (("topology/springs", traj.springs, 2), ("topology/faces", traj.faces, 4),
                             *((f"groups/{k}", g.reshape(-1, 1), 1) for k, g in traj.groups.items())):
        if idx.ndim != 2 or idx.shape[1] != width or idx.dtype.kind not in "iu" or \
                (idx.size and not (0 <= idx.min() and idx.max() < n)):
            raise ValueError(f"{name} is not a ({'Q' if width == 4 else 'S'}, {width}) array of particle indices")


def _grid_faces(scene: dict, groups: dict) -> np.ndarray:
    """The quads of every [[grid]] of a scene, from its resolution and particle group."""
    quads = []
    for spec in scene.get("grid", []):
        idx = groups.get(spec["name"])
        res = spec["resolution"]
        nu, nv = (res, res) if isinstance(res, int) else res
        if idx is not None and len(idx) == nu * nv:
            from .bodies import grid_quads
            quads.append(np.asarray(idx)[grid_quads(nu, nv)])
    return np.concatenate(quads).astype(np.int64) if quads else np.zeros((0, 4), np.int64)
