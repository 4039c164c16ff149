"""Springs between particles and to fixed or moving targets, with simple or along-spring damping.

The law itself (zero and nonzero rest length, both dampings) lives in one place,
:func:`inertia.forces._kernels.spring_coefficients`; its energy and Jacobian blocks are below.
"""
from __future__ import annotations

import math

import numpy as np

from .._checks import per_item
from ..errors import SceneError, under_key
from ..keyframes import Keyframes
from . import _kernels
from .base import Force, pair_blocks, pair_structure

DAMPING_MODELS = ("along", "simple")


def spring_energy(l, K, L):
    """Potential of the law: K/(2L) (l - L)^2 for L > 0 (K per unit strain); K/2 l^2 for L = 0."""
    l = np.asarray(l, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.where(L > 0, 0.5 * K / np.where(L > 0, L, 1.0) * (l - L) ** 2, 0.5 * K * l * l)
    return float(np.sum(e))


def spring_jacobian_blocks(d, dv, K, L, D, simple: bool, mode: str = "exact"):
    """dF_i/dd and dF_i/d(dv) for m springs, shape (m, dim, dim), d = x_i - x_j, dv = v_i - v_j.

    L > 0: dF/dd = -(K/L) [(1 - L/l) I + (L/l) u u^T]; L = 0: -K I.
    along damping c = D/L: dF/dd = -(c/l) [u (P dv)^T + (u . dv) P], P = I - u u^T; dF/ddv = -c u u^T.
    simple damping: dF/ddv = -D I.
    mode "symmetric" drops the damping's dF/dd (the non-symmetric part); "definite" also clamps 1 - L/l at 0
    (a compressed spring keeps only its axial stiffness), so -dF/dd is positive semi-definite; "velocity"
    gives dF/ddv only (dF/dd None).
    """
    m, dim = d.shape
    eye = np.eye(dim)[None]
    l = np.linalg.norm(d, axis=1)
    safe_l = np.where(l > 0, l, 1.0)
    u = d / safe_l[:, None]
    uu = u[:, :, None] * u[:, None, :]
    pos = L > 0
    Ls = np.where(pos, L, 1.0)
    jx = None
    if mode != "velocity":
        ratio = np.where(pos & (l > 0), L / safe_l, 0.0)
        k = np.where(pos, K / Ls, K)
        lateral = np.maximum(1.0 - ratio, 0.0) if mode == "definite" else 1.0 - ratio
        jx = -k[:, None, None] * (lateral[:, None, None] * eye + ratio[:, None, None] * uu)
    jv = np.zeros((m, dim, dim))
    if np.any(D != 0):
        if simple:
            jv = -D[:, None, None] * np.broadcast_to(eye, (m, dim, dim))
        else:
            c = np.where(l > 0, D / Ls, 0.0)
            if mode == "exact":
                proj = eye - uu
                pdv = np.einsum("mab,mb->ma", proj, dv)
                udv = np.einsum("ma,ma->m", u, dv)
                jx = jx - (c / safe_l)[:, None, None] * (u[:, :, None] * pdv[:, None, :]
                                                         + udv[:, None, None] * proj)
            jv = -c[:, None, None] * uu
    return jx, jv


SCATTER_MODES = {"exact": 0, "symmetric": 1, "definite": 2, "velocity": 3}


def critical_damping(K: float, L: float, m1: float, m2: float = math.inf) -> float:
    """Along-spring damping D giving damping ratio 1 for one spring between masses m1, m2 (m2 = inf: to a
    fixed point). With reduced mass mu and linear stiffness k = K/L (K for L = 0), D/L = 2 sqrt(k mu).

    Multiply by a factor (0.1, say) for a good typical damping force, as the seed suggests."""
    if K <= 0 or m1 <= 0 or m2 <= 0 or L < 0:
        raise SceneError("critical_damping needs K > 0, masses > 0 and L >= 0")
    mu = m1 if math.isinf(m2) else m1 * m2 / (m1 + m2)
    Ld = L if L > 0 else 1.0
    k = K / Ld
    return 2.0 * math.sqrt(k * mu) * Ld


def _ref_indices(system, ref) -> list[int]:
    """The particles of a scene reference: a group name (all of it) or [group, index]."""
    if isinstance(ref, str):
        return list(system.group(ref))
    group, i = ref
    idx = system.group(group)
    if i >= len(idx):
        raise SceneError(f"group {group!r} has {len(idx)} particles, index {i} is out of range")
    return [int(idx[i])]


class _SpringLaw(Force):
    """Shared parameters of pair springs and anchors."""

    linear_in_v = True  # the damping laws are linear in the velocities

    def _set_law(self, count, K, rest_length, damping, damping_model):
        if damping_model not in DAMPING_MODELS:
            raise SceneError(f"damping_model must be one of {DAMPING_MODELS}, got {damping_model!r}",
                             key="damping_model")
        self.K = per_item(K, count, "K", what="spring")
        self.D = per_item(damping, count, "damping", what="spring")
        self.simple = damping_model == "simple"
        self.damping_model = damping_model
        self._rest = rest_length
        self.count = count

    def _resolve_rest(self, d0: np.ndarray) -> None:
        """Rest lengths from ``rest_length`` (a number, one per spring, or "initial": |d0|)."""
        if isinstance(self._rest, str):
            if self._rest != "initial":
                raise SceneError(f"rest_length must be a number or \"initial\", got {self._rest!r}",
                                 key="rest_length")
            pairs = np.column_stack([np.arange(len(d0)), len(d0) + np.arange(len(d0))])
            inv = _kernels.inverse_length(np.concatenate([d0, np.zeros_like(d0)]), pairs)
            if np.any(inv == 0):
                raise SceneError("rest_length = \"initial\" but a spring has zero initial length; "
                                 "give rest_length = 0 for a zero-rest-length spring", key="rest_length")
            self.L = 1.0 / inv
        else:
            self.L = per_item(self._rest, self.count, "rest_length", what="spring")
            inv = np.where(self.L > 0, 1.0 / np.where(self.L > 0, self.L, 1.0), 0.0)
        pos = self.L > 0
        # the per-spring constants of _kernels.spring_coefficients:
        self._Kl = np.ascontiguousarray(np.where(pos, self.K, 0.0))  # K where L > 0, else 0
        self._invL = np.ascontiguousarray(inv)  # 1/L, 0 where L = 0
        self._Kz = np.ascontiguousarray(np.where(pos, 0.0, self.K))  # K where L = 0, else 0
        dL = self.D if self.simple else self.D * np.where(pos, inv, 1.0)
        self._dL = np.ascontiguousarray(dL)  # D/L; D where L = 0 or the damping is simple
        # the same four side by side, one row per spring, as the pair kernel reads them
        self._constants = np.ascontiguousarray(np.column_stack([self._Kl, self._invL, self._Kz, self._dL]))

    def linear_coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """Per spring, the linear stiffness k = K/L (K for L = 0), N/m, and the damping coefficient, N s/m:
        D/L along the spring (D for L = 0 or simple damping). k I bounds -dF/dd at every length (axially k,
        laterally k (1 - L/l) < k) and the damping's -dF/d(dv) is c u u^T (along) or c I (simple)."""
        Ls = np.where(self.L > 0, self.L, 1.0)
        k = np.where(self.L > 0, self.K / Ls, self.K)
        c = self.D if self.simple else np.where(self.L > 0, self.D / Ls, self.D)
        return k, c

    def per_particle_rates(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Sums over each particle's springs of the linear stiffness k = K/L (K for L = 0) and of the linear
        damping coefficient (linear_coefficients)."""
        k, c = self.linear_coefficients()
        return self._per_particle(k, n), self._per_particle(c, n)

    def _per_particle(self, values, n):
        out = np.zeros(n)
        for col in self._endpoints():
            np.add.at(out, col, values)
        return out

    def describe(self) -> dict:
        return {"type": self.type_name, "count": int(self.count), "damping_model": self.damping_model}


class Springs(_SpringLaw):
    """Springs between pairs of particles, equal and opposite: F_i = -F_j (see spring_coefficients)."""

    type_name = "springs"

    def scatter_jacobian(self, data, pos, x, v, t, cx, cv, mode="exact"):
        """The blocks of jacobian_blocks, computed and added in one compiled pass."""
        _kernels.spring_jacobian_scatter(data, pos, x, v, self._jac_pairs, self.K, self.L, self.D, self.simple,
                                         SCATTER_MODES[mode], cx, cv)

    def __init__(self, pairs, K, rest_length="initial", damping=0.0, damping_model="along"):
        pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        if np.any(pairs[:, 0] == pairs[:, 1]):
            raise SceneError("a spring joins a particle to itself", key="pairs")
        self.pairs = pairs
        self._set_law(len(pairs), K, rest_length, damping, damping_model)

    @classmethod
    def from_scene(cls, spec, system, base_dir=None):
        """``pairs`` rows are [group_a, index_a, group_b, index_b]."""
        pairs = []
        for k, (ga, ia, gb, ib) in enumerate(spec["pairs"]):
            with under_key(f"pairs[{k}]"):
                pairs.append(_ref_indices(system, [ga, ia]) + _ref_indices(system, [gb, ib]))
        return cls(pairs, spec["K"], spec.get("rest_length", "initial"), spec.get("damping", 0.0),
                   spec.get("damping_model", "along"))

    def _endpoints(self):
        return self.pairs[:, 0], self.pairs[:, 1]

    def bind(self, system):
        super().bind(system)
        if self.pairs.size and (self.pairs.min() < 0 or self.pairs.max() >= system.n):
            raise SceneError(f"spring endpoint out of range for {system.n} particles", key="pairs")
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        self._resolve_rest(system.x0[i] - system.x0[j])
        # CSR adjacency for the gather: for each particle, its springs in spring order, s where it is the
        # first particle (force +f[s]) and -1 - s where it is the second (-f[s]).
        # The kernel sees the springs sorted by first particle (a particle's springs then sit together in
        # both passes); the public order of pairs, K, L is unchanged.
        n = system.n
        m = len(self.pairs)
        perm = np.lexsort((j, i))
        pi, pj = i[perm], j[perm]
        owner = np.concatenate([pi, pj])
        spring = np.concatenate([np.arange(m), np.arange(m)])
        code = np.concatenate([np.arange(m), -1 - np.arange(m)])
        order = np.lexsort((spring, owner))
        self._incident = np.ascontiguousarray(code[order], dtype=np.int32)
        self._offsets = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(owner, minlength=n), out=self._offsets[1:])
        self._pairs = np.ascontiguousarray(np.column_stack([pi, pj]), dtype=np.int32)
        self._constants = np.ascontiguousarray(self._constants[perm])
        self._spring_force = np.zeros((m, system.dim))  # scratch: each spring's force on its first particle
        self._jac_pairs = np.ascontiguousarray(self.pairs, dtype=np.int64)
        self.K, self.L, self.D = (np.ascontiguousarray(a, dtype=float) for a in (self.K, self.L, self.D))

    def add_forces(self, x, v, t, out):
        _kernels.spring_forces(x, v, self._pairs, self._constants, self.simple, self._spring_force,
                               self._offsets, self._incident, out)

    def energy(self, x, t):
        d = x[self.pairs[:, 0]] - x[self.pairs[:, 1]]
        return spring_energy(np.linalg.norm(d, axis=1), self.K, self.L)

    def jacobian_blocks(self, x, v, t, mode="exact"):
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        jx, jv = spring_jacobian_blocks(x[i] - x[j], v[i] - v[j], self.K, self.L, self.D, self.simple, mode)
        rows, cols = pair_structure(i, j)
        return rows, cols, pair_blocks(jx), pair_blocks(jv if np.any(self.D) else None)

    def hessian_bound(self):
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        rows, cols = pair_structure(i, j)
        k, c = self.linear_coefficients()
        return rows, cols, pair_blocks(k), pair_blocks(c)

    def strain(self, x) -> np.ndarray:
        """|x_i - x_j|/L - 1 per spring with L > 0."""
        d = np.linalg.norm(x[self.pairs[:, 0]] - x[self.pairs[:, 1]], axis=1)
        pos = self.L > 0
        return d[pos] / self.L[pos] - 1.0


class Anchor(_SpringLaw):
    """Springs from particles to targets: fixed points, or a keyframed path (a character's hand, the mouse).

    ``target`` is one point for every particle or one per particle; ``keyframes`` (a Keyframes path) moves a
    single target that every listed particle is attached to. The target's velocity enters the damping.
    Default rest length 0: the seed's F = -K (x - x0), K in N/m.
    """

    type_name = "anchor"

    def __init__(self, particles, K, target=None, keyframes: Keyframes | None = None, rest_length=0.0,
                 damping=0.0, damping_model="along"):
        self.particles = np.asarray(particles, dtype=np.int64).ravel()
        if (target is None) == (keyframes is None):
            raise SceneError("an anchor needs exactly one of target or keyframes", key="target")
        self._target = target
        self.path = keyframes
        self._set_law(len(self.particles), K, rest_length, damping, damping_model)

    @classmethod
    def from_scene(cls, spec, system, base_dir=None):
        """``particles`` lists group names or [group, index] references; ``keyframes`` rows [t, x, y(, z)]."""
        particles = []
        for k, ref in enumerate(spec["particles"]):
            with under_key(f"particles[{k}]"):
                particles += _ref_indices(system, ref)
        path = None
        if "keyframes" in spec:
            with under_key("keyframes"):
                path = Keyframes.from_rows(spec["keyframes"], system.dim)
        return cls(particles, spec["K"], spec.get("target"), path, spec.get("rest_length", 0.0),
                   spec.get("damping", 0.0), spec.get("damping_model", "along"))

    def _endpoints(self):
        return (self.particles,)

    def bind(self, system):
        super().bind(system)
        dim = system.dim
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
        self._resolve_rest(system.x0[self.particles] - self.target(0.0)[0])

    def target(self, t: float):
        """(positions, velocities) of the targets at time t, each (count, dim)."""
        if self.path is None:
            return self._fixed, np.zeros_like(self._fixed)
        shape = (self.count, self.path.dim)
        return (np.ascontiguousarray(np.broadcast_to(self.path.value(t), shape)),
                np.ascontiguousarray(np.broadcast_to(self.path.rate(t), shape)))

    def add_forces(self, x, v, t, out):
        xt, vt = self.target(t)
        _kernels.anchor_add(x, v, self.particles, xt, vt, self._Kl, self._invL, self._Kz, self._dL,
                            self.simple, out)

    def energy(self, x, t):
        xt, _ = self.target(t)
        return spring_energy(np.linalg.norm(x[self.particles] - xt, axis=1), self.K, self.L)

    def jacobian_blocks(self, x, v, t, mode="exact"):
        xt, vt = self.target(t)
        p = self.particles
        jx, jv = spring_jacobian_blocks(x[p] - xt, v[p] - vt, self.K, self.L, self.D, self.simple, mode)
        return p, p, jx, (jv if np.any(self.D) else None)

    def hessian_bound(self):
        k, c = self.linear_coefficients()
        return self.particles, self.particles, k, c


__all__ = ["Springs", "Anchor", "critical_damping", "spring_energy", "spring_jacobian_blocks"]
