"""The stepping contract: an Integrator describes a method, a Stepper steps it on one system.

Writing an integrator (everything the loop, the contact stage and the lab rely on; nothing else is probed):

1. Subclass [``Integrator``][inertia.integrators.base.Integrator] and set the class attributes ``name`` (the public
   name), ``family`` ("explicit", "implicit" or "mixed": implicit and mixed methods get an implicit solver), ``order``,
   ``properties`` (a [``ModelProblemLimits``][inertia.integrators.base.ModelProblemLimits]: what the method does on the
   three model problems; the lab, [``inertia.analysis``][inertia.analysis], measures the same quantities from your step
   code and the tests compare), ``equations`` (one line), and ``parameters`` (name ->
   [``Parameter``][inertia.integrators.base.Parameter]) if it takes any. ``order``, ``family`` and ``properties`` may be
   properties computed from the parameters (Newmark's are).
2. An Integrator is immutable: a description of a method (its parameters and, for implicit and mixed
   methods, ``solve_settings``: how its implicit updates are solved;
   [``Integrator.with_solve``][inertia.integrators.base.Integrator.with_solve] gives a copy with others), safe to share
   between runs and processes. Binding it to a system, [``Integrator.bind``][inertia.integrators.base.Integrator.bind],
   gives the [``Stepper``][inertia.integrators.base.Stepper], which owns everything a run accumulates: the implicit
   solver with its warm starts, buffers and the counters (``StepStats``).
3. Implement ``step(self, stepper, state, h) -> State``: the state after one step of length h. Evaluate
   forces only through ``stepper.acceleration(x, v, t)`` / ``stepper.force(x, v, t)`` (they are counted) and
   solve implicit updates with ``stepper.solve(ImplicitProblem(...), guess)``. Never mutate ``state``.
4. Everything the next step depends on is in the returned State: t, x, v and ``carried``, whose keys the
   class declares in ``carried`` (use the module's key constants where they fit: V_HALF, ACCELERATION,
   H_PREV). ``start(self, stepper, state)`` returns the first state with those keys (default: none).
5. ``synchronize(self, stepper, state)``: the state with v at the whole step, for recording (default: the
   state itself). A method whose State.v at frames is an estimate from the forces alone (not what it steps)
   sets ``frame_velocity_estimated = True``; the contact stage then corrects that estimate at frames.
6. What the contact stage needs. ``path(s0, s1, h)``: the step's two ends as velocities at known times
   ([``StepPath``][inertia.integrators.path.StepPath]; default: State.x and State.v at both ends). After the stage
   changed a step's end (an impact, a resting contact), the velocity change dv is added to State.v and to every carried
   key listed in ``carried_velocities``, and then ``after_jump(self, stepper, state)`` recomputes what the method
   carries that is a function of the state (default: nothing; Newmark and central differencing re-evaluate
   their carried acceleration a(x, v), staggered symplectic Euler its a(x, v_half)). Carried data that only
   warm-start a solve are left as they are. Where ``stepper.bounds_wanted`` (the stage applies colliders),
   ``step`` may pass ``stepper.keep_bounds`` the [``StepBounds``][inertia.integrators.path.StepBounds] of its
   step, computed in its own update (symplectic Euler's fused pass does); ``Stepper.path`` hands them to the
   stage for that very step (the same arrays and h) only. A method whose solve's position is the step's end,
   x0 + alpha u, declares it (``ImplicitProblem(chord=True)``, backward Euler); with contact_in_solve the
   particles that solve kept on their bounds reach the stage the same way, as
   [``StepPath.chord``][inertia.integrators.path.StepPath]; with friction_in_solve (for methods that set
   ``whole_step_solve``) the Stepper carries the stage's resting normal forces in
   ``State.carried[CONTACT_FORCE]`` for the next step's friction term and names the pairs that term covered as
   ``StepPath.frictionless``. A State's arrays are never written once made.
7. Register it with ``@register`` to reach it by name from scenes, the CLI and
   [``make_integrator``][inertia.integrators.base.make_integrator].
"""
from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass
from typing import Any, Callable, ClassVar

import numpy as np

