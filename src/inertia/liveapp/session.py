"""The server side of ``inertia live``: a [``LiveSession``][inertia.liveapp.session.LiveSession] owns a scene's System,
the stepper and the State, steps them in real time and applies the page's commands. It knows nothing of Viser, so it is
tested without a browser.

Every parameter the page changes is a key of the scene dict (the key paths of ``inertia sweep --set``): the
session sets it, rebuilds the System from the scene (forces bind afresh, so their index arrays, rest lengths
and Jacobians follow) and binds the integrator to it again from the current state. The mouse spring is an
``anchor`` of zero rest length to a stepping path of the pointer's points, acting from just after the grab: no
force changes at a time already stepped, so the run steps on (nothing restarts) as through that force in a scene
file, which [``LiveSession.save``][inertia.liveapp.session.LiveSession.save] writes (``history.drag_force``)."""
from __future__ import annotations

import copy
import math
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InertiaError, SceneError, under_key
from ..integrators import INTEGRATORS, make_integrator
from ..keyframes import Keyframes
from ..scene import build_system, resolve
from ..simulation import DivergenceMonitor, Simulation, StepControl
from ..solve import SOLVE_KEYS
from ..stability import eigen_rates, step_limits
from ..sweeps.grid import read_scene, set_key
from ..system import State
from ..trajectory import MemoryRecorder
from .history import History, drag_force

#: the mouse spring's default angular frequency on the grabbed particle alone, as a share of the scene's
#: stiffest omega (well inside every explicit method's limit), and where the scene has no springs, rad/s
MOUSE_OMEGA_SHARE = 0.25
MOUSE_OMEGA = 4.0 * math.pi
#: frames kept for trajectory.h5 (the oldest half goes when full): five minutes at 30 frames per second
MAX_RECORDED = 9000
#: a lag beyond this many seconds is given up (counted in ``behind_s``): the run does not race to catch up
MAX_LAG = 0.25
#: the bodies whose particles can be pinned, in the order build_system adds them
_PINNABLE = ("particles", "grid", "chain")


@dataclass
class Frame:
    """What the page shows: the state's time and positions, energies, how far the run is behind wall time,
    and the divergence message (None while it runs).

    Attributes:
        t: the simulated time, s.
        x: positions (N, dim), m.
        kinetic: the kinetic energy of the last recorded frame, J.
        potential: its potential energy, J.
        lag_s: how far the simulated time is behind the wall clock now, s.
        behind_s: the lag given up since the last reset (each lag beyond MAX_LAG), s.
        speed: simulated seconds per wall-clock second, measured over each second or so of wall time (1 at
            the start).
        playing: whether the run is playing.
        divergence: the divergence message, or None.
        pinned: (N,) which particles are pinned.
        grabbed: the particle on the mouse spring, or None.
        target: the mouse spring's end, m, or None.
        energy: the last recorded frames' (t (s), kinetic (J), potential (J)) as three tuples.
    """

    t: float
    x: np.ndarray
    kinetic: float
    potential: float
    lag_s: float
    behind_s: float
    speed: float
    playing: bool
    divergence: str | None
    pinned: np.ndarray
    grabbed: int | None
    target: np.ndarray | None
    energy: tuple = field(default=((), (), ()))


