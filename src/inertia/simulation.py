"""The simulation loop: fixed step, frames at exact multiples of 1/fps, divergence detection."""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from .contact import CONTACT, ContactStage, Events
from .errors import DivergenceError, SceneError
from .integrators import Integrator, make_integrator
from .solve import SOLVE_KEYS, SolverError
from .stability import explain_limits
from .system import State, System

#: a run has diverged when |E - E0| exceeds this many times the initial energy scale
ENERGY_GROWTH = 1e6
#: a step whose implicit solve fails is retried with half the step, down to dt / 2**MAX_HALVINGS
MAX_HALVINGS = 4
#: ... and the step doubles back towards dt after every GROW_AFTER successful steps (at once, every failed
#: try of the longer step costs a Newton solve: on hang-1s n=64 nearly every step failed once at dt)
GROW_AFTER = 4


@dataclass
class RunResult:
    state: State
    steps: int
    frames: int
    wall_s: float
    diverged: bool
    message: str | None


def _capitalized(text: str) -> str:
    return text[:1].upper() + text[1:]


def frame_count(duration: float, fps: float) -> int:
    """Frames at t = k / fps for k = 0 .. floor(duration fps), the first at t = 0."""
    return int(math.floor(duration * fps + 1e-9)) + 1


def _energy_scale(system: System, state: State) -> float:
    """KE + sum of |potential| of each force at the start, floored at 1 J/kg of moving mass."""
    scale = system.kinetic_energy(state.v)
    for f in system.forces:
        e = f.energy(state.x, state.t)
        if e is not None:
            scale += abs(e)
    return max(scale, float(np.sum(system.mass[system.free])) * 1.0, 1e-300)


class StabilityWarning(UserWarning):
    """An explicit or mixed run's dt exceeds the scene's estimated stability limit."""


class Simulation:
    """Advances a System with an Integrator at step ``dt`` for ``duration`` seconds, recording frames at
    ``fps``. A step is shortened where needed to land exactly on a frame time.

    A step whose implicit solve fails (Newton or CG gives up) is retried from its start with half the
    step, down to dt/16, each retry counted in the integrator's ``halved_steps``; the step then doubles
    back towards dt after every GROW_AFTER (4) successful steps.

    ``dt = "auto"`` takes ``safety`` times the largest stable step estimated for the scene (Lanczos on
    M^-1 K and M^-1 C), at most a quarter frame. An explicit or mixed run whose dt exceeds its estimated
    limit warns (StabilityWarning) before it starts. ``solve`` sets the implicit solver (SOLVE_KEYS:
    linear_solver, jacobian, newton_rtol, newton_max_iterations, newton_fixed_iterations, nonlinear_solver,
    local_global_iterations, local_global_history)."""

    def __init__(self, system: System, integrator, dt, duration: float, fps: float, solve: dict | None = None,
                 safety: float = 0.5):
        for key, value in (("run.duration", duration), ("run.fps", fps)) + \
                (() if dt == "auto" else (("run.dt", dt),)):
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise SceneError(f"must be a positive finite number, got {value!r}", key=key)
        self.system = system.finalize()
        self.integrator: Integrator = make_integrator(integrator)
        for key, value in (solve or {}).items():
            if key not in SOLVE_KEYS:
                raise SceneError(f"unknown solver setting; known: {', '.join(SOLVE_KEYS)}", key=f"run.{key}")
            setattr(self.integrator.solve_settings, key, value)
        self.integrator.solve_settings.check()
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
            import warnings
            warnings.warn(f"dt = {self.dt:g} s exceeds the estimated stability limit of {self.integrator.name} on "
                          f"this scene ({self.limits['dt_stable']:.3g} s: omega_max = "
                          f"{self.limits['omega_max']:.4g} rad/s, damping rate {self.limits['damping_rate_max']:.4g}"
                          f" 1/s); expect it to diverge", StabilityWarning, stacklevel=2)

    def run(self, recorder, progress: bool | None = None, state: State | None = None) -> RunResult:
        system, integ, dt = self.system, self.integrator, self.dt
        if progress is None:
            progress = sys.stderr.isatty()
        frames = frame_count(self.duration, self.fps)
        stage = self.contact_stage
        impacts: list = []  # collision and interference events since the last frame
        touching = None  # the contact events of the last step
        state = integ.start(system, system.initial_state() if state is None else state)
        state = integ.synchronize(system, state)
        ke, pe = system.energy(state)
        e0, scale = ke + pe, _energy_scale(system, state)
        if stage:
            recorder.append_events(Events.empty(system.dim))
        recorder.append(state, ke, pe)
        steps = 0
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=frames - 1, unit="frame", desc=integ.name, file=sys.stderr, leave=False)
        start = time.perf_counter()
        message = None
        step = dt  # the step tried next: dt, or less while it grows back after a failed solve
        successes = 0  # steps done since the last halving
        try:
            for k in range(1, frames):
                target = k / self.fps
                while state.t < target:
                    remaining = target - state.t
                    last = remaining <= step * (1.0 + 1e-9)
                    h = remaining if last else step
                    before = state
                    for _ in range(MAX_HALVINGS + 1):  # h <= dt halves down to dt / 2**MAX_HALVINGS
                        try:
                            state = integ.step(system, before, h)
                            break
                        except SolverError as exc:  # Newton or CG gave up: retry the first half of the step
                            if h <= dt * 0.5 ** MAX_HALVINGS * (1.0 + 1e-9):
                                message = f"the implicit solve failed: {exc}"
                                break
                            integ.stats.halved_steps += 1
                            h, last = 0.5 * h, False
                            step, successes = h, 0
                    if message is not None:
                        break
                    successes += 1
                    if step < dt and successes % GROW_AFTER == 0:  # after a halving the step grows back
                        step = min(dt, 2.0 * step)
                    if stage:
                        state, events = stage.apply(integ, before, state, h)
                        impacts.append(events.without(CONTACT))
                        touching = events.only(CONTACT)
                    if last:
                        state.t = target
                    steps += 1
                    # v finite and the previous x finite imply x finite (x1 = x + h v1 or alike): check v
                    if not math.isfinite(float(np.sum(state.v))):
                        message = "positions or velocities became non-finite (NaN or infinity)"
                        break
                if message is None:
                    state = integ.synchronize(system, state)
                    if stage and integ.stepping_velocity:  # State.v is an estimate there, not stepped
                        state = stage.at_frame(state)
                    ke, pe = system.energy(state)
                    if not math.isfinite(ke + pe):
                        message = "the energy became non-finite"
                    elif abs(ke + pe - e0) > ENERGY_GROWTH * scale:
                        message = (f"the energy grew by orders of magnitude (from {e0:.4g} J to "
                                   f"{ke + pe:.4g} J)")
                if message is not None:
                    raise DivergenceError(
                        f"diverged at step {steps} (t = {state.t:.6g} s) with {integ.name}: {message}. "
                        + _capitalized(explain_limits(system, integ, dt))
                        + " Reduce dt or choose a more stable integrator.",
                        step=steps, t=state.t, integrator=integ.name)
                if stage:
                    recorder.append_events(Events.concat(impacts + ([touching] if touching else []), system.dim))
                    impacts = []
                recorder.append(state, ke, pe)
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
        wall = time.perf_counter() - start
        return RunResult(state, steps, frames, wall, False, None)
