"""The Integrator interface, its self-description, and the registry of public names."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import ClassVar

from ..errors import SceneError
from ..system import State, System

ALWAYS = math.inf  # a limit that does not exist: stable / monotone for every step
NEVER = 0.0  # unstable / non-monotone for every step


@dataclass(frozen=True)
class TestProperties:
    """How a method behaves on the seed's three test equations (reference/integrators.md).

    Limits are in omega h (a = -K x, omega = sqrt(K)) and D h (a = -D v); ALWAYS = inf, NEVER = 0."""

    exact_constant_acceleration: bool
    stability_omega_h: float
    damping: str  # of a = -Kx below the limit: "none", "grows", "slight", "strong", "some"
    stability_Dh: float
    monotone_Dh: float

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class SolverStats:
    newton_iterations: int = 0
    local_global_iterations: int = 0
    linear_solves: int = 0
    linear_iterations: int = 0
    definite_fallbacks: int = 0
    factorizations: int = 0
    #: retries of a step with half its length because the implicit solve failed (Simulation, down to dt/16)
    halved_steps: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


class Integrator:
    """One time-integration method for dx/dt = v, dv/dt = a(x, v, t) = M^-1 F.

    Subclasses set the class attributes and implement :meth:`step` (and :meth:`start` when they carry data
    between steps, like the staggered methods). ``step`` returns a new State and never mutates its input.
    """

    name: ClassVar[str]
    order: ClassVar[int]
    family: ClassVar[str]  # "explicit" | "implicit" | "mixed"
    staggered: ClassVar[bool] = False
    properties: ClassVar[TestProperties]
    equations: ClassVar[str] = ""
    #: accepted keyword parameters with their defaults
    parameters: ClassVar[dict] = {}
    #: keys of ``State.carried`` that are velocities: a collision's velocity change is applied to them too
    carried_velocities: ClassVar[tuple] = ()
    #: the carried velocity the method steps, where State.v is only its synchronized estimate at frames
    stepping_velocity: ClassVar[str | None] = None

    def __init__(self, **params):
        unknown = sorted(set(params) - set(self.parameters))
        if unknown:
            known = ", ".join(self.parameters) or "none"
            raise SceneError(f"{self.name} has no parameter {unknown[0]!r} (parameters: {known})",
                             key=f"run.integrator.{unknown[0]}")
        self.params = {**self.parameters, **params}
        self.stats = SolverStats()
        self.output_solves = 0
        from ..solve import SolveSettings
        self.solve_settings = SolveSettings()

    def start(self, system: System, state: State) -> State:
        """Prepare what the method carries between steps (nothing by default)."""
        return state

    def step(self, system: System, state: State, h: float) -> State:  # pragma: no cover - abstract
        raise NotImplementedError

    def synchronize(self, system: System, state: State) -> State:
        """The state with v at the whole step, for recording (a method that keeps v at half steps computes
        it here; by default v already is)."""
        return state

    def describe(self) -> dict:
        return {"name": self.name, "order": self.order, "family": self.family, "staggered": self.staggered,
                "equations": self.equations, **self.properties.as_dict()}


INTEGRATORS: dict[str, type[Integrator]] = {}


def register(cls: type[Integrator]) -> type[Integrator]:
    """Class decorator: make ``cls`` available under ``cls.name`` in the API, scene files and CLI."""
    INTEGRATORS[cls.name] = cls
    return cls


def make_integrator(spec) -> Integrator:
    """An Integrator from a name, a table ``{name = ..., **parameters}``, or an Integrator instance."""
    if isinstance(spec, Integrator):
        return spec
    if isinstance(spec, dict):
        params = dict(spec)
        name = params.pop("name", None)
        if name is None:
            raise SceneError("an integrator table needs a name", key="run.integrator.name")
    else:
        name, params = spec, {}
    cls = INTEGRATORS.get(name)
    if cls is None:
        raise SceneError(f"unknown integrator {name!r}; known integrators: {', '.join(sorted(INTEGRATORS))}",
                         key="run.integrator")
    return cls(**params)
