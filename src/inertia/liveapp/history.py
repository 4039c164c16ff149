"""What a live run did and when, kept with its trajectory: the integrator and dt in force over each part of
the run, the scene keys the page set and the particles pinned or freed by a click, each where and when.

[``save``][inertia.liveapp.history.save] writes them into trajectory.h5's settings (``inertia.read_trajectory``
gives them as ``settings["segments"]``, ``settings["changes"]`` and ``settings["pins"]``) beside the settings
at the end of the run, which every trajectory has."""
from __future__ import annotations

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
    """

    segments: list[dict] = field(default_factory=list)
    changes: list[dict] = field(default_factory=list)
    pins: list[dict] = field(default_factory=list)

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

    def since(self, t0: float) -> dict:
        """The record of the frames from time ``t0``, s, on (the older ones are dropped past MAX_RECORDED): the
        segment in force at ``t0`` and the later ones, the changes and pins from ``t0`` on."""
        first = max([k for k, s in enumerate(self.segments) if s["t_start"] <= t0] or [0])
        return {"segments": [dict(s) for s in self.segments[first:]],
                "changes": [dict(c) for c in self.changes if c["t"] >= t0],
                "pins": [dict(p) for p in self.pins if p["t"] >= t0]}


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
        settings = {**_settings(session.sim), **session.history.since(rec.t[0])}
    scene_path = write_scene(data, folder / "scene.toml")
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