from ..colliders.base import active_colliders
from ..errors import InertiaError, SceneError
from ..solve import ImplicitProblem, ImplicitSolver, SolveSettings
from ..stats import StepStats
from ..system import State, System
from .path import StepBounds, StepPath

ALWAYS = math.inf  # a limit that does not exist: stable / monotone for every step
NEVER = 0.0  # unstable / non-monotone for every step

#: keys of State.carried shared by the built-in methods
V_HALF = "v_half"  # the half-step velocity v_{n+1/2} a staggered method steps
ACCELERATION = "a"  # an acceleration the next step uses
H_PREV = "h_prev"  # the previous step's length, t_n - t_{n-1}
#: the normal forces (N, shape (N, colliders)) of the contact stage's resting contacts in the step just taken,
#: carried by the Stepper itself (not a method) with friction_in_solve: the next step's friction term's
CONTACT_FORCE = "contact_force"


@dataclass(frozen=True)
class ModelProblemLimits:
    """How a method behaves on the three model problems of docs/reference/integrators.md: a = g, a = -K x
    (omega = sqrt(K)) and a = -D v. Limits are in omega h and D h; ALWAYS = inf, NEVER = 0."""

    exact_constant_acceleration: bool
    stability_omega_h: float
    #: numerical damping of a = -K x below its limit: "none", "grows", "slight", "strong" or "some"
    damping: str
    stability_Dh: float
    monotone_Dh: float

    def as_dict(self) -> dict:
        """The limits as a plain dict (part of ``Integrator.describe``)."""
        return asdict(self)


@dataclass(frozen=True)
class Parameter:
    """A method parameter: its default, one line of documentation and an optional check that returns an
    error message for a bad value (None when it is fine)."""

    default: Any
    doc: str
    check: Callable[[Any], str | None] | None = None


class _Frozen(type):
    """Makes every Integrator immutable once its constructor has run."""

    def __call__(cls, *args, **kwargs):
        obj = super().__call__(*args, **kwargs)
        object.__setattr__(obj, "_frozen", True)
        return obj


