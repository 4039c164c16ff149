"""Gravity: uniform (F = m g), toward a fixed centre, and mutual between particles (equal and opposite)."""
from __future__ import annotations

import numpy as np

from .._checks import finite_vector, number
from ..errors import SceneError
from ._gravity_kernels import direct_energy, direct_forces
from ._tree import Octree
from .base import Force, clip_eigenvalues

#: mutual_gravity's methods (the scene key ``method``)
GRAVITY_METHODS = ("direct", "tree", "auto")
#: method = "auto" takes the tree from this many particles of the group on (the measured crossover,
#: docs/benchmarks.md)
TREE_FROM = 1000


def inverse_square_jacobian(r, coeff, eps2):
    """d/dr of F = -coeff r / s^3 with s^2 = |r|^2 + eps^2:  -coeff (I / s^3 - 3 r r^T / s^5).

    Args:
        r: separations (M, dim), m.
        coeff: the law's coefficient per separation (M,): G m_i m_j or GM m, N m^2.
        eps2: the softening squared, eps^2, m^2.

    Returns:
        The (M, dim, dim) blocks dF/dr, N/m.
    """
    dim = r.shape[1]
    s2 = np.einsum("ij,ij->i", r, r) + eps2
    s3 = s2 * np.sqrt(s2)
    rr = r[:, :, None] * r[:, None, :]
    return -coeff[:, None, None] * (np.eye(dim)[None] / s3[:, None, None] - 3.0 * rr / (s2 * s3)[:, None, None])


class Gravity(Force):
    """Uniform gravity: F = m g on every particle of ``group`` (all by default).

    Its potential energy is -sum m g . x; the force is constant, so it adds nothing to the Jacobians.

    Args:
        g: the gravitational acceleration, m/s^2, a vector of the scene's dimension (default: (0, -9.81, 0) in
            3-D, (0, -9.81) in 2-D: y is up).
        group: the particles it acts on: a group name, global particle indices, or None for every particle.

    Example:
        ```python
        system.add_force(inertia.Gravity())                      # 9.81 m/s^2 down y
        system.add_force(inertia.Gravity([0.0, -1.62, 0.0]))     # the Moon's
        ```
    """

    type_name = "gravity"
    linear_in_v = True

    def __init__(self, g=None, group=None):
        self._g = g
        self.group = group

    @classmethod
    def from_scene(cls, spec, system, base_dir=None):
        """A ``type = "gravity"`` table: its keys ``g`` and ``group`` (see Force.from_scene)."""
        return cls(spec.get("g"), spec.get("group"))

    def bind(self, system):
        """Check ``g`` against the system's dimension (default by it) and resolve the group (see Force.bind)."""
        super().bind(system)
        g = self._g if self._g is not None else ([0.0, -9.81, 0.0] if system.dim == 3 else [0.0, -9.81])
        self.g = finite_vector(g, system.dim, "g")
        self.idx = self._indices(system, self.group)
        self.sel = self._selector(self.idx, system.n)
        self._mg = system.mass[self.idx, None] * self.g[None, :]

    def add_forces(self, x, v, t, out):
        """Add m g to every particle of the group (see Force.add_forces)."""
        out[self.sel] += self._mg

    def energy(self, x, t):
        """The potential energy -sum m g . x, J (see Force.energy)."""
        return -float(np.sum(self._mg * x[self.idx]))

    def jacobian_blocks(self, x, v, t, mode="exact"):
        """No blocks: a constant force has zero Jacobians (see Force.jacobian_blocks)."""
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), None, None

    def hessian_bound(self):
        """No entries: a constant force has zero stiffness and damping (see Force.hessian_bound)."""
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), None, None

    def describe(self):
        """``{"type": "gravity", "g": [...]}`` (m/s^2), as the run's summary lists the forces."""
        return {"type": self.type_name, "g": self.g.tolist()}


