"""The simulation loop: steps of at most dt landing exactly on frame times k / fps, the contact stage after
each step, a frame recorded at each frame time, divergence detected at each step and frame.

The loop is small parts: the ``StepControl`` (a failed implicit solve retried in halves, growing back),
the ``DivergenceMonitor``, a recorder (``inertia.trajectory.Recorder``) and the
[``RunResult``][inertia.simulation.RunResult]. What the next step depends on is the State and the StepControl; the
stepper's solver keeps warm starts (inertia.integrators.base), the contact stage only counts."""
from __future__ import annotations

import math
import sys
import warnings
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from ._finite import sum_is_finite
from .checkpoint import Checkpoint
from .contact import ContactStage
from .errors import DivergenceError, SceneError
from .events import CONTACT, Events
from .integrators import Integrator, Stepper, make_integrator
from .solve import SolverError, SolveSettings
from .stability import explain_limits
from .stats import StepStats
from .system import State, System

#: a run has diverged when |E - E0| exceeds this many times the initial energy scale
ENERGY_GROWTH = 1e6
#: a step whose implicit solve fails is retried with half the step, down to dt / 2**MAX_HALVINGS
MAX_HALVINGS = 4
#: ... and the step doubles back towards dt after every GROW_AFTER successful steps (at once, each failed try
#: of the longer step would cost a whole failed solve)
GROW_AFTER = 4


def frame_times(duration: float, fps: float) -> list[float]:
    """The recorded times: k / fps for k = 0 .. floor(duration fps), and ``duration`` itself when it is not
    one of them (the run ends where it was asked to)."""
    whole = int(math.floor(duration * fps + 1e-9))
    times = [k / fps for k in range(whole + 1)]
    if duration - times[-1] > 1e-9 * max(1.0, duration):
        times.append(duration)
    return times


def frame_count(duration: float, fps: float) -> int:
    """How many frames a run of ``duration`` at ``fps`` records (``frame_times``)."""
    return len(frame_times(duration, fps))


@dataclass
class StepControl:
    """The step-size controller: dt, or less while it grows back after a failed solve (a serialisable carry)."""

    dt: float
    step: float = field(default=None)
    successes: int = 0  # steps done since the last halving
    halved_steps: int = 0  # retries of a step with half its length

    def __post_init__(self):
        if self.step is None:
            self.step = self.dt

    def next_step(self, remaining: float) -> tuple[float, bool]:
        """The length of the next try towards a frame ``remaining`` away, and whether it lands on the frame."""
        last = remaining <= self.step * (1.0 + 1e-9)
        return (remaining if last else self.step), last

    def halve(self, h: float) -> float | None:
        """After a failed try of length h: the half to try next, or None at the floor dt / 2**MAX_HALVINGS."""
        if h <= self.dt * 0.5 ** MAX_HALVINGS * (1.0 + 1e-9):
            return None
        self.halved_steps += 1
        self.step, self.successes = 0.5 * h, 0
        return self.step

    def succeeded(self) -> None:
        """Count a successful step; every GROW_AFTER of them a halved step doubles back towards dt."""
        self.successes += 1
        if self.step < self.dt and self.successes % GROW_AFTER == 0:
            self.step = min(self.dt, 2.0 * self.step)