class Integrator(metaclass=_Frozen):
    """One time-integration method for dx/dt = v, dv/dt = a(x, v, t) = M^-1 F (the contract is in the
    module docstring)."""

    name: ClassVar[str]
    order: ClassVar[int]
    family: ClassVar[str]
    staggered: ClassVar[bool] = False
    properties: ClassVar[ModelProblemLimits]
    equations: ClassVar[str] = ""
    parameters: ClassVar[dict[str, Parameter]] = {}
    #: the keys ``start`` puts in State.carried
    carried: ClassVar[tuple[str, ...]] = ()
    #: carried keys that are velocities: a contact's velocity change is added to them too
    carried_velocities: ClassVar[tuple[str, ...]] = ()
    #: State.v at frames is synchronize's estimate from the forces (contact then corrects it)
    frame_velocity_estimated: ClassVar[bool] = False
    #: each solve spans the whole interval of its velocity update (its c) and no force of a step reaches the
    #: next through what the method carries: friction_in_solve needs it (inertia.solve.friction)
    whole_step_solve: ClassVar[bool] = False

    def __init__(self, **params):
        unknown = sorted(set(params) - set(self.parameters))
        if unknown:
            known = ", ".join(self.parameters) or "none"
            raise SceneError(f"{self.name} has no parameter {unknown[0]!r} (parameters: {known})",
                             key=f"run.integrator.{unknown[0]}")
        for key, value in params.items():
            check = self.parameters[key].check
            problem = check(value) if check is not None else None
            if problem:
                raise SceneError(f"{self.name} {key}: {problem}", key=f"run.integrator.{key}")
        self._params = {**{k: p.default for k, p in self.parameters.items()}, **params}
        #: how the implicit updates are solved (implicit and mixed methods): part of the method, since an
        #: unconverged solve (a fixed Newton count, local/global iterations) is a different method
        self.solve_settings = SolveSettings()

    @property
    def params(self) -> dict:
        """The method's parameters (a copy: the Integrator itself never changes)."""
        return dict(self._params)

    def __setattr__(self, key, value):
        if getattr(self, "_frozen", False):
            raise AttributeError(f"an Integrator is an immutable description of a method; bind() it to a "
                                 f"system for the object that steps (cannot set {key!r})")
        object.__setattr__(self, key, value)

    def with_solve(self, settings: SolveSettings) -> "Integrator":
        """The same method with its implicit updates solved by ``settings``."""
        other = copy.copy(self)
        object.__setattr__(other, "solve_settings", settings)
        return other

    def bind(self, system: System) -> "Stepper":
        """The object that steps this method on ``system``."""
        return Stepper(self, system)

    # ---- the method (module docstring, items 3 to 6) ----------------------------------------------------
    def start(self, stepper: "Stepper", state: State) -> State:
        """The first state, with the keys this method carries (default: t, x and v only).

        Args:
            stepper: the Stepper running this method (for force evaluations and solves).
            state: the initial state.
        """
        return State(state.t, state.x, state.v)

    def step(self, stepper: "Stepper", state: State, h: float) -> State:  # pragma: no cover - abstract
        """The state after one step of length h; implemented by every method. Never mutates ``state``.

        Args:
            stepper: the Stepper: evaluate forces with ``stepper.acceleration(x, v, t)`` / ``stepper.force``,
                solve implicit updates with ``stepper.solve(ImplicitProblem(...), guess)``.
            state: the state at the start of the step (t in s, x in m, v in m/s, and the carried keys).
            h: the step, s.
        """
        raise NotImplementedError

    def synchronize(self, stepper: "Stepper", state: State) -> State:
        """The state with v at the whole step, for recording (default: the state itself).

        Args:
            stepper: the Stepper running this method.
            state: a state this method returned.
        """
        return state

    def path(self, s0: State, s1: State, h: float) -> StepPath:
        """The step's two ends as velocities at known times, for the contact stage (default: x and v at both).

        Args:
            s0: the state before the step.
            s1: the state after it.
            h: the step, s.
        """
        return StepPath(s0.x, s0.v, s1.x, s1.v)

    def after_jump(self, stepper: "Stepper", state: State) -> State:
        """What the method recomputes after the contact stage changed a step's end (default: nothing).

        Args:
            stepper: the Stepper running this method.
            state: the state with the impact's velocity change already added to v and ``carried_velocities``.
        """
        return state

    def describe(self) -> dict:
        """The method as ``inertia integrators --json`` prints it: name, order, family, equations, limits."""
        return {"name": self.name, "order": self.order, "family": self.family, "staggered": self.staggered,
                "equations": self.equations, **self.properties.as_dict(),
                "parameters": {k: {"default": p.default, "doc": p.doc} for k, p in self.parameters.items()}}


