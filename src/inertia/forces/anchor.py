"""Springs from particles to targets: fixed points or a keyframed path (a character's hand, the mouse), with the
springs' law (``.springs``)."""
from __future__ import annotations

import copy
import math
import numbers

import numpy as np

from ..errors import SceneError, under_key
from ..keyframes import Keyframes
from . import _kernels
from .springs import _end_masses, _ref_indices, _SpringLaw, spring_energy, spring_jacobian_blocks


def _is_ref(item) -> bool:
    """A group reference: a group name or [group, index] (as opposed to a global particle index)."""
    return isinstance(item, str) or (isinstance(item, (list, tuple)) and len(item) > 0 and isinstance(item[0], str))


def _named_particles(particles) -> list | None:
    """The group references of an Anchor's ``particles`` as a list, or None when it gives indices."""
    items = [particles] if isinstance(particles, str) else particles
    if not isinstance(items, (list, tuple)) or not any(_is_ref(item) for item in items):
        return None
    if not all(_is_ref(item) for item in items):
        raise SceneError("give group references (\"rope\", [\"rope\", 0]) or particle indices, not both; "
                         "one [group, index] goes in a list: [[\"rope\", 0]]", key="particles")
    for k, item in enumerate(items):
        if not isinstance(item, str) and (len(item) != 2 or not isinstance(item[1], (int, np.integer))):
            raise SceneError(f"a reference is a group name or [group, index], got {item!r}",
                             key=f"particles[{k}]")
    return list(items)


