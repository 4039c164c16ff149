"""The static model (System) and the changing state (State) of a particle system."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from ._checks import per_item
from .errors import SceneError
from .forces.fused import FusedForces

if TYPE_CHECKING:  # pragma: no cover
    from .forces.base import Force


@dataclass
class State:
    """t, positions x (N, dim) and velocities v (N, dim), float64; plus what a staggered method carries.

    ``carried`` holds per-method data (a half-step velocity, the previous step length, ...). Integrators read
    a State and return a new one, so a run can be checkpointed and restarted bit-identically.
    """

    t: float
    x: np.ndarray
    v: np.ndarray
    carried: dict = field(default_factory=dict)

    def copy(self) -> "State":
        """A deep copy: new x and v arrays and a new ``carried`` dict (its arrays copied too)."""
        return State(self.t, self.x.copy(), self.v.copy(),
                     {k: (c.copy() if isinstance(c, np.ndarray) else c) for k, c in self.carried.items()})


class System:
    """What does not change during a run: dimension, masses (inverse mass 0 = pinned), groups, forces.

    Build it with [``add_particles``][inertia.system.System.add_particles] (or the generators in ``inertia.bodies``) and
    [``add_force``][inertia.system.System.add_force], then [``finalize``][inertia.system.System.finalize] validates it
    once and lets each force precompute its index arrays.

    ``faces`` is the surface that outputs draw, (F, 4) int64 particle indices of quads with their corners in
    order round each; [``add_faces``][inertia.system.System.add_faces] records them (``bodies.add_grid`` its cloth's
    quads). It takes no part in the dynamics.
    """

    def __init__(self, dim: int = 3):
        if dim not in (2, 3):
            raise SceneError(f"dim must be 2 or 3, got {dim!r}", key="dim")
        self.dim = dim
        self._x: list[np.ndarray] = []
        self._v: list[np.ndarray] = []
        self._m: list[np.ndarray] = []
        self._pinned: list[np.ndarray] = []
        self.groups: dict[str, np.ndarray] = {}
        self.forces: list[Force] = []
        self.colliders: list = []
        self.faces = np.zeros((0, 4), dtype=np.int64)
        #: force index -> the scene key path that built it (``forces[2]``, ``grid[0]``), for error messages
        self.provenance: dict[int, str] = {}
        self.n = 0
        self.finalized = False
        #: the forces summed in one compiled pass (``inertia.forces.fused.FusedForces``), set by
        #: finalize where every force is of the kinds it fuses; None: summed force by force
        self.fused: FusedForces | None = None

    # ---- building -------------------------------------------------------------------------------------
    def add_particles(self, x, v=None, mass=1.0, pinned=(), name: str | None = None) -> np.ndarray:
        """Add a group of particles; returns their global indices.

        Args:
            x: positions, m: (count, dim), or one dim-vector for a single particle.
            v: velocities, m/s, of the shape of ``x`` (None: at rest).
            mass: kg per particle, > 0: one number for all or one per particle.
            pinned: indices into this group (negative from its end) of particles given infinite mass
                (inverse mass 0): forces do not move them.
            name: the group's name, for forces and scene references (None: unnamed).

        Returns:
            The global indices (count,) int64 of the new particles, in order.

        Raises:
            SceneError: after finalize, or for a wrong shape, non-finite values, a non-positive mass, a pinned
                index out of range or a group name used twice.

        Example:
            ```python
            system = inertia.System(dim=2)
            rope = system.add_particles([[0.0, 0.0], [0.1, 0.0]], mass=0.01, pinned=[0], name="rope")
            ```
        """
        if self.finalized:
            raise SceneError("cannot add particles after finalize()")
        x = np.array(x, dtype=float, ndmin=2)
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise SceneError(f"positions must be a list of {self.dim}-vectors, got shape {x.shape}", key="x")
        count = len(x)
        if count == 0:
            raise SceneError("a particle group needs at least one particle", key="x")
        v = np.zeros_like(x) if v is None else np.array(v, dtype=float, ndmin=2)
        if v.shape != x.shape:
            raise SceneError(f"velocities must have the shape of positions {x.shape}, got {v.shape}", key="v")
        m = per_item(mass, count, "mass", positive=True, what="particle")
        for label, arr in (("x", x), ("v", v)):
            if not np.all(np.isfinite(arr)):
                raise SceneError("must be finite numbers (found NaN or infinity)", key=label)
        pin = np.zeros(count, dtype=bool)
        pinned = np.asarray(pinned, dtype=int).ravel()
        if pinned.size and (pinned.min() < -count or pinned.max() >= count):
            raise SceneError(f"pinned index out of range for {count} particles", key="pinned")
        pin[pinned] = True
        idx = np.arange(self.n, self.n + count)
        if name is not None:
            if name in self.groups:
                raise SceneError(f"group name {name!r} is used twice", key="name")
            self.groups[name] = idx
        self._x.append(x)
        self._v.append(v)
        self._m.append(m)
        self._pinned.append(pin)
        self.n += count
        return idx

    def add_force(self, force: "Force", key: str | None = None) -> "Force":
        """Add a force; ``key`` is where it came from in a scene file (``forces[2]``), named in its errors."""
        if self.finalized:
            raise SceneError("cannot add forces after finalize()")
        if key is not None:
            self.provenance[len(self.forces)] = key
        self.forces.append(force)
        return force

    def key_of(self, force: "Force") -> str | None:
        """The scene key path of ``force`` (``forces[2]``), or None when it was not built from a scene."""
        for i, f in enumerate(self.forces):
            if f is force:
                return self.provenance.get(i)
        return None

    def add_faces(self, quads) -> None:
        """Record quads (F, 4) of global particle indices, corners in order round each, as surface to draw."""
        if self.finalized:
            raise SceneError("cannot add faces after finalize()")
        quads = np.asarray(quads, dtype=np.int64).reshape(-1, 4)
        if quads.size and (quads.min() < 0 or quads.max() >= self.n):
            raise SceneError(f"face index out of range for {self.n} particles", key="faces")
        self.faces = np.concatenate([self.faces, quads])

    def add_collider(self, collider):
        """Add a collider (``inertia.colliders``); returns it."""
        if self.finalized:
            raise SceneError("cannot add colliders after finalize()")
        if collider.dim != self.dim:
            raise SceneError(f"a {collider.dim}-D collider in a {self.dim}-D scene", key="colliders")
        self.colliders.append(collider)
        return collider

    def group(self, name: str) -> np.ndarray:
        """Global indices of a named group (raises a SceneError naming the known groups)."""
        try:
            return self.groups[name]
        except KeyError:
            raise SceneError(f"no particle group named {name!r}; groups are {sorted(self.groups)}") from None

    def finalize(self) -> "System":
        """Validate once and precompute derived data; idempotent. The mistakes of every force come in one
        SceneError (``SceneError.several``)."""
        if self.finalized:
            return self
        if self.n == 0:
            raise SceneError("the system has no particles")
        self.x0 = np.ascontiguousarray(np.concatenate(self._x))
        self.v0 = np.ascontiguousarray(np.concatenate(self._v))
        self.mass = np.concatenate(self._m)
        self.pinned = np.concatenate(self._pinned)
        self.inv_mass = np.where(self.pinned, 0.0, 1.0 / self.mass)
        self.free = ~self.pinned
        errors = []  # every force's mistake, raised together
        for f in self.forces:
            try:
                f.bind(self)
            except SceneError as exc:
                where = self.key_of(f)
                errors.append(exc if where is None else
                              SceneError(exc.message, key=f"{where}.{exc.key}" if exc.key else where))
        if errors:
            raise SceneError.several(errors)
        self.fused = FusedForces.of(self)
        self.finalized = True
        return self

    # ---- evaluation -----------------------------------------------------------------------------------
    def initial_state(self) -> State:
        """The state at t = 0 s: copies of the particles' initial positions (m) and velocities (m/s).

        Finalizes the system first (see [finalize][inertia.system.System.finalize]).
        """
        self.finalize()
        return State(0.0, self.x0.copy(), self.v0.copy())

    @property
    def linear_in_v(self) -> bool:
        """True when every force is F0(x, t) + C(x, t) v: the mixed methods then need one linear solve."""
        return all(f.linear_in_v for f in self.forces)

    def force(self, x, v, t, out=None, forces=None, accumulate: bool = False) -> np.ndarray:
        """Total force on every particle, N, summed force by force in the system's order (in one compiled
        pass, to the same bits, where ``fused`` is set and every force is summed).

        Args:
            x: positions (N, dim), m.
            v: velocities (N, dim), m/s.
            t: time, s.
            out: an (N, dim) buffer to write the force into (None: a new array).
            forces: the forces to sum, a subset of ``self.forces`` in its order (None: all of them).
            accumulate: add into ``out`` as it is instead of overwriting it (``out`` must be given).

        Returns:
            The forces (N, dim), N: ``out`` when given.
        """
        if forces is None:
            forces = self.forces
        if self.fused is not None and not accumulate and len(forces) == len(self.forces):
            return self.fused.force(x, v, t, out)
        if out is None:
            out = np.zeros_like(x)
        elif not accumulate:
            out[...] = 0.0
        for f in forces:
            f.add_forces(x, v, t, out)
        return out

    def acceleration(self, x, v, t, out=None) -> np.ndarray:
        """Accelerations a = M^-1 F, m/s^2 (pinned particles get zero).

        Args:
            x: positions (N, dim), m.
            v: velocities (N, dim), m/s.
            t: time, s.
            out: an (N, dim) buffer to write into (None: a new array).

        Returns:
            The accelerations (N, dim), m/s^2: ``out`` when given.
        """
        out = self.force(x, v, t, out)
        out *= self.inv_mass[:, None]
        return out

    def kinetic_energy(self, v) -> float:
        """Kinetic energy sum 1/2 m |v|^2 of the free particles, J (pinned ones count nothing).

        Args:
            v: velocities (N, dim), m/s.
        """
        return 0.5 * float(np.einsum("i,ij,ij->", self.mass * self.free, v, v))

    def potential_energy(self, x, t) -> float:
        """Sum of the potentials of the conservative forces, J (dissipative ones contribute nothing).

        Args:
            x: positions (N, dim), m.
            t: time, s (a keyframed anchor's target moves with it).
        """
        total = 0.0
        for f in self.forces:
            e = f.energy(x, t)
            if e is not None:
                total += e
        return total

    def energy(self, state: State) -> tuple[float, float]:
        """(kinetic, potential) energy of ``state``, J: [kinetic_energy][inertia.system.System.kinetic_energy]
        and [potential_energy][inertia.system.System.potential_energy].

        Args:
            state: the state (t in s, x in m, v in m/s).
        """
        return self.kinetic_energy(state.v), self.potential_energy(state.x, state.t)

    def jacobians(self, x, v, t) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """dF/dx and dF/dv of the total force, (N dim, N dim) sparse, row-major by particle.

        The reference (slow) assembly, force by force through CSR sums: only the tests use it, to check the
        fast paths against it (stability's Lanczos estimates)."""
        size = self.n * self.dim
        dfdx = sp.csr_matrix((size, size))
        dfdv = sp.csr_matrix((size, size))
        for f in self.forces:
            jx, jv = f.jacobians(x, v, t)
            if jx is not None:
                dfdx = dfdx + jx
            if jv is not None:
                dfdv = dfdv + jv
        return dfdx.tocsr(), dfdv.tocsr()

    def describe(self) -> dict:
        """A JSON-ready summary, as a run's summary lists it: dim, particle and pinned counts, each group's
        size, and each force's [describe][inertia.forces.base.Force.describe]. Needs a finalized system."""
        return {"dim": self.dim, "particles": self.n, "pinned": int(self.pinned.sum()),
                "groups": {k: int(len(v)) for k, v in self.groups.items()},
                "forces": [f.describe() for f in self.forces]}