class Stepper:
    """An Integrator bound to one System: it steps, owns the implicit solver (implicit and mixed methods),
    the buffers and the counters, and answers the contact stage's questions for its method.

    Made by ``integrator.bind(system)``.

    Args:
        integrator: the method.
        system: the finalized System it steps.

    Example:
        ```python
        stepper = inertia.make_integrator("trapezoidal").bind(system)
        state = stepper.start(system.initial_state())
        state = stepper.step(state, 1e-3)
        stepper.statistics()      # force evaluations, Newton iterations, linear solves, ...
        ```
    """

    def __init__(self, integrator: Integrator, system: System):
        self.integrator = integrator
        self.system = system.finalize()
        self.stats = StepStats()
        self.solver = None if integrator.family == "explicit" else \
            ImplicitSolver(self.system, integrator.solve_settings, self.stats)
        if self.solver is not None and self.solver.settings.friction_in_solve and not integrator.whole_step_solve:
            takes = ", ".join(sorted(n for n, c in INTEGRATORS.items() if c.whole_step_solve))
            raise SceneError(f"friction_in_solve needs a method whose solve spans its whole velocity step "
                             f"({takes}); {integrator.name} carries part of a step's force to the next",
                             key="run.friction_in_solve")
        self._buffers: dict[str, np.ndarray] = {}
        self.bounds_wanted = bool(active_colliders(self.system.colliders))  # module docstring, item 6
        self._bounds: StepBounds | None = None  # those of the step returned last
        #: (x1, StepPath.chord, StepPath.frictionless) of the step returned last
        self._solved: tuple[np.ndarray, np.ndarray | None, np.ndarray | None] | None = None

    # ---- what step code uses ------------------------------------------------------------------------------
    def force(self, x, v, t, out=None) -> np.ndarray:
        """The total force on every particle, N (counted as one force evaluation).

        Args:
            x: positions (N, dim), m.
            v: velocities (N, dim), m/s.
            t: time, s.
            out: an (N, dim) array to write into (default: a new one).
        """
        self.stats.force_evaluations += 1
        return self.system.force(x, v, t, out)

    def acceleration(self, x, v, t, out=None) -> np.ndarray:
        """a = M^-1 F, m/s^2, pinned particles zero (counted as one force evaluation).

        Args:
            x: positions (N, dim), m.
            v: velocities (N, dim), m/s.
            t: time, s.
            out: an (N, dim) array to write into (default: a new one).
        """
        self.stats.force_evaluations += 1
        return self.system.acceleration(x, v, t, out)

    def solve(self, problem: ImplicitProblem, guess: np.ndarray | None = None, output: bool = False) -> np.ndarray:
        """The implicit update u of ``problem``, by the stepper's solver (Newton or local/global).

        Args:
            problem: the ImplicitProblem of the step.
            guess: the starting iterate (default: the solver's warm start).
            output: a solve made only to report a frame's state (counted apart).
        """
        if self.solver is None:
            raise InertiaError(f"{self.integrator.name} is declared explicit: it has no implicit solver")
        return self.solver.solve(problem, guess, output)

    def buffer(self, name: str, like: np.ndarray) -> np.ndarray:
        """A scratch array shaped like ``like``, reused from step to step (its contents are not kept).

        Args:
            name: the buffer's key (one per use).
            like: an array of the shape and dtype wanted.
        """
        buf = self._buffers.get(name)
        if buf is None or buf.shape != like.shape:
            buf = self._buffers[name] = np.empty_like(like)
        return buf

    # ---- the contract, for the loop ---------------------------------------------------------------------
    def start(self, state: State) -> State:
        """The first state of a run, with the keys the method carries.

        Args:
            state: the initial state (``system.initial_state()``).
        """
        return self.integrator.start(self, state)

    def step(self, state: State, h: float) -> State:
        """The state after one step of length h, s (the method's
        [``Integrator.step``][inertia.integrators.base.Integrator.step]).

        Args:
            state: the state at the start of the step.
            h: the step, s.
        """
        if self.solver is not None:
            self.solver.begin_step(state.x, state.t, state.carried.get(CONTACT_FORCE))
        self._bounds = self._solved = None
        new = self.integrator.step(self, state, h)
        if CONTACT_FORCE in new.carried:  # it describes one step only: a method that copies carried drops it
            new = State(new.t, new.x, new.v, {k: c for k, c in new.carried.items() if k != CONTACT_FORCE})
        if self.solver is not None:
            chord, frictionless = self.solver.chord, self.solver.frictionless
            if chord.size or len(frictionless):
                self._solved = (new.x, chord if chord.size else None, frictionless if len(frictionless) else None)
        return new

    def v1_abs_sum(self, v: np.ndarray) -> float | None:
        """``StepBounds.v1_abs_sum`` of the step returned last where v is its v1, else None."""
        return self._bounds.v1_abs_sum if self._bounds is not None and self._bounds.v1 is v else None

    def keep_bounds(self, bounds: StepBounds) -> None:
        """Called by a method's ``step``: the bounds of the step it is returning (module docstring, item 6)."""
        self._bounds = bounds

    def synchronize(self, state: State) -> State:
        """The state with v at the whole step, for recording (staggered methods carry v at half steps).

        Args:
            state: a state the stepper returned.
        """
        return self.integrator.synchronize(self, state)

    def path(self, s0: State, s1: State, h: float) -> StepPath:
        """The step's two ends as velocities at known times, for the contact stage.

        Args:
            s0: the state before the step.
            s1: the state after it.
            h: the step, s.
        """
        p, b, solved = self.integrator.path(s0, s1, h), self._bounds, self._solved
        b = b if b and b.of(p.x0, p.v0, p.x1, p.v1, h) else None
        c, f = solved[1:] if solved and solved[0] is p.x1 else (None, None)
        if b is None and c is None and f is None:
            return p
        return StepPath(p.x0, p.v0, p.x1, p.v1, p.lag0, p.lag1, b, c, f)

    @property
    def wants_contact_forces(self) -> bool:
        """Whether ``with_velocity_change`` wants the stage's resting normal forces (friction_in_solve)."""
        return self.solver is not None and self.solver.settings.friction_in_solve

    def with_velocity_change(self, state: State, x: np.ndarray, dv: np.ndarray,
                             contact_force: np.ndarray | None = None) -> State:
        """``state`` with positions x and the velocity change dv (module docstring, item 6); where
        ``wants_contact_forces``, carrying ``contact_force`` (N, shape (N, colliders)): the normal forces of
        the stage's resting contacts in that step."""
        carried = dict(state.carried)
        for key in self.integrator.carried_velocities:
            if key in carried:
                carried[key] = carried[key] + dv
        if contact_force is not None and self.wants_contact_forces:
            carried[CONTACT_FORCE] = contact_force
        return self.integrator.after_jump(self, State(state.t, x, state.v + dv, carried))

    def statistics(self) -> StepStats:
        """The counters so far, as a value."""
        return self.stats.copy()

    def memory(self) -> dict:
        """What the stepper carries from one step to the next besides the State (its solver's warm starts)."""
        return {} if self.solver is None else self.solver.memory()

    def restore(self, memory: dict, stats: dict) -> None:
        """Take up a checkpoint's [``memory``][inertia.integrators.base.Stepper.memory] and counters.

        Args:
            memory: what [``memory``][inertia.integrators.base.Stepper.memory] returned when the checkpoint was written.
            stats: the counters then, as a dict.
        """
        if self.solver is not None:
            self.solver.restore(memory)
        self.stats.__dict__.update({k: int(v) for k, v in stats.items()})