class DivergenceMonitor:
    """Says when a run has blown up: non-finite velocities at a step, or at a frame an energy that is not
    finite or has moved by ENERGY_GROWTH times the initial energy scale.

    Args:
        system: The system run (its energy scale: KE + each force's |potential|, floored at 1 J/kg of moving mass).
        state: The initial state.
        energy: The initial energy (J).
    """

    def __init__(self, system: System, state: State, energy: float):
        self.e0 = energy
        self.scale = _energy_scale(system, state)

    @staticmethod
    def after_step(state: State, stepper: Stepper | None = None) -> str | None:
        # v finite and the previous x finite imply x finite (x1 = x + h v1 or alike): check v
        """The reason a step diverged: ``state``'s velocities non-finite (None when they are finite); the
        ``stepper`` that made it may hold the sum of |v| from its update (``Stepper.v1_abs_sum``)."""
        if not sum_is_finite(state.v, None if stepper is None else stepper.v1_abs_sum(state.v)):
            return "positions or velocities became non-finite (NaN or infinity)"
        return None

    def at_frame(self, ke: float, pe: float) -> str | None:
        """The reason a frame diverged: its energy ``ke + pe`` (J) non-finite or moved too far (None otherwise)."""
        if not math.isfinite(ke + pe):
            return "the energy became non-finite"
        if abs(ke + pe - self.e0) > ENERGY_GROWTH * self.scale:
            return f"the energy grew by orders of magnitude (from {self.e0:.4g} J to {ke + pe:.4g} J)"
        return None


def _energy_scale(system: System, state: State) -> float:
    """KE + sum of |potential| of each force at the start, floored at 1 J/kg of moving mass."""
    scale = system.kinetic_energy(state.v)
    for f in system.forces:
        e = f.energy(state.x, state.t)
        if e is not None:
            scale += abs(e)
    return max(scale, float(np.sum(system.mass[system.free])) * 1.0, 1e-300)


@dataclass
class RunResult:
    """What a run did: its last state, the steps taken, the stepper's counters, the halvings and (with
    colliders) the contact stage's counts."""

    state: State
    steps: int
    stats: StepStats
    halved_steps: int
    contact: dict | None = None

    def statistics(self) -> dict:
        """The counters as summary.json has them."""
        out = {**self.stats.as_dict(), "halved_steps": self.halved_steps}
        if self.contact is not None:
            out["contact"] = dict(self.contact)
        return out


class StabilityWarning(UserWarning):
    """An explicit or mixed run's dt exceeds the scene's estimated stability limit."""


