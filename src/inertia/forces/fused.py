"""The common explicit case in one pass: pair springs, uniform gravity and drag on every particle, summed per
particle in the system's force order, and optionally symplectic Euler's update, in one compiled kernel.

[``FusedForces.of``][inertia.forces.fused.FusedForces.of] builds the plan when every force of a system is one of these
(at most one of each, exactly these classes, gravity and drag on all particles); otherwise the system sums its forces
one by one. The arithmetic is that of the separate kernels, term by term in the same order (the springs' per-spring pass
is shared), so the sum is the same to the bit; what the fusion saves is the passes over memory in between
(zeroing, the gravity, drag and update passes) and their thread starts."""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .._bounds import BOUND_SLICES, merge_bounds, reach_term
from .._parallel import builds, variant
from . import _kernels
from .drag import Drag
from .gravity import Gravity
from .springs import Springs

#: the kernels' codes for the terms, in the system's force order
SPRINGS, GRAVITY, DRAG = 0, 1, 2


@njit(cache=True, inline="always")
def _particle_force(i, v, terms, f, offsets, incident, mg, coeff, wind, three):
    """The total force on particle i: starting from zero, each term added in the order of ``terms``."""
    f0 = 0.0
    f1 = 0.0
    f2 = 0.0
    for term in terms:
        if term == SPRINGS:
            a0, a1, a2 = _kernels.spring_gather(i, f, offsets, incident, three)
            f0 += a0
            f1 += a1
            f2 += a2
        elif term == GRAVITY:
            f0 += mg[i, 0]
            f1 += mg[i, 1]
            if three:
                f2 += mg[i, 2]
        else:
            c = coeff[i]
            f0 -= c * (v[i, 0] - wind[0])
            f1 -= c * (v[i, 1] - wind[1])
            if three:
                f2 -= c * (v[i, 2] - wind[2])
    return f0, f1, f2


def _force(v, terms, f, offsets, incident, mg, coeff, wind, out):
    """out = the total force, particle by particle."""
    three = out.shape[1] == 3
    for i in prange(out.shape[0]):
        f0, f1, f2 = _particle_force(i, v, terms, f, offsets, incident, mg, coeff, wind, three)
        out[i, 0] = f0
        out[i, 1] = f1
        if three:
            out[i, 2] = f2


def _symplectic_euler(x, v, terms, f, offsets, incident, mg, coeff, wind, inv_mass, h, x_out, v_out):
    """Symplectic Euler with the total force, particle by particle: v1 = v + h M^-1 F; x1 = x + h v1."""
    n, dim = x.shape
    three = dim == 3
    for i in prange(n):
        f0, f1, f2 = _particle_force(i, v, terms, f, offsets, incident, mg, coeff, wind, three)
        w = h * inv_mass[i]
        vk = v[i, 0] + w * f0
        v_out[i, 0] = vk
        x_out[i, 0] = x[i, 0] + h * vk
        vk = v[i, 1] + w * f1
        v_out[i, 1] = vk
        x_out[i, 1] = x[i, 1] + h * vk
        if three:
            vk = v[i, 2] + w * f2
            v_out[i, 2] = vk
            x_out[i, 2] = x[i, 2] + h * vk


@njit(cache=True, inline="always")
def _bounded_update(x, v, x_out, v_out, i, k, w, fk, h):
    """Coordinate k of particle i's update, v_out = v + w f and x_out = x + h v_out; returns x there, the
    coordinate's term of the stage's reach sum (``_bounds.reach_term``) and |v_out|."""
    p = x[i, k]
    u = v[i, k]
    vk = u + w * fk
    v_out[i, k] = vk
    q = p + h * vk
    x_out[i, k] = q
    return p, reach_term(p, q, u, vk, h), abs(vk)


def _symplectic_euler_bounded(x, v, terms, f, offsets, incident, mg, coeff, wind, inv_mass, h, x_out, v_out,
                              parts, lo, hi):
    """_symplectic_euler in parts.shape[0] consecutive slices of the rows, each also writing the bounds of its
    step into its row of parts, as ``colliders._kernels.path_bounds`` computes them from (x, x_out, v, v_out)
    and lays them out for ``_bounds.merge_bounds``, which then merges them into lo and hi; and the sum of
    |v_out|'s entries (its column 2 dim + 1). Returns (the reach, that sum). Each slice indexes views of its
    rows from 0."""
    n, dim = x.shape
    three = dim == 3
    k = parts.shape[0]
    for c in prange(k):
        a = c * n // k
        b = (c + 1) * n // k
        xs, vs, xo, vo, ws = x[a:b], v[a:b], x_out[a:b], v_out[a:b], inv_mass[a:b]
        os = offsets[a:b + 1] if offsets.shape[0] > 1 else offsets
        ms = mg[a:b] if mg.shape[0] else mg
        cs = coeff[a:b] if coeff.shape[0] else coeff
        lo0 = lo1 = lo2 = math.inf
        hi0 = hi1 = hi2 = -math.inf
        s_max = 0.0
        speed = 0.0
        for i in range(b - a):
            f0, f1, f2 = _particle_force(i, vs, terms, f, os, incident, ms, cs, wind, three)
            w = h * ws[i]
            s = 0.0
            p0, r, u0 = _bounded_update(xs, vs, xo, vo, i, 0, w, f0, h)
            s += r
            p1, r, u1 = _bounded_update(xs, vs, xo, vo, i, 1, w, f1, h)
            s += r
            speed += u0 + u1
            lo0 = min(lo0, p0)
            hi0 = max(hi0, p0)
            lo1 = min(lo1, p1)
            hi1 = max(hi1, p1)
            if three:
                p2, r, u2 = _bounded_update(xs, vs, xo, vo, i, 2, w, f2, h)
                s += r
                speed += u2
                lo2 = min(lo2, p2)
                hi2 = max(hi2, p2)
            s_max = max(s_max, s)
        parts[c, 0] = lo0
        parts[c, 1] = lo1
        parts[c, dim] = hi0
        parts[c, dim + 1] = hi1
        if three:
            parts[c, 2] = lo2
            parts[c, 5] = hi2
        parts[c, 2 * dim] = math.sqrt(2.0 * s_max)
        parts[c, 2 * dim + 1] = speed
    reach = merge_bounds(parts, lo, hi)
    speed = 0.0
    for c in range(k):
        speed += parts[c, 2 * dim + 1]
    return reach, speed


