"""Springs between particles, with simple or along-spring damping; anchors to targets (``.anchor``) share the law.

The law (zero and nonzero rest length, both dampings) lives in ``_kernels.spring_coefficients``; energy and
Jacobians below.
"""
from __future__ import annotations

import math

import numpy as np

from .._checks import per_item
from ..errors import SceneError, under_key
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
            # a zero-length spring's direction counts only where l^2 is a normal number (as in _kernels)
            c = np.where((l > 0) & (pos | (l * l >= _kernels.TINY)), D / Ls, 0.0)
            if mode == "exact":
                proj = eye - uu
                pdv = np.einsum("mab,mb->ma", proj, dv)
                udv = np.einsum("ma,ma->m", u, dv)
                jx = jx - (c / safe_l)[:, None, None] * (u[:, :, None] * pdv[:, None, :]
                                                         + udv[:, None, None] * proj)
            jv = -c[:, None, None] * uu
    return jx, jv


SCATTER_MODES = {"exact": 0, "symmetric": 1, "definite": 2, "velocity": 3}


def critical_damping(K, L, m1, m2=math.inf, damping_model: str = "along"):
    """The damping D that gives damping ratio 1 to one spring's stretching between masses m1 and m2.

    With reduced mass mu and linear stiffness k = K/L (K for L = 0), the critical coefficient is
    c = 2 sqrt(k mu), N s/m; along-spring damping (c = D/L, L taken as 1 for L = 0) takes D = c L, simple
    damping (c = D, which also damps the sideways motion) D = c. Scale it (0.1, say) for a good typical
    damping force, as the seed suggests; scenes say ``damping_ratio``.

    Args:
        K: the stiffness: N per unit strain for L > 0, N/m for L = 0 (> 0).
        L: the rest length, m (>= 0).
        m1: the mass of one end, kg.
        m2: the mass of the other end, kg (inf: a fixed point or an anchor's target).
        damping_model: "along" or "simple", as the spring's.

    Returns:
        The damping D (N s for along damping with L > 0, else N s/m), a float for numbers, else an array.
    """
    if damping_model not in DAMPING_MODELS:
        raise SceneError(f"damping_model must be one of {DAMPING_MODELS}, got {damping_model!r}",
                         key="damping_model")
    K, L, m1, m2 = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (K, L, m1, m2)))
    if np.any(~(K > 0)) or np.any(~(m1 > 0)) or np.any(~(m2 > 0)) or np.any(~(L >= 0)):
        raise SceneError("critical_damping needs K > 0, masses > 0 and L >= 0")
    with np.errstate(invalid="ignore"):
        mu = np.where(np.isinf(m2), m1, m1 * m2 / (m1 + m2))
    Ld = np.where(L > 0, L, 1.0)
    c = 2.0 * np.sqrt(K / Ld * mu)
    D = c * Ld if damping_model == "along" else c
    return float(D) if D.ndim == 0 else D


def _ref_indices(system, ref) -> list[int]:
    """The particles of a scene reference: a group name (all of it) or [group, index]."""
    if isinstance(ref, str):
        return list(system.group(ref))
    group, i = ref
    idx = system.group(group)
    if i >= len(idx):
        raise SceneError(f"group {group!r} has {len(idx)} particles, index {i} is out of range")
    return [int(idx[i])]


def _named_pairs(pairs) -> list | None:
    """The rows [group_a, index_a, group_b, index_b] of a Springs' ``pairs``, or None when it gives indices."""
    if not isinstance(pairs, (list, tuple)) or not any(
            isinstance(row, (list, tuple)) and len(row) > 0 and isinstance(row[0], str) for row in pairs):
        return None
    for k, row in enumerate(pairs):
        if not (isinstance(row, (list, tuple)) and len(row) == 4 and isinstance(row[0], str)
                and isinstance(row[2], str) and all(isinstance(row[c], (int, np.integer)) for c in (1, 3))):
            raise SceneError(f"a named spring is [group_a, index_a, group_b, index_b], got {row!r}",
                             key=f"pairs[{k}]")
    return [list(row) for row in pairs]


def _end_masses(system) -> np.ndarray:
    """Each particle's mass, infinite where pinned (for critical damping)."""
    return np.where(system.pinned, np.inf, system.mass)