class LiveSession:
    """A scene stepping in real time (simulated time follows the wall clock ``clock``, in seconds).

    ``scene``: a TOML path, a built-in scene name or a scene dict. Thread-safe:
    [``tick``][inertia.liveapp.session.LiveSession.tick] (the stepping loop calls it) and the commands take one lock. A
    run that diverges pauses with ``divergence`` set to the message ``inertia run`` gives; ``reset`` recovers.

    Args:
        scene: a TOML path, a built-in scene name or a dict with the TOML keys.
        allow_python: let the scene's ``type = "python"`` forces import their module (see load_scene).
        clock: the wall clock, a function returning seconds (tests pass one they move themselves).

    Example:
        ```python
        s = LiveSession("rope")
        s.set("chain[0].stiffness", 600.0)      # N/m; the System is rebuilt, the state kept
        s.step()                                # one frame, 1 / 30 s
        s.frame().t                             # 0.0333...
        s.save("out/tuned")                     # scene.toml + trajectory.h5
        ```
    """

    def __init__(self, scene="cloth", *, allow_python: bool = False, clock=time.perf_counter):
        raw, name, self.base_dir = read_scene(scene)
        self.allow_python = allow_python
        self.data = resolve(raw, name)
        self.clock = clock
        self.lock = threading.RLock()
        self.mouse_k = None  # N/m; None: default_mouse_k of the grabbed particle
        self._grab: dict | None = None  # the held drag's History.drags entry
        run = self.data["run"]
        self.fps = float(run["fps"])
        self.integrator = make_integrator(run["integrator"])
        self.dt = float(run["dt"]) if run["dt"] != "auto" else None
        self.reset()

    # ---- building -----------------------------------------------------------------------------------------
    def _scene_with_mouse(self) -> dict:
        """The scene and the drags that act at the current time or later, the held one last (open-ended)."""
        data = copy.deepcopy(self.data)
        drags = [d for d in self.history.drags if d["t_release"] is None or d["t_release"] >= self.state.t]
        if drags:
            data.setdefault("forces", []).extend(drag_force(d, math.inf) for d in drags)
        return data

    def _rebuild(self, state: State | None) -> None:
        """A new System from the scene (and the mouse spring), the integrator bound to it, continuing from
        ``state`` (its t, x and v; the method starts afresh there) or, with None, only built."""
        data = self._scene_with_mouse()
        system = build_system(data, self.base_dir, allow_python=self.allow_python)
        if state is not None and system.n != len(state.x):
            raise SceneError(f"a live change cannot add or remove particles ({len(state.x)} before, "
                             f"{system.n} after)")
        self.system = system
        self.mouse = self.system.forces[-1] if self._grab is not None else None
        drags = len(data.get("forces", [])) - len(self.data.get("forces", []))  # the last forces
        self.rates = eigen_rates(self.system, forces=self.system.forces[:len(self.system.forces) - drags])
        self._bind(state)

    def _swap(self) -> None:
        """A new System from the scene and its drags, stepping on from the state as it is (its carried keys, the
        solver's warm starts and counters, the contact counts and the step control kept), as a resumed run does."""
        sim, control = self.sim, self.control
        self._rebuild(None)
        self.sim.take_over(sim)
        self.control = control

    def _bind(self, state: State | None) -> None:
        with warnings.catch_warnings():  # the page marks the stability limit on the dt slider instead
            warnings.simplefilter("ignore")
            run = self.data["run"]
            dt = self.dt if self.dt is not None else "auto"
            self.sim = Simulation(self.system, self.integrator, dt, float(run["duration"]), self.fps,
                                  solve={k: run[k] for k in SOLVE_KEYS if k in run}, safety=run.get("safety", 0.5))
        self.dt = self.sim.dt
        self.control = StepControl(self.dt)
        self.limits = step_limits(self.system, self.sim.integrator, self.rates)
        if state is not None:
            pinned = self.system.pinned
            v = np.where(pinned[:, None], 0.0, state.v)
            self.state = self.sim.stepper.synchronize(self.sim.stepper.start(State(state.t, state.x.copy(), v)))

    def _frame_state(self) -> State:
        """The current state with v at the whole step (what a frame shows and a rebuild continues from)."""
        return self.sim.stepper.synchronize(self.state)

    def _where(self, i: int) -> tuple[str, int]:
        """(group name, index in it) of the global particle ``i``."""
        for name, idx in self.system.groups.items():
            hit = np.flatnonzero(idx == i)
            if hit.size:
                return name, int(hit[0])
        raise InertiaError(f"particle {i} is in no group")  # pragma: no cover - every body is a group

    def _mouse_stiffness(self, i: int) -> float:
        return self.mouse_k if self.mouse_k is not None else self.default_mouse_k(i)

    def default_mouse_k(self, i: int | None = None) -> float:
        """The mouse spring's stiffness unless [``set_mouse_k``][inertia.liveapp.session.LiveSession.set_mouse_k] set
        one, N/m: m omega^2 with omega a quarter of the scene's stiffest (MOUSE_OMEGA where it has no springs); m is
        particle ``i``'s mass, or the mean mass (``i`` None)."""
        m = float(np.mean(self.system.mass)) if i is None else float(self.system.mass[i])
        omega = MOUSE_OMEGA_SHARE * self.rates[0] if self.rates[0] > 0 else MOUSE_OMEGA
        return m * omega * omega

    # ---- commands -----------------------------------------------------------------------------------------
    def play(self) -> None:
        """Start (or go on) stepping in real time from the current state; nothing while the run is diverged."""
        with self.lock:
            if self.divergence is None:
                self.playing = True
                self._origin = (self.clock(), self.state.t)

    def pause(self) -> None:
        """Stop stepping; the state stays where it is."""
        with self.lock:
            self.playing = False

    def reset(self) -> None:
        """Back to the scene's initial state (the parameters changed so far stay), the recording restarted."""
        with self.lock:
            self._grab = None
            self.history = History()
            self._rebuild(None)
            start = self.sim.stepper.start(self.system.initial_state())
            self.state = self.sim.stepper.synchronize(start)
            self.sim.contact_stage.check_start(self.state)
            ke, pe = self.system.energy(self.state)
            self.monitor = DivergenceMonitor(self.system, self.state, ke + pe)
            self.steps = 0
            self.divergence = None
            self.playing = False
            self.behind_s = 0.0
            self.lag_s = 0.0
            self._speed = (self.clock(), 0.0, 1.0)
            self._origin = (self.clock(), 0.0)
            self.recorder = MemoryRecorder(self.system, self.data, {})
            self.history.segment(0.0, self.integrator, self.dt)
            self._record(self.state, ke, pe, None, first=True)

    def step(self) -> None:
        """One frame (1 / fps of the scene) forward, playing or not."""
        with self.lock:
            if self.divergence is None:
                self._advance_frame()

    def set_integrator(self, name: str, **params) -> None:
        """Switch to the registered method ``name`` (with its parameters: Newmark's beta and gamma) from the
        current state. A bad name or parameter raises a SceneError and changes nothing.

        Args:
            name: a registered integrator's name or alias (``integrators``).
            **params: its parameters, such as ``beta=0.25, gamma=0.5``.
        """
        integrator = make_integrator({"name": name, **params})
        with self.lock:
            state = self._frame_state()
            self.integrator = integrator
            self._bind(state)
            self.history.segment(state.t, integrator, self.dt)

    def set_dt(self, dt: float) -> None:
        """Set the step length ``dt``, s: a positive finite number (else a SceneError); past the stability
        limit too (the page marks it)."""
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise SceneError(f"must be a positive finite number, got {dt!r}", key="run.dt")
        with self.lock:
            self.dt = float(dt)
            self.sim.dt = self.dt
            self.control = StepControl(self.dt)
            self.history.segment(self.state.t, self.integrator, self.dt)

    def set(self, key: str, value) -> None:
        """Set the scene key ``key`` (``forces[1].D``, ``colliders[0].friction``, ``grid[0].damping``) and go
        on from the current state on the rebuilt System; the scene as it was where the new one is invalid or
        changes the particle count.

        Args:
            key: the key path (as ``inertia sweep --set`` takes it).
            value: its new value, in the scene's units (N/m for a stiffness, N s/m for a damping, ...).

        Raises:
            SceneError: the value is invalid or would change the number of particles (nothing changes).
        """
        with self.lock:
            before = self.data
            old = copy.deepcopy(self.get(key))
            data = copy.deepcopy(before)
            set_key(data, key, value)
            with under_key(key):
                self.data = resolve(data, before["name"])
            state = self._frame_state()
            try:
                with under_key(key):
                    self._rebuild(state)
            except SceneError:
                self.data = before
                self._rebuild(state)
                raise
            self.history.change(state.t, key, old, copy.deepcopy(value))

    def get(self, key: str):
        """The current value of the scene key ``key`` (None where it is not set)."""
        from ..sweeps.grid import get_key
        return get_key(self.data, key)

    def grab(self, i: int, target) -> None:
        """Attach the mouse spring (zero rest length, stiffness ``mouse_k``) from particle ``i`` (a global
        index) to the point ``target``, m: it pulls from just after the current time (``History.drags``)."""
        with self.lock:
            if self._grab is not None:
                self.history.release(self._grab, self.state.t)
            group, local = self._where(int(i))
            self._grab = self.history.grab(self.state.t, int(i), group, local, self._mouse_stiffness(int(i)),
                                           np.asarray(target, dtype=float))
            self._swap()

    def move(self, target) -> None:
        """Move the mouse spring's end to ``target``, m, from just after the current time (nothing while no
        particle is grabbed)."""
        with self.lock:
            if self._grab is not None:
                self.history.move(self._grab, self.state.t, np.asarray(target, dtype=float))
                self.mouse.path = Keyframes.from_rows(self._grab["keyframes"], self.system.dim, "step")

    def release(self) -> None:
        """Detach the mouse spring: it pulls up to the current time (and at it)."""
        with self.lock:
            if self._grab is not None:
                self.history.release(self._grab, self.state.t)
                self._grab = None
                self._swap()

    def set_mouse_k(self, K: float) -> None:
        """Set the mouse spring's stiffness ``K``, N/m (it applies to the next grab and, from just after the
        current time, to one held now: that drag ends and one with the new K goes on from its point)."""
        with self.lock:
            self.mouse_k = float(K)
            drag = self._grab
            if drag is not None:
                if drag["t_grab"] == self.state.t:
                    drag["K"] = self.mouse_k
                else:
                    self.history.release(drag, self.state.t)
                    self._grab = self.history.grab(self.state.t, drag["particle"], drag["group"], drag["index"],
                                                   self.mouse_k, drag["keyframes"][-1][1:])
                self._swap()

    def toggle_pin(self, i: int) -> bool:
        """Pin particle ``i`` where it is now (v = 0), or free it if it was pinned; True when it is now
        pinned. The scene holds it there (a pin ``{index, at}``, so that the saved scene starts with it at
        that point) and the history records when and where (``History.pins``). A SceneError for the
        particles of a cloud (its table has no ``pinned``)."""
        with self.lock:
            group, local = self._where(int(i))
            found = [(t, k) for t in _PINNABLE for k, spec in enumerate(self.data.get(t, []))
                     if spec.get("name") == group]
            if not found:
                raise SceneError(f"the particles of {group!r} cannot be pinned (a cloud has no pinned list)")
            table, k = found[0]
            # the body's pins as flat indices into it, read back from the System the scene built, and
            # those held at a point of their own
            pins = set(np.flatnonzero(self.system.pinned[self.system.groups[group]]).tolist())
            points = {p["index"]: p for p in self.data[table][k].get("pinned", []) if isinstance(p, dict)}
            now = local not in pins
            pins.symmetric_difference_update({local})
            if now:
                points[local] = {"index": local, "at": [float(c) for c in self.state.x[i]]}
            self.set(f"{table}[{k}].pinned", [points.get(p, p) for p in sorted(pins)])
            self.history.pin(self.state.t, i, group, local, self.state.x[i], now)
            return now

    # ---- stepping -----------------------------------------------------------------------------------------
    def _advance_frame(self) -> None:
        """Step to the next frame time k / fps, record it, and pause with the message where it diverged."""
        k = math.floor(self.state.t * self.fps + 1e-9) + 1
        target = k / self.fps
        state, taken, events, message = self.sim.advance(self.state, target, self.control)
        self.steps += taken
        ke = pe = math.nan
        if message is None:
            state, ke, pe, message = self.sim.at_frame(state, self.monitor)
        self.state = state
        if message is not None:
            self.divergence = str(self.sim.divergence(state, self.steps, message, self.control))
            self.playing = False
            return
        self._record(state, ke, pe, events)

    def tick(self, budget_s: float = 1.0 / 30.0) -> None:
        """Step while the simulated time is behind the wall clock, for at most ``budget_s`` seconds of wall
        time; what is left is the lag the page shows (beyond MAX_LAG it is given up and counted in
        ``behind_s``)."""
        with self.lock:
            if not self.playing:
                return
            start = self.clock()
            wall0, t0 = self._origin
            while self.playing and self.state.t + 0.5 / self.fps <= t0 + (self.clock() - wall0):
                self._advance_frame()
                if self.clock() - start > budget_s:
                    break
            now = self.clock()
            self.lag_s = max(0.0, t0 + (now - wall0) - self.state.t)
            if self.lag_s > MAX_LAG:
                self.behind_s += self.lag_s
                self._origin = (now, self.state.t)
                self.lag_s = 0.0
            w, t, speed = self._speed
            if now - w >= 1.0:
                self._speed = (now, self.state.t, (self.state.t - t) / (now - w))

    def _record(self, state: State, ke: float, pe: float, events, first: bool = False) -> None:
        rec = self.recorder
        if self.sim.contact_stage:
            from ..events import Events
            rec.append_events(Events.empty(self.system.dim) if first else events)
        rec.append(state, ke, pe)
        if len(rec.t) > MAX_RECORDED:
            half = len(rec.t) // 2
            for name in ("t", "x", "v", "ke", "pe", "events"):
                lst = getattr(rec, name)
                del lst[:half if lst else 0]

    # ---- what the page reads ----------------------------------------------------------------------------
    def frame(self, history: int = 300) -> Frame:
        """The current ``Frame`` (copies) and the last ``history`` recorded energies (t, kinetic, potential)."""
        with self.lock:
            rec = self.recorder
            ke, pe = rec.ke[-1], rec.pe[-1]
            energy = (tuple(rec.t[-history:]), tuple(rec.ke[-history:]), tuple(rec.pe[-history:]))
            return Frame(self.state.t, self.state.x.copy(), ke, pe, self.lag_s, self.behind_s,
                         self._speed[2], self.playing, self.divergence, self.system.pinned.copy(),
                         None if self._grab is None else self._grab["particle"],
                         None if self._grab is None else np.array(self._grab["keyframes"][-1][1:]), energy)

    def describe_limits(self) -> dict:
        """The advisor's step limits of the current integrator on the scene (seconds; inf where none)."""
        with self.lock:
            return dict(self.limits)

    @staticmethod
    def integrators() -> list[str]:
        """Every registered method's name."""
        return sorted(INTEGRATORS)

    # ---- keeping what was found ---------------------------------------------------------------------------
    def scene_data(self) -> dict:
        """The scene as tuned now: its keys with the current integrator (and parameters) and dt, and after its
        forces one ``anchor`` per drag that has acted since the last reset (``history.drag_force``; one still
        held ends now)."""
        with self.lock:
            data = copy.deepcopy(self.data)
            data["run"]["integrator"] = {"name": self.integrator.name, **self.integrator.params}
            data["run"]["dt"] = self.dt
            drags = self.history.acted(self.state.t)
            if drags:
                data.setdefault("forces", []).extend(drag_force(d, self.state.t) for d in drags)
            return data

    def save(self, folder) -> tuple[Path, Path]:
        """Write ``folder``/scene.toml (the current parameters; ``inertia run`` takes it) and
        ``folder``/trajectory.h5 (the frames since the last reset, with the settings of each part of the run,
        the changes and the pins: ``inertia.liveapp.history``). Returns the two paths."""
        from .history import save
        return save(self, folder)