class Anchor(_SpringLaw):
    """Springs from particles to targets: fixed points, or a keyframed path (a character's hand, the mouse).

    Springs' law, the target as the other end (its velocity in the damping); by default the seed's F = -K (x - x0).

    Args:
        particles: global indices, or group references (a group name, [group, index] or a list of these).
        K: stiffness, one number or one per particle: N/m (L = 0), N per unit strain (L > 0).
        target: the fixed target x0, m: one dim-vector for every particle or one per particle.
        keyframes: instead of ``target``: a Keyframes path (t in s, m): one moving target for every particle.
        rest_length: L, m: a number, one per particle, or "initial" (the distance at t = 0).
        damping: D (default 0): N s/m, or N s for along damping with L > 0.
        damping_model: "along" (damps only the rate of stretching) or "simple" (-D (v - v_target)).
        damping_ratio: instead of ``damping``: 1 = critical (critical_damping with each particle's mass).
        between: (t_on, t_off), s: the springs act for t_on < t <= t_off only (t_off may be inf), switching on
            and off just after those times as a stepping keyframed path moves (inertia live's drags); None:
            always.
    """

    type_name = "anchor"

    def __init__(self, particles, K, target=None, keyframes: Keyframes | None = None, rest_length=0.0,
                 damping=None, damping_model="along", damping_ratio=None, between=None):
        if (target is None) == (keyframes is None):
            raise SceneError("an anchor needs exactly one of target or keyframes", key="target")
        if between is not None:
            if not (isinstance(between, (list, tuple)) and len(between) == 2
                    and all(isinstance(c, numbers.Real) and not isinstance(c, bool) for c in between)
                    and math.isfinite(between[0]) and between[0] < between[1]):
                raise SceneError(f"between must be [t_on, t_off] with t_on < t_off, s, got {between!r}",
                                 key="between")
            between = (float(between[0]), float(between[1]))
        self.between = between
        self._target = target
        self.path = keyframes
        self._law = (K, rest_length, damping, damping_model, damping_ratio)
        self._named = _named_particles(particles)
        if self._named is None:
            self.particles = np.asarray(particles, dtype=np.int64).ravel()
            self._set_law(len(self.particles), *self._law)
        else:
            self.particles = np.zeros(0, dtype=np.int64)
            self.count = None

    @classmethod
    def from_scene(cls, spec, system, base_dir=None):
        """A ``type = "anchor"`` table: ``particles`` group references, ``keyframes`` rows [t, x, y(, z)]."""
        path = None
        if "interpolation" in spec and "keyframes" not in spec:
            raise SceneError("interpolation is that of keyframes; a fixed target has none", key="interpolation")
        if "keyframes" in spec:
            with under_key("keyframes"):
                path = Keyframes.from_rows(spec["keyframes"], system.dim)
            path = Keyframes(path.times, path.values, spec.get("interpolation", "linear"))
        return cls(spec["particles"], spec["K"], spec.get("target"), path, spec.get("rest_length", 0.0),
                   spec.get("damping"), spec.get("damping_model", "along"), spec.get("damping_ratio"),
                   spec.get("between"))

    def _endpoints(self):
        return (self.particles,)

    def bind(self, system):
        """Resolve the particles, check the target, set rest lengths and damping (see Force.bind)."""
        super().bind(system)
        dim = system.dim
        if self._named is not None:
            particles = []
            for k, ref in enumerate(self._named):
                with under_key(f"particles[{k}]"):
                    particles += _ref_indices(system, ref)
            self.particles = np.asarray(particles, dtype=np.int64)
            self._set_law(len(self.particles), *self._law)
        if self.particles.size and (self.particles.min() < 0 or self.particles.max() >= system.n):
            raise SceneError(f"anchor particle out of range for {system.n} particles", key="particles")
        if self.path is None:
            tgt = np.asarray(self._target, dtype=float)
            if tgt.shape == (dim,):
                tgt = np.broadcast_to(tgt, (self.count, dim))
            if tgt.shape != (self.count, dim) or not np.all(np.isfinite(tgt)):
                raise SceneError(f"target must be one finite {dim}-vector or one per particle", key="target")
            self._fixed = np.ascontiguousarray(tgt, dtype=float)
        elif self.path.dim != dim:
            raise SceneError(f"keyframes must have {dim} coordinates", key="keyframes")
        self._resolve_rest(system.x0[self.particles] - self.target(0.0)[0], [_end_masses(system)[self.particles]])

    def target(self, t: float):
        """(positions, velocities) of the targets at time t, each (count, dim)."""
        if self.path is None:
            return self._fixed, np.zeros_like(self._fixed)
        shape = (self.count, self.path.dim)
        return (np.ascontiguousarray(np.broadcast_to(self.path.value(t), shape)),
                np.ascontiguousarray(np.broadcast_to(self.path.rate(t), shape)))

    def acting_always(self) -> "Anchor":
        """This anchor without its window (see Force.acting_always)."""
        if self.between is None:
            return self
        other = copy.copy(self)
        other.between = None
        return other

    def acts(self, t: float) -> bool:
        """Whether the springs act at time t, s (``between``)."""
        return self.between is None or self.between[0] < t <= self.between[1]

    def add_forces(self, x, v, t, out):
        """Add each particle's spring force toward its target at t, while it acts (see Force.add_forces)."""
        if not self.acts(t):
            return
        xt, vt = self.target(t)
        _kernels.anchor_add(x, v, self.particles, xt, vt, self._Kl, self._invL, self._Kz, self._dL,
                            self.simple, out)

    def energy(self, x, t):
        """The springs' potential, J, with the targets at t; 0 while they do not act (see Force.energy)."""
        if not self.acts(t):
            return 0.0
        xt, _ = self.target(t)
        return spring_energy(np.linalg.norm(x[self.particles] - xt, axis=1), self.K, self.L)

    def jacobian_blocks(self, x, v, t, mode="exact"):
        """One diagonal block per particle, zero while the springs do not act (see Force.jacobian_blocks)."""
        p = self.particles
        if not self.acts(t):
            zero = np.zeros((len(p), x.shape[1], x.shape[1]))
            return p, p, zero, (zero if np.any(self.D) else None)
        xt, vt = self.target(t)
        jx, jv = spring_jacobian_blocks(x[p] - xt, v[p] - vt, self.K, self.L, self.D, self.simple, mode)
        return p, p, jx, (jv if np.any(self.D) else None)

    def scatter_jacobian(self, data, pos, x, v, t, cx, cv, mode="exact"):
        """Nothing while the springs do not act, else Force.scatter_jacobian's blocks."""
        if self.acts(t):
            super().scatter_jacobian(data, pos, x, v, t, cx, cv, mode)

    def hessian_bound(self):
        """Each spring's linear_coefficients k and c on its particle (see Force.hessian_bound)."""
        k, c = self.linear_coefficients()
        return self.particles, self.particles, k, c


__all__ = ["Anchor"]