_force_serial, _force_parallel = builds(_force, cache=True)
_se_serial, _se_parallel = builds(_symplectic_euler, cache=True)
_seb_serial, _seb_parallel = builds(_symplectic_euler_bounded, cache=True)


class FusedForces:
    """The forces of one system summed in one compiled pass per evaluation (module docstring). It reads the
    bound forces' own arrays at each call, so it sums exactly what their ``add_forces`` would.

    Build it with [of][inertia.forces.fused.FusedForces.of], which checks that the forces qualify;
    ``System.finalize`` does, and sets ``System.fused``.

    Args:
        system: the finalized system.
        forces: its bound forces, in the system's order (at most one Springs, Gravity and Drag each).
    """

    def __init__(self, system, forces):
        self.n = system.n
        self.dim = system.dim
        self.terms = np.array([SPRINGS if type(f) is Springs else GRAVITY if type(f) is Gravity else DRAG
                               for f in forces], dtype=np.int64)
        self.springs = next((f for f in forces if type(f) is Springs), None)
        self.gravity = next((f for f in forces if type(f) is Gravity), None)
        self.drag = next((f for f in forces if type(f) is Drag), None)
        self._none = (np.zeros((0, 3)), np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int32))
        self._no_mg = np.zeros((0, self.dim))
        self._no_drag = (np.zeros(0), np.zeros(self.dim))
        self._parts = np.empty((BOUND_SLICES, 2 * self.dim + 2))  # the bounded update's slices, reused
        springs = self.springs.count if self.springs is not None else 0
        #: loop iterations of one evaluation, for the serial/parallel rule
        self.work = max(self.n, springs)

    @classmethod
    def of(cls, system) -> "FusedForces | None":
        """The plan for a finalized ``system``, or None when one of its forces is not of the fused kinds.

        Args:
            system: a system whose forces are bound (``System.finalize`` calls this).
        """
        kinds = [type(f) for f in system.forces]
        if not kinds or any(kinds.count(k) > 1 for k in kinds):
            return None
        every = np.arange(system.n)
        for f in system.forces:
            if type(f) is Gravity and not isinstance(f.sel, slice):
                return None
            if type(f) is Drag and not np.array_equal(f.idx, every):
                return None
            if type(f) not in (Springs, Gravity, Drag):
                return None
        return cls(system, system.forces)

    def _arguments(self, x, v, t):
        """The kernels' arguments after ``terms``: the springs' per-spring forces (their pass 1, run here),
        gravity's m g and drag's coefficients and wind at t."""
        s = self.springs
        if s is not None:
            _kernels.spring_pass(x, v, s._pairs, s._constants, s.simple, s._spring_force)
            springs = (s._spring_force, s._offsets, s._incident)
        else:
            springs = self._none
        mg = self.gravity._mg if self.gravity is not None else self._no_mg
        drag = (self.drag.coeff, self.drag.wind.value(t)) if self.drag is not None else self._no_drag
        return (*springs, mg, *drag)

    def force(self, x, v, t, out=None) -> np.ndarray:
        """The total force (N, dim), N, at positions x (m), velocities v (m/s) and time t (s), written into
        ``out`` (a new array when None) and returned: what [System.force][inertia.system.System.force] returns,
        which calls it where ``System.fused`` is set."""
        if out is None:
            out = np.empty_like(x)
        kernel = variant(self.work, _force_serial, _force_parallel)
        kernel(v, self.terms, *self._arguments(x, v, t), out)
        return out

    def symplectic_euler(self, x, v, t, h, inv_mass, x_out, v_out, bounds=None) -> tuple[float, float] | None:
        """Symplectic Euler's step with the total force at (x, v, t): v_out = v + h M^-1 F, x_out = x + h v_out.

        Args:
            x: positions (N, dim), m.
            v: velocities (N, dim), m/s.
            t: time, s.
            h: the step, s.
            inv_mass: inverse masses (N,), 1/kg (0 for pinned particles).
            x_out: the (N, dim) buffer for the new positions, m.
            v_out: the (N, dim) buffer for the new velocities, m/s.
            bounds: None, or (lo, hi), two (dim,) arrays: the step's broad-phase bounds are computed in the
                same loop, exactly as ``colliders._kernels.step_bounds(x, x_out, v, v_out, h, lo, hi)``: the
                box of x into lo and hi, and the largest reach (m), returned with the sum of |v_out|'s entries.

        Returns:
            (the largest reach, m; the sum of |v_out|, m/s) with ``bounds``, else None.
        """
        args = (x, v, self.terms, *self._arguments(x, v, t), inv_mass, h, x_out, v_out)
        if bounds is None:
            variant(self.work, _se_serial, _se_parallel)(*args)
            return None
        return variant(self.work, _seb_serial, _seb_parallel)(*args, self._parts, *bounds)


__all__ = ["FusedForces"]