class _SpringLaw(Force):
    """Shared parameters of pair springs and anchors."""

    linear_in_v = True  # the damping laws are linear in the velocities

    def _set_law(self, count, K, rest_length, damping, damping_model, damping_ratio):
        """Check and keep the law's parameters; ``damping_ratio`` (instead of ``damping``) becomes D at bind."""
        if damping_model not in DAMPING_MODELS:
            raise SceneError(f"damping_model must be one of {DAMPING_MODELS}, got {damping_model!r}",
                             key="damping_model")
        if damping is not None and damping_ratio is not None:
            raise SceneError("give damping or damping_ratio, not both", key="damping_ratio")
        self.K = per_item(K, count, "K", what="spring")
        self.D = per_item(0.0 if damping is None else damping, count, "damping", what="spring")
        self.damping_ratio = (None if damping_ratio is None
                              else per_item(damping_ratio, count, "damping_ratio", what="spring"))
        self.simple = damping_model == "simple"
        self.damping_model = damping_model
        self._rest = rest_length
        self.count = count

    def _resolve_rest(self, d0: np.ndarray, masses: list[np.ndarray]) -> None:
        """Rest lengths (a number, one per spring, or "initial": |d0|); D from the ratios and end ``masses`` (inf)."""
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
        if self.damping_ratio is not None:
            self.D = self.damping_ratio * self._critical(masses)
        pos = self.L > 0
        # the per-spring constants of _kernels.spring_coefficients:
        self._Kl = np.ascontiguousarray(np.where(pos, self.K, 0.0))  # K where L > 0, else 0
        self._invL = np.ascontiguousarray(inv)  # 1/L, 0 where L = 0
        self._Kz = np.ascontiguousarray(np.where(pos, 0.0, self.K))  # K where L = 0, else 0
        dL = self.D if self.simple else self.D * np.where(pos, inv, 1.0)
        self._dL = np.ascontiguousarray(dL)  # D/L; D where L = 0 or the damping is simple
        # the same four side by side, one row per spring, as the pair kernel reads them
        self._constants = np.ascontiguousarray(np.column_stack([self._Kl, self._invL, self._Kz, self._dL]))

    def _critical(self, masses: list[np.ndarray]) -> np.ndarray:
        """critical_damping of each spring between its end masses (an anchor's target: inf); 0 if it cannot move."""
        ends = [*masses, np.full(self.count, np.inf)][:2]
        m1, m2 = np.minimum(*ends), np.maximum(*ends)
        moves = (self.K > 0) & np.isfinite(m1)
        out = np.zeros(self.count)
        if np.any(moves):
            out[moves] = critical_damping(self.K[moves], self.L[moves], m1[moves], m2[moves], self.damping_model)
        return out

    def linear_coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """Per spring, the linear stiffness k = K/L (K for L = 0), N/m, and the damping coefficient, N s/m:
        D/L along the spring (D for L = 0 or simple damping). k I bounds -dF/dd at every length (axially k,
        laterally k (1 - L/l) < k) and the damping's -dF/d(dv) is c u u^T (along) or c I (simple)."""
        Ls = np.where(self.L > 0, self.L, 1.0)
        k = np.where(self.L > 0, self.K / Ls, self.K)
        c = self.D if self.simple else np.where(self.L > 0, self.D / Ls, self.D)
        return k, c

    def per_particle_rates(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Per particle, the sums of its springs' linear_coefficients k, N/m, and c, N s/m."""
        k, c = self.linear_coefficients()
        return self._per_particle(k, n), self._per_particle(c, n)

    def _per_particle(self, values, n):
        out = np.zeros(n)
        for col in self._endpoints():
            np.add.at(out, col, values)
        return out

    def describe(self) -> dict:
        """``{"type": ..., "count": springs, "damping_model": ...}``, as the run's summary lists the forces."""
        return {"type": self.type_name, "count": int(self.count), "damping_model": self.damping_model}


class Springs(_SpringLaw):
    """Springs between pairs of particles, equal and opposite: F_i = -F_j, d = x_i - x_j, l = |d|, u = d/l.

    L > 0: F_i = -K (l/L - 1) u; L = 0: F_i = -K d. Damping adds -(D/L) ((v_i - v_j) . u) u along the spring
    (L taken as 1 for L = 0) or, simple, -D (v_i - v_j).

    Args:
        pairs: (m, 2) global particle indices, or rows [group_a, index_a, group_b, index_b] (resolved at bind).
        K: stiffness, one number or one per spring: N per unit strain (L > 0), N/m (L = 0).
        rest_length: L, m: a number, one per spring, or "initial" (each spring's length at t = 0).
        damping: D (default 0): N s for along damping with L > 0, N s/m otherwise.
        damping_model: "along" (damps only the stretching) or "simple" (-D (v_i - v_j): damps rotation too).
        damping_ratio: instead of ``damping``: 1 = critical (critical_damping with each spring's K, L, masses).

    Example: ``inertia.Springs([[0, 1], [1, 2]], K=100.0, damping_ratio=0.1)``, two springs at 0.1 critical.
    """

    type_name = "springs"

    def scatter_jacobian(self, data, pos, x, v, t, cx, cv, mode="exact"):
        """The blocks of jacobian_blocks, computed and added in one compiled pass (see Force.scatter_jacobian)."""
        _kernels.spring_jacobian_scatter(data, pos, x, v, self._jac_pairs, self.K, self.L, self.D, self.simple,
                                         SCATTER_MODES[mode], cx, cv)

    def __init__(self, pairs, K, rest_length="initial", damping=None, damping_model="along", damping_ratio=None):
        self._named = _named_pairs(pairs)
        if self._named is not None:
            self.pairs = np.zeros((len(self._named), 2), dtype=np.int64)
        else:
            self.pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
            self._check_pairs()
        self._set_law(len(self.pairs), K, rest_length, damping, damping_model, damping_ratio)

    def _check_pairs(self):
        if np.any(self.pairs[:, 0] == self.pairs[:, 1]):
            raise SceneError("a spring joins a particle to itself", key="pairs")

    @classmethod
    def from_scene(cls, spec, system, base_dir=None):
        """A ``type = "springs"`` table; its ``pairs`` rows are [group_a, index_a, group_b, index_b]."""
        return cls(spec["pairs"], spec["K"], spec.get("rest_length", "initial"), spec.get("damping"),
                   spec.get("damping_model", "along"), spec.get("damping_ratio"))

    def _endpoints(self):
        return self.pairs[:, 0], self.pairs[:, 1]

    def bind(self, system):
        """Resolve named pairs, rest lengths and damping ratios; build the kernels' arrays (see Force.bind)."""
        super().bind(system)
        if self._named is not None:
            for k, (ga, ia, gb, ib) in enumerate(self._named):
                with under_key(f"pairs[{k}]"):
                    self.pairs[k] = _ref_indices(system, [ga, ia]) + _ref_indices(system, [gb, ib])
            self._check_pairs()
        if self.pairs.size and (self.pairs.min() < 0 or self.pairs.max() >= system.n):
            raise SceneError(f"spring endpoint out of range for {system.n} particles", key="pairs")
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        mass = _end_masses(system)
        self._resolve_rest(system.x0[i] - system.x0[j], [mass[i], mass[j]])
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
        """Add every spring's force to its two particles (see Force.add_forces)."""
        _kernels.spring_forces(x, v, self._pairs, self._constants, self.simple, self._spring_force,
                               self._offsets, self._incident, out)

    def energy(self, x, t):
        """sum K/(2L) (l - L)^2 (L > 0), K/2 l^2 (L = 0), J; damping stores none (see Force.energy)."""
        d = x[self.pairs[:, 0]] - x[self.pairs[:, 1]]
        return spring_energy(np.linalg.norm(d, axis=1), self.K, self.L)

    def jacobian_blocks(self, x, v, t, mode="exact"):
        """Four blocks per spring, at (i,i), (i,j), (j,j), (j,i) (see Force.jacobian_blocks)."""
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        jx, jv = spring_jacobian_blocks(x[i] - x[j], v[i] - v[j], self.K, self.L, self.D, self.simple, mode)
        rows, cols = pair_structure(i, j)
        return rows, cols, pair_blocks(jx), pair_blocks(jv if np.any(self.D) else None)

    def hessian_bound(self):
        """Each spring's linear_coefficients k and c at its four blocks (see Force.hessian_bound)."""
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        rows, cols = pair_structure(i, j)
        k, c = self.linear_coefficients()
        return rows, cols, pair_blocks(k), pair_blocks(c)

    def strain(self, x) -> np.ndarray:
        """|x_i - x_j|/L - 1 per spring with L > 0."""
        d = np.linalg.norm(x[self.pairs[:, 0]] - x[self.pairs[:, 1]], axis=1)
        pos = self.L > 0
        return d[pos] / self.L[pos] - 1.0


__all__ = ["Springs", "critical_damping", "spring_energy", "spring_jacobian_blocks"]
