"""What a live run did and when, kept with its trajectory: the integrator and dt in force over each part of
the run, the scene keys the page set, the particles pinned or freed by a click, each where and when, and the
mouse spring's drags.

[``save``][inertia.liveapp.history.save] writes them into trajectory.h5's settings (``inertia.read_trajectory``
gives them as ``settings["segments"]``, ``settings["changes"]``, ``settings["pins"]`` and ``settings["drags"]``)
beside the settings at the end of the run, which every trajectory has; each drag is also a force of the saved
scene ([``drag_force``][inertia.liveapp.history.drag_force]), so that the scene repeats it."""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class History:
    """The live run's record since its last reset (module docstring).

    Attributes:
        segments: each part of the run with one integrator and dt, in order: ``{"t_start": s, "integrator":
            name, "integrator_params": {...}, "dt": s}``, in force from ``t_start`` to the next one's.
        changes: the scene keys set, in order: ``{"t": s, "key": "forces[1].D", "before": value, "value":
            value}`` (a pin or an unpin changes its body's ``pinned`` list too).
        pins: the particles pinned or freed by a click: ``{"t": s, "particle": global index, "group": name,
            "index": index in the group, "x": [m, m, m] where it was, "pinned": True when pinned}``.
        drags: the mouse spring's drags, in order: ``{"particle": global index, "group": name, "index": index
            in the group, "K": N/m, "t_grab": s, "t_release": s (None: still held), "keyframes": [[t, x, y(, z)],
            ...]}``, the pointer's point from each time on (the frame at which it moved), the first at the grab.
    """

    segments: list[dict] = field(default_factory=list)
    changes: list[dict] = field(default_factory=list)
    pins: list[dict] = field(default_factory=list)
    drags: list[dict] = field(default_factory=list)

    def segment(self, t: float, integrator, dt: float) -> None:
        """``integrator`` (an Integrator) with step ``dt``, s, is in force from time ``t``, s."""
        entry = {"t_start": float(t), "integrator": integrator.name,
                 "integrator_params": dict(integrator.params), "dt": float(dt)}
        last = self.segments[-1] if self.segments else None
        if last is not None and {**last, "t_start": entry["t_start"]} == entry:
            return  # the same settings go on
        if last is not None and last["t_start"] == entry["t_start"]:
            self.segments.pop()  # replaced before a step was taken with it
        self.segments.append(entry)

    def change(self, t: float, key: str, before, value) -> None:
        """The scene key ``key`` went from ``before`` to ``value`` at time ``t``, s."""
        self.changes.append({"t": float(t), "key": key, "before": before, "value": value})

    def pin(self, t: float, particle: int, group: str, index: int, x: np.ndarray, pinned: bool) -> None:
        """Particle ``particle`` (``index`` of ``group``) was pinned (``pinned``) or freed at time ``t``, s,
        at position ``x``, m."""
        self.pins.append({"t": float(t), "particle": int(particle), "group": group, "index": int(index),
                          "x": [float(c) for c in x], "pinned": bool(pinned)})

    def grab(self, t: float, particle: int, group: str, index: int, K: float, point) -> dict:
        """Particle ``particle`` (``index`` of ``group``) was grabbed at time ``t``, s, on a spring of stiffness
        ``K``, N/m, to ``point``, m; returns the drag's entry, which ``move`` and ``release`` take."""
        drag = {"particle": int(particle), "group": group, "index": int(index), "K": float(K),
                "t_grab": float(t), "t_release": None, "keyframes": [[float(t), *map(float, point)]]}
        self.drags.append(drag)
        return drag

    @staticmethod
    def move(drag: dict, t: float, point) -> None:
        """``drag``'s pointer moved to ``point``, m, at time ``t``, s (a later move at the same time replaces it)."""
        row, last = [float(t), *map(float, point)], drag["keyframes"][-1]
        if row[0] == last[0]:
            drag["keyframes"][-1] = row
        elif row[1:] != last[1:]:
            drag["keyframes"].append(row)

    def release(self, drag: dict, t: float) -> None:
        """``drag`` was let go at time ``t``, s; one let go at its grab's time never acted and is dropped."""
        if t > drag["t_grab"]:
            drag["t_release"] = float(t)
        else:
            self.drags = [d for d in self.drags if d is not drag]  # this entry, not an equal one

    def acted(self, now: float) -> list[dict]:
        """The drags that have acted by time ``now``, s (one grabbed at ``now`` and held has not yet)."""
        return [d for d in self.drags if (now if d["t_release"] is None else d["t_release"]) > d["t_grab"]]

    def since(self, t0: float, now: float) -> dict:
        """The record of the frames from time ``t0``, s, on (the older ones are dropped past MAX_RECORDED) to
        ``now``, s: the segment in force at ``t0`` and the later ones, the changes and pins from ``t0`` on, and
        the drags that acted after ``t0``."""
        first = max([k for k, s in enumerate(self.segments) if s["t_start"] <= t0] or [0])
        return {"segments": [dict(s) for s in self.segments[first:]],
                "changes": [dict(c) for c in self.changes if c["t"] >= t0],
                "pins": [dict(p) for p in self.pins if p["t"] >= t0],
                "drags": [copy.deepcopy(d) for d in self.acted(now) if d["t_release"] is None or d["t_release"] > t0]}


def drag_force(drag: dict, until: float) -> dict:
    """The scene's ``anchor`` table that repeats ``drag`` (a History.drags entry): its particle on a spring of
    zero rest length and its K to its keyframes as a stepping path, acting from just after its grab to its
    release, or to ``until``, s, while it is held."""
    end = until if drag["t_release"] is None else drag["t_release"]
    return {"type": "anchor", "particles": [[drag["group"], drag["index"]]], "K": drag["K"],
            "keyframes": copy.deepcopy(drag["keyframes"]), "interpolation": "step", "between": [drag["t_grab"], end]}


def _paths_from(data: dict, base_dir) -> dict:
    """``data`` with its relative mesh paths made absolute from ``base_dir``, the tuned scene's folder: a
    scene written into another folder names the same files."""
    if base_dir is None:
        return data
    data = copy.deepcopy(data)
    for spec in data.get("colliders", []):
        if spec.get("type") == "mesh" and not Path(spec["path"]).is_absolute():
            spec["path"] = str((Path(base_dir) / spec["path"]).resolve())
    return data


def save(session, folder) -> tuple[Path, Path]:
    """Write ``folder``/scene.toml (``session``'s scene as tuned now) and ``folder``/trajectory.h5 (its frames
    since the last reset, with the History of those frames in its settings). Returns the two paths."""
    from ..api import _settings
    from ..scene import build_system, write_scene
    from ..system import State
    from ..trajectory import H5Recorder
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with session.lock:
        data = session.scene_data()
        rec = session.recorder
        frames = list(zip(rec.t, rec.x, rec.v, rec.ke, rec.pe))
        events = list(rec.events)
        system = build_system(data, session.base_dir, allow_python=session.allow_python)
        settings = {**_settings(session.sim, session.base_dir), **session.history.since(rec.t[0], session.state.t)}
    scene_path = write_scene(_paths_from(data, session.base_dir), folder / "scene.toml")
    out = H5Recorder(folder / "trajectory.h5", system, data, settings, checkpoint_every=0)
    try:
        for k, (t, x, v, ke, pe) in enumerate(frames):
            if events:
                out.append_events(events[k])
            out.append(State(t, x, v), ke, pe)
    except BaseException:
        out.discard()
        raise
    out.finish()
    return scene_path, folder / "trajectory.h5"
