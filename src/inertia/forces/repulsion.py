"""Repulsion (penalty) forces along a collider's normal: the seed's three laws, with Jacobians."""
from __future__ import annotations

import numpy as np

from .._checks import number
from ..errors import SceneError
from .base import Force, clip_eigenvalues

LAWS = ("penalty", "linear", "inverse")
#: below y = INVERSE_SWITCH * y0 the inverse law continues as its tangent there (force and Jacobian finite)
INVERSE_SWITCH = 1e-2


class Repulsion(Force):
    """A force repelling particles from a collider near (or inside) its surface: the seed's three laws.

    F = f(y, v_N) n at signed distance y = phi(x) - thickness from the collider, n its outward normal and
    v_N = (v - v_surface) . n, with extent y0:

    - ``penalty``:  f = -K y            for y < 0 (only inside);
    - ``linear``:   f = -K (y - y0) - D v_N       for y < y0;
    - ``inverse``:  f = K (1/y - 1/y0) - D v_N    for y_s < y < y0, continued below y_s = y0 / 100
      (``INVERSE_SWITCH``) by its tangent there, f(y_s) - K (y - y_s) / y_s^2: the force and its Jacobian stay
      finite and outward at and below the surface, and continuous (C1) at y_s. A step that lands a fast
      particle inside meets a spring of stiffness K / y_s^2 that pushes it back out: arriving with more than
      K (ln 100 + 1/2) of energy E, it dips about y_s sqrt(2 E / K) below the surface (an explicit method
      needs h < 2 y_s sqrt(m / K) there).

    Potential energies: K y^2 / 2, K (y - y0)^2 / 2 and K (ln(y0 / y) - (y0 - y) / y0) (continued below y_s by
    the quadratic of the tangent). Force objects like any other, so implicit methods take them into their
    Newton solve (dF/dx uses the Hessian of phi).

    Args:
        collider: the collider to repel from (``detection = "none"`` leaves only the force).
        law: ``"penalty"``, ``"linear"`` or ``"inverse"``.
        K: stiffness: N/m for penalty and linear, N m for inverse.
        D: damping of the normal velocity, N s/m (linear and inverse).
        extent: y0, m (> 0 for linear and inverse).
        group: the group it acts on (default every particle).
    """

    type_name = "repulsion"
    linear_in_v = True

    def __init__(self, collider, law="linear", K=1.0, D=0.0, extent=0.0, group=None):
        if law not in LAWS:
            raise SceneError(f"must be one of {', '.join(LAWS)}, got {law!r}", key="law")
        self.K, self.D, self.y0 = number(K, "K"), number(D, "D"), number(extent, "extent")
        if law != "penalty" and self.y0 <= 0:
            raise SceneError(f"the {law} law needs an extent > 0", key="extent")
        self.collider, self.law = collider, law
        self.group = group
        #: where the inverse law turns into its tangent, m
        self.ys = INVERSE_SWITCH * self.y0

    @classmethod
    def from_scene(cls, spec, system, base_dir=None):
        """The force of the table ``spec`` (``collider``: an index into ``system``'s colliders; ``base_dir`` unused)."""
        index = spec["collider"]
        if index >= len(system.colliders):
            raise SceneError(f"no collider {index}: the scene has {len(system.colliders)}", key="collider")
        return cls(system.colliders[index], spec.get("law", "linear"), spec["K"], spec.get("D", 0.0),
                   spec.get("extent", 0.0), spec.get("group"))

    def bind(self, system):
        """Resolve the group's particles on ``system`` (see Force.bind)."""
        super().bind(system)
        self.idx = np.ascontiguousarray(self._indices(system, self.group), dtype=np.int64)

    def _law(self, y):
        """(f, df/dy, active) of the elastic part."""
        K, y0 = self.K, self.y0
        if self.law == "penalty":
            active = y < 0.0
            return np.where(active, -K * y, 0.0), np.where(active, -K, 0.0), active
        if self.law == "linear":
            active = y < y0
            return np.where(active, -K * (y - y0), 0.0), np.where(active, -K, 0.0), active
        active = y < y0
        far = active & (y > self.ys)
        yf = np.where(far, y, 1.0)
        fs, dfs = K * (1.0 / self.ys - 1.0 / y0), -K / self.ys ** 2
        f = np.where(far, K * (1.0 / yf - 1.0 / y0), np.where(active, fs + dfs * (y - self.ys), 0.0))
        return f, np.where(far, -K / yf ** 2, np.where(active, dfs, 0.0)), active

    def _geometry(self, x, v, t):
        xi = x[self.idx]
        phi, n = self.collider.distance(xi, t)
        y = phi - self.collider.thickness
        vrel = v[self.idx] - self.collider.surface_velocity(xi, t)
        return xi, y, n, vrel

    def add_forces(self, x, v, t, out):
        """Add f n per particle at ``x``, ``v``, ``t`` into ``out`` (see Force.add_forces)."""
        _, y, n, vrel = self._geometry(x, v, t)
        f, _, active = self._law(y)
        if self.law != "penalty":
            f = f - np.where(active, self.D * np.einsum("ij,ij->i", vrel, n), 0.0)
        np.add.at(out, self.idx, f[:, None] * n)

    def energy(self, x, t):
        """The laws' potential energy (J) at ``x``, ``t`` (see Force.energy)."""
        phi, _ = self.collider.distance(x[self.idx], t)
        y = phi - self.collider.thickness
        K, y0 = self.K, self.y0
        if self.law == "penalty":
            e = np.where(y < 0, 0.5 * K * y * y, 0.0)
        elif self.law == "linear":
            e = np.where(y < y0, 0.5 * K * (y - y0) ** 2, 0.0)
        else:
            ys = self.ys
            yf = np.where(y > ys, y, 1.0)
            es = K * (np.log(y0 / ys) - (y0 - ys) / y0)
            d = y - ys
            below = es - K * (1.0 / ys - 1.0 / y0) * d + 0.5 * K / ys ** 2 * d * d
            e = np.where(y < y0, np.where(y > ys, K * (np.log(y0 / yf) - (y0 - yf) / y0), below), 0.0)
        return float(np.sum(e))

    def jacobian_blocks(self, x, v, t, mode="exact"):
        """One diagonal block per particle at ``x``, ``v``, ``t``, in ``mode`` (see Force.jacobian_blocks)."""
        xi, y, n, vrel = self._geometry(x, v, t)
        f, df, active = self._law(y)
        H = self.collider.hessian(xi, t)
        nn = n[:, :, None] * n[:, None, :]
        D = self.D if self.law != "penalty" else 0.0
        vn = np.einsum("ij,ij->i", vrel, n)
        ftot = f - np.where(active, D * vn, 0.0)
        # d/dx [f(y) n - D (vrel . n) n] = f' n n^T + (f - D v_N) H - D n (H vrel)^T
        jx = df[:, None, None] * nn + ftot[:, None, None] * H
        if D and mode == "exact":
            jx = jx - D * n[:, :, None] * np.einsum("kij,kj->ki", H, vrel)[:, None, :]
        jx = np.where(active[:, None, None], jx, 0.0)
        if mode != "exact":
            jx = 0.5 * (jx + jx.transpose(0, 2, 1))
        if mode == "definite":  # keep -dF/dx positive semi-definite
            jx = -clip_eigenvalues(-jx, lo=0.0)
        jv = np.where(active[:, None, None], -D * nn, 0.0) if D else None
        return self.idx, self.idx, jx, jv

    def describe(self):
        """The law and its parameters (see Force.describe)."""
        return {"type": self.type_name, "law": self.law, "K": self.K, "D": self.D, "extent": self.y0}