class Simulation:
    """Advances a System with an Integrator at step ``dt`` for ``duration`` seconds, recording frames.

    Frames are recorded at t = k / fps and at t = duration (``frame_times``). A step is shortened where
    needed to land exactly on a frame time.

    A step whose implicit solve fails (Newton or CG gives up) is retried from its start with half the
    step, down to dt/16 (``halved_steps``); the step then doubles back towards dt after every GROW_AFTER
    successful steps.

    ``dt = "auto"`` takes ``safety`` times the largest stable step estimated for the scene (Lanczos on
    M^-1 K and M^-1 C), at most a quarter frame. An explicit or mixed run whose dt exceeds its estimated
    limit warns (StabilityWarning) before it starts.

    Args:
        system: the System (finalized here if it is not yet).
        integrator: a name, a table ``{"name": ..., **parameters}`` or an Integrator
            ([``make_integrator``][inertia.integrators.base.make_integrator]).
        dt: the step, s, or ``"auto"``.
        duration: the simulated time, s.
        fps: recorded frames per second.
        solve: the implicit solver's settings, a ``SolveSettings`` or a dict of its scene
            keys (``inertia.solve.SOLVE_KEYS``).
        safety: the fraction of the stable step that ``dt = "auto"`` takes.

    Example:
        ```python
        rec = inertia.trajectory.MemoryRecorder(system, scene={}, settings={})
        result = inertia.Simulation(system, "trapezoidal", 1e-3, 2.0, 30).run(rec)
        traj = rec.trajectory()
        ```
    """

    def __init__(self, system: System, integrator, dt, duration: float, fps: float,
                 solve: dict | SolveSettings | None = None, safety: float = 0.5):
        for key, value in (("run.duration", duration), ("run.fps", fps)) + \
                (() if dt == "auto" else (("run.dt", dt),)):
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise SceneError(f"must be a positive finite number, got {value!r}", key=key)
        self.system = system.finalize()
        self.integrator: Integrator = make_integrator(integrator)
        if solve is not None:
            settings = solve if isinstance(solve, SolveSettings) else self.integrator.solve_settings.updated(solve)
            self.integrator = self.integrator.with_solve(settings)
        self.stepper: Stepper = self.integrator.bind(self.system)
        self.duration, self.fps = float(duration), float(fps)
        self.limits = None
        props = self.integrator.properties
        if dt == "auto" or math.isfinite(min(props.stability_omega_h, props.stability_Dh)):
            from .stability import auto_step, eigen_rates, step_limits
            self.limits = step_limits(self.system, self.integrator, eigen_rates(self.system))
        if dt == "auto":
            dt = auto_step(self.limits, self.fps, safety)
            if dt <= 0.0:
                raise SceneError(f"dt = \"auto\": {self.integrator.name} is unstable on this scene's springs "
                                 f"for every step; choose another integrator", key="run.dt")
        self.dt = float(dt)
        self.contact_stage = ContactStage(self.system)
        if self.limits is not None and self.dt > self.limits["dt_stable"]:
            warnings.warn(f"dt = {self.dt:g} s exceeds the estimated stability limit of {self.integrator.name} on "
                          f"this scene ({self.limits['dt_stable']:.3g} s: omega_max = "
                          f"{self.limits['omega_max']:.4g} rad/s, damping rate {self.limits['damping_rate_max']:.4g}"
                          f" 1/s); expect it to diverge", StabilityWarning, stacklevel=2)

    def run(self, recorder, progress: bool | None = None, state: State | None = None,
            resume: Checkpoint | None = None) -> RunResult:
        """Run from ``state`` (default the system's initial state), or continue from the checkpoint ``resume``.

        A resumed run is bit for bit the run that wrote the checkpoint. Every frame after it is recorded into
        ``recorder``, and a checkpoint every ``recorder.checkpoint_every`` frames and at the last. ``progress``: a
        bar on stderr (None: when stderr is a terminal). Raises DivergenceError (with the RunResult so far) when the
        run blows up.
        """
        system, stepper, stage = self.system, self.stepper, self.contact_stage
        if progress is None:
            progress = sys.stderr.isatty()
        times = frame_times(self.duration, self.fps)
        if resume is None:
            frame, steps, control = 0, 0, StepControl(self.dt)
            state = stepper.synchronize(stepper.start(system.initial_state() if state is None else state))
            stage.check_start(state)
            ke, pe = system.energy(state)
            monitor = DivergenceMonitor(system, state, ke + pe)
            if stage:
                recorder.append_events(Events.empty(system.dim))
            recorder.append(state, ke, pe)
        else:
            frame, steps, control, state, monitor = self._restore(resume)
        times = [t for t in times if t > state.t]
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=len(times), unit="frame", desc=self.integrator.name, file=sys.stderr, leave=False)
        every = recorder.checkpoint_every
        try:
            for k, target in enumerate(times, start=frame + 1):
                state, taken, events, message = self.advance(state, target, control)
                steps += taken
                if message is None:
                    state, ke, pe, message = self.at_frame(state, monitor)
                if message is not None:
                    raise self.divergence(state, steps, message, control)
                if stage:
                    recorder.append_events(events)
                recorder.append(state, ke, pe)
                if every and (k % every == 0 or target == times[-1]):
                    recorder.checkpoint(self._checkpoint(k, state, steps, control, monitor))
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
        return self._result(state, steps, control)

    def at_frame(self, state: State, monitor: DivergenceMonitor) -> tuple[State, float, float, str | None]:
        """A frame's state after ``advance``: v at the whole step (the contact stage's correction where the
        method estimates it), its kinetic and potential energy, and the monitor's reason where it diverged."""
        state = self.stepper.synchronize(state)
        if self.contact_stage and self.integrator.frame_velocity_estimated:
            state = self.contact_stage.at_frame(state)
        ke, pe = self.system.energy(state)
        return state, ke, pe, monitor.at_frame(ke, pe)

    def divergence(self, state: State, steps: int, message: str, control: StepControl) -> DivergenceError:
        """The error of a run that diverged at ``state`` after ``steps`` steps for the reason ``message``: it
        names the stiffest spring's stability limit and the step (the text ``inertia run`` prints). ``control``, the
        step controller, gives the result's halvings.
        """
        return DivergenceError(
            f"diverged at step {steps} (t = {state.t:.6g} s) with {self.integrator.name}: {message}. "
            + _capitalized(explain_limits(self.system, self.integrator, self.dt))
            + " Reduce dt or choose a more stable integrator.",
            step=steps, t=state.t, integrator=self.integrator.name, result=self._result(state, steps, control))

    def _checkpoint(self, frame, state, steps, control, monitor) -> Checkpoint:
        stage = self.contact_stage
        return Checkpoint(frame, state.copy(), asdict(control), steps, self.stepper.statistics().as_dict(),
                          dict(stage.counts) if stage else None, (monitor.e0, monitor.scale), self.stepper.memory())

    def take_over(self, other: "Simulation") -> None:
        """Continue what ``other`` (a simulation of the same particles) accumulated: the stepper's warm starts
        and counters, the contact stage's counts and the warnings it gave (inertia live's change of System)."""
        self.stepper.restore(other.stepper.memory(), other.stepper.statistics().as_dict())
        if self.contact_stage and other.contact_stage:
            self.contact_stage.counts.update(other.contact_stage.counts)
            self.contact_stage.warned |= other.contact_stage.warned

    def _restore(self, cp: Checkpoint):
        """(frame, steps, control, state, monitor) of a checkpoint, with the stepper and the contact stage
        taken back to it."""
        if abs(cp.control["dt"] - self.dt) > 0.0:
            raise SceneError(f"the checkpoint was written with dt = {cp.control['dt']!r}, not {self.dt!r}",
                             key="run.dt")
        self.stepper.restore(cp.solver, cp.stats)
        if cp.contact is not None:
            self.contact_stage.counts.update(cp.contact)
        monitor = DivergenceMonitor.__new__(DivergenceMonitor)
        monitor.e0, monitor.scale = cp.monitor
        return cp.frame, cp.steps, StepControl(**cp.control), cp.state.copy(), monitor

    def advance(self, state: State, target: float, control: StepControl):
        """Steps from ``state`` to the frame time ``target`` (s), each followed by the contact stage.

        ``control`` (the step controller) is updated as steps halve and grow back. Returns (the state there, the
        steps taken, the frame's events (the collisions and interference since the last frame and the contacts of
        its last step), None), or with the reason instead of None where it failed.
        """
        stage = self.contact_stage
        impacts: list[Events] = []
        touching = None
        steps = 0
        message = None
        while state.t < target and message is None:
            before = state
            h, last = control.next_step(target - state.t)
            state, h, last, message = self._try_step(before, h, last, control)
            if message is not None:
                break
            if stage:
                state, events = stage.apply(self.stepper, before, state, h)
                impacts.append(events.without(CONTACT))
                touching = events.only(CONTACT)
            if last:
                state = replace(state, t=target)
            steps += 1
            message = DivergenceMonitor.after_step(state, self.stepper)
        events = Events.concat(impacts + ([touching] if touching else []), self.system.dim) if stage else None
        return state, steps, events, message

    def _try_step(self, before: State, h: float, last: bool, control: StepControl):
        """One step from ``before``, retried in halves while the implicit solve fails: (the new state, the step
        taken, whether it landed on the frame, None), or (before, h, last, why) when it failed at the floor."""
        while True:
            try:
                state = self.stepper.step(before, h)
            except SolverError as exc:  # Newton or CG gave up: retry the first half of the step
                half = control.halve(h)
                if half is None:
                    return before, h, last, f"the implicit solve failed: {exc}"
                h, last = half, False
                continue
            control.succeeded()
            return state, h, last, None

    def _result(self, state: State, steps: int, control: StepControl) -> RunResult:
        stage = self.contact_stage
        return RunResult(state, steps, self.stepper.statistics(), control.halved_steps,
                         dict(stage.counts) if stage else None)


def _capitalized(text: str) -> str:
    return text[:1].upper() + text[1:]