class PointGravity(Force):
    """Orbital gravity toward a fixed centre: F = -G M0 m (x - x0)/|x - x0|^3 (optionally softened:
    |x - x0|^2 -> |x - x0|^2 + eps^2). ``GM`` is G M0.

    Its potential energy is -sum GM m / (|x - x0|^2 + eps^2)^0.5. The stiffness grows without bound near the
    centre, so it has no constant Hessian bound (``nonlinear_solver = "local_global"`` refuses it).

    Args:
        center: the fixed centre x0, m, a vector of the scene's dimension.
        GM: G M0, the centre's gravitational parameter, m^3/s^2 (> 0).
        softening: eps, m (0: the exact inverse-square law).
        group: the particles it acts on: a group name, global particle indices, or None for every particle.

    Example:
        ```python
        sun = inertia.PointGravity([0.0, 0.0], GM=4 * math.pi ** 2)   # a circular orbit at r = 1: period 1 s
        ```
    """

    type_name = "point_gravity"
    linear_in_v = True

    def __init__(self, center, GM, softening=0.0, group=None):
        self._center = center
        self.GM = number(GM, "GM", positive=True)
        self.eps2 = number(softening, "softening") ** 2
        self.group = group

    @classmethod
    def from_scene(cls, spec, system, base_dir=None):
        """A ``type = "point_gravity"`` table: its keys ``center``, ``GM``, ``softening`` and ``group`` (see
        Force.from_scene)."""
        return cls(spec["center"], spec["GM"], spec.get("softening", 0.0), spec.get("group"))

    def bind(self, system):
        """Check ``center`` against the system's dimension and resolve the group (see Force.bind)."""
        super().bind(system)
        self.center = finite_vector(self._center, system.dim, "center")
        self.idx = self._indices(system, self.group)
        self._coeff = self.GM * system.mass[self.idx]

    def _r(self, x):
        return x[self.idx] - self.center

    def add_forces(self, x, v, t, out):
        """Add -GM m r / s^3 (r = x - x0, s^2 = |r|^2 + eps^2) to every particle of the group (see
        Force.add_forces)."""
        r = self._r(x)
        s2 = np.einsum("ij,ij->i", r, r) + self.eps2
        out[self.idx] -= (self._coeff / (s2 * np.sqrt(s2)))[:, None] * r

    def energy(self, x, t):
        """The potential energy -sum GM m / (|x - x0|^2 + eps^2)^0.5, J (see Force.energy)."""
        r = self._r(x)
        return -float(np.sum(self._coeff / np.sqrt(np.einsum("ij,ij->i", r, r) + self.eps2)))

    def jacobian_blocks(self, x, v, t, mode="exact"):
        """One diagonal block dF_i/dx_i per particle of the group, no dF/dv; ``mode = "definite"`` drops the
        radial part, whose -dF/dx is negative (see Force.jacobian_blocks)."""
        blocks = inverse_square_jacobian(self._r(x), self._coeff, self.eps2)
        if mode == "definite":  # -dF/dx = GM m (I/s^3 - 3 r r^T/s^5) has a negative radial part: drop it
            blocks = clip_eigenvalues(blocks, hi=0.0)
        return self.idx, self.idx, blocks, None

    def describe(self):
        """``{"type": "point_gravity", "GM": ..., "center": [...]}`` (m^3/s^2, m), as the run's summary lists
        the forces."""
        return {"type": self.type_name, "GM": self.GM, "center": self.center.tolist()}