INTEGRATORS: dict[str, type[Integrator]] = {}

#: other names of registered methods, each the same method step for step (docs/cli.md): alias -> public name
ALIASES: dict[str, str] = {
    "leapfrog": "staggered_symplectic_euler",  # kick-drift-kick, as the seed writes it
    "velocity_verlet": "staggered_symplectic_euler",  # the same kicks and drifts, v reported at whole steps
    "euler_cromer": "symplectic_euler",  # v first, then x with the new v
    "explicit_euler": "forward_euler",
    "implicit_euler": "backward_euler",
}


def register(cls: type[Integrator]) -> type[Integrator]:
    """Class decorator: make ``cls`` available under ``cls.name`` in the API, scene files and CLI."""
    INTEGRATORS[cls.name] = cls
    return cls


def _unknown(name) -> SceneError:
    """The error for a name that is neither registered nor an alias, with the closest names."""
    import difflib
    close = difflib.get_close_matches(name, [*INTEGRATORS, *ALIASES], n=3) if isinstance(name, str) else []
    hint = f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""
    aliases = ", ".join(f"{a} ({c})" for a, c in ALIASES.items())
    return SceneError(f"unknown integrator {name!r}{hint}; known integrators: {', '.join(sorted(INTEGRATORS))}; "
                      f"aliases: {aliases}", key="run.integrator")


def make_integrator(spec) -> Integrator:
    """An Integrator from a name, an alias, a table with parameters, or an Integrator instance.

    Args:
        spec: a registered name or an alias of one (``ALIASES``: ``leapfrog``, ...), a dict
            ``{"name": ..., **parameters}`` (``{"name": "newmark", "beta": 0.3, "gamma": 0.6}``), or an
            Integrator (returned as it is).

    Raises:
        SceneError: an unknown name (with the closest names) or a bad parameter.

    Example:
        ```python
        inertia.make_integrator("leapfrog").name      # 'staggered_symplectic_euler'
        ```
    """
    if isinstance(spec, Integrator):
        return spec
    if isinstance(spec, dict):
        params = dict(spec)
        name = params.pop("name", None)
        if name is None:
            raise SceneError("an integrator table needs a name", key="run.integrator.name")
    else:
        name, params = spec, {}
    cls = INTEGRATORS.get(ALIASES.get(name, name)) if isinstance(name, str) else None
    if cls is None:
        raise _unknown(name)
    return cls(**params)