class MutualGravity(Force):
    """Gravity between every pair of particles of ``group``, equal and opposite:
    F_i = -sum_j G m_i m_j (x_i - x_j) / (|x_i - x_j|^2 + eps^2)^1.5.

    ``method`` = "direct" sums every pair (compiled, exact to rounding, with analytic Jacobians); "tree" takes
    a Barnes-Hut octree with monopole and quadrupole moments and opening angle ``theta`` (0 < theta <= 1;
    smaller is more accurate and slower): O(N log N), its energy the tree's potential, no Jacobian, so the
    implicit and mixed methods treat it explicitly (``Force.treated_explicitly``); "auto" takes the tree
    from TREE_FROM particles of the group on, direct summation below. A 2-D scene's tree is built in the plane
    z = 0 of the 3-D law.

    Args:
        G: the gravitational constant in the scene's units, m^3/(kg s^2) (> 0; default 1: scene units in
            which G = 1).
        softening: eps, m (0: the exact inverse-square law; close encounters then need small steps).
        group: the particles that attract each other: a group name, global particle indices, or None for
            every particle.
        method: "direct", "tree" or "auto".
        theta: the tree's opening angle, dimensionless (0 < theta <= 1).

    Example:
        ```python
        system.add_force(inertia.MutualGravity(G=1.0, softening=0.01, method="tree", theta=0.5))
        ```
    """

    type_name = "mutual_gravity"
    linear_in_v = True

    def __init__(self, G=1.0, softening=0.0, group=None, method: str = "auto", theta: float = 0.5):
        self.G = number(G, "G", positive=True)
        self.eps2 = number(softening, "softening") ** 2
        self.group = group
        if method not in GRAVITY_METHODS:
            raise SceneError(f"must be one of {', '.join(GRAVITY_METHODS)}, got {method!r}", key="method")
        self.method = method
        self.theta = number(theta, "theta", positive=True)
        if self.theta > 1.0:
            raise SceneError(f"must be at most 1 (a wider opening angle gives no error bound), got {theta!r}",
                             key="theta")

    @classmethod
    def from_scene(cls, spec, system, base_dir=None):
        """A ``type = "mutual_gravity"`` table: its keys ``G``, ``softening``, ``group``, ``method`` and
        ``theta`` (see Force.from_scene)."""
        return cls(spec.get("G", 1.0), spec.get("softening", 0.0), spec.get("group"), spec.get("method", "auto"),
                   spec.get("theta", 0.5))

    def bind(self, system):
        """Resolve the group and choose direct summation or the tree; with the tree the force is
        ``Force.treated_explicitly`` (see Force.bind)."""
        super().bind(system)
        self.idx = np.ascontiguousarray(self._indices(system, self.group), dtype=np.int64)
        self._m = np.ascontiguousarray(system.mass)
        # a group of one particle (or none) feels no mutual gravity: direct summation returns zero at once
        self.uses_tree = len(self.idx) > 1 and (self.method == "tree" or (self.method == "auto"
                                                                          and len(self.idx) >= TREE_FROM))
        self.treated_explicitly = self.uses_tree

    def _tree(self, x) -> Octree:
        p = x[self.idx]
        if p.shape[1] == 2:  # the plane z = 0 of the 3-D law
            p = np.column_stack([p, np.zeros(len(p))])
        return Octree(np.ascontiguousarray(p), self._m[self.idx], self.theta)

    def add_forces(self, x, v, t, out):
        """Add every particle's pull from the rest of the group, by direct summation or the tree (see
        Force.add_forces)."""
        if not self.uses_tree:
            direct_forces(x, self._m, self.idx, self.G, self.eps2, out)
            return
        acc, _ = self._tree(x).field(self.eps2, potential=False)
        out[self.idx] += (self.G * self._m[self.idx])[:, None] * acc[:, :x.shape[1]]

    def energy(self, x, t):
        """The potential energy -G sum_{i<j} m_i m_j / (|x_i - x_j|^2 + eps^2)^0.5, J; with the tree, the tree's
        approximation of it (see Force.energy)."""
        if not self.uses_tree:
            return direct_energy(x, self._m, self.idx, self.G, self.eps2)
        _, phi = self._tree(x).field(self.eps2, potential=True)
        return -0.5 * self.G * float(np.sum(self._m[self.idx] * phi))

    def jacobian_blocks(self, x, v, t, mode="exact"):
        """Dense in the group: K^2 blocks for its K particles (direct summation only).

        Args:
            x: positions (N, dim), m.
            v: velocities (N, dim), m/s (unused: gravity does not depend on them).
            t: time, s (unused).
            mode: as in Force.jacobian_blocks; "definite" gives zero blocks (self-gravity has no definite part
                worth keeping).

        Returns:
            ``(rows, cols, dFdx, None)``: the K (K - 1) blocks dF_i/dx_j of the group's K particles, i != j,
            then the K diagonal blocks, N/m.

        Raises:
            NotImplementedError: the force uses the tree (it gives no Jacobian and is treated explicitly).
        """
        if self.uses_tree:
            raise NotImplementedError("mutual_gravity with the tree gives no Jacobian (treated explicitly)")
        n, dim = x.shape
        k = len(self.idx)
        a, b = np.nonzero(~np.eye(k, dtype=bool))
        i, j = self.idx[a], self.idx[b]
        coeff = self.G * self._m[i] * self._m[j]
        off = -inverse_square_jacobian(x[i] - x[j], coeff, self.eps2)  # dF_i/dx_j
        diag = np.zeros((n, dim, dim))
        np.add.at(diag, i, -off)
        rows = np.concatenate([i, self.idx])
        cols = np.concatenate([j, self.idx])
        blocks = np.concatenate([off, diag[self.idx]])
        if mode == "definite":  # self-gravity has no definite part worth keeping: the solvers treat it explicitly
            blocks = np.zeros_like(blocks)
        return rows, cols, blocks, None

    def describe(self):
        """``{"type": "mutual_gravity", "G": ..., "particles": K, "method": "direct" | "tree"}`` (with ``theta``
        for the tree), as the run's summary lists the forces."""
        return {"type": self.type_name, "G": self.G, "particles": int(len(self.idx)),
                "method": "tree" if self.uses_tree else "direct", **({"theta": self.theta} if self.uses_tree else {})}
