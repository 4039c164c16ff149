"""Coulomb friction of resting contacts inside the implicit solve (``friction_in_solve``).

The contact stage (inertia.contact) applies friction after the solve, a velocity change bounded by mu times
the normal one. With stiff springs an implicit solve moves a resting particle only by what its springs relax
within the step; the stage's friction cancels that motion, and a compressed spring stays frozen whatever its
force, which no Coulomb contact with that normal force could hold. With ``friction_in_solve`` the friction of
the last step's contacts is a term of the solve's residual:

    R_i(u) += mu_i j_i f1(|w_i|) w_i / |w_i|,    w_i = (I - n_i n_i^T) (u_i - v_s),

for each free particle touching a collider at the step's start (the first it touches: normal n_i, surface
velocity v_s, kinetic coefficient mu_i) whose normal velocity the stage raised in the step before by
j_i / m_i > 0 (j_i: that normal impulse, kg m/s, lagged by one step, as IPC lags its normal forces; Li et
al. 2020). f1 is IPC's mollifier, f1(s) = 2 s / eps - s^2 / eps^2 below eps = ``SMOOTHING``, 1 above:
sticking is a stiff viscous term below eps, and there is no separate static coefficient. The term is the
gradient of the dissipation potential mu j f0(|w|) (f0' = f1), so its Jacobian is symmetric positive
semi-definite (the Newton solves add it; local/global's constant bound leaves it out). In that step the stage
applies no friction to these particles (``StepPath.frictionless``): it still does their normal response, and
friction for every other contact (impacts, a particle's first step on a surface)."""
from __future__ import annotations

import numpy as np

from .._vec import dot, norm
from ..colliders.base import active_colliders
from ..response import contact_skin

#: eps of f1 (m/s): the tangential speed below which friction is viscous rather than at its Coulomb bound
SMOOTHING = 1e-3


class SolveFriction:
    """The friction term of one step's solves (module docstring).

    Args:
        system: The particle system (its colliders with detection other than ``"none"``, as the stage's).
        free: The free particles' indices (the residual's rows).
    """

    def __init__(self, system, free: np.ndarray):
        self.colliders = active_colliders(system.colliders)
        self.free = free
        self.mass = system.mass
        self._row = np.full(system.n, -1, dtype=np.int64)
        self._row[free] = np.arange(len(free))
        self.begin(system.x0, 0.0, None)

    def begin(self, x: np.ndarray, t: float, contact_dv: np.ndarray | None) -> None:
        """The step starting at positions ``x`` (m) and time ``t`` (s), after a step whose contact stage changed
        the velocities by ``contact_dv`` (m/s, shape (N, dim); None: by nothing): its frictional contacts."""
        dim = x.shape[1]
        rows, normals, surface, weight = [np.zeros(0, np.int64)], [np.zeros((0, dim))], [np.zeros((0, dim))], \
            [np.zeros(0)]
        if contact_dv is not None:
            left = self.free[np.any(contact_dv[self.free] != 0.0, axis=1)]
            for col in self.colliders:
                if left.size == 0:
                    break
                phi, n = col.distance(x[left], t)
                touching = phi - col.thickness <= contact_skin(col)
                j = self.mass[left] * dot(contact_dv[left], n)
                take = touching & (j > 0.0) & (col.friction > 0.0)
                if np.any(take):
                    p = left[take]
                    rows.append(self._row[p])
                    normals.append(n[take])
                    surface.append(col.surface_velocity(x[p], t))
                    weight.append(col.friction * j[take])
                left = left[~touching]
        self.rows = np.concatenate(rows)  # in the residual's (free) numbering
        self.particles = self.free[self.rows]
        self.normals, self.surface = np.concatenate(normals), np.concatenate(surface)
        self.weight = np.concatenate(weight)  # mu j (kg m/s): the largest friction impulse of each

    def stiffness(self) -> np.ndarray:
        """The term's largest stiffness on each of its rows, mu j f1'(0) = 2 mu j / eps (kg): a bound on its
        Jacobian's eigenvalues."""
        return 2.0 * self.weight / SMOOTHING

    def _slip(self, u: np.ndarray):
        """The tangential relative velocities w (m/s), their speeds s and g = f1(s) / s (s/m)."""
        w = u[self.particles] - self.surface
        w -= dot(w, self.normals)[:, None] * self.normals
        s = norm(w)
        g = np.where(s < SMOOTHING, 2.0 / SMOOTHING - s / SMOOTHING ** 2, 1.0 / np.maximum(s, SMOOTHING))
        return w, s, g

    def add(self, u: np.ndarray, R: np.ndarray) -> None:
        """Add the friction impulses at new velocities ``u`` (m/s, (N, dim)) into ``R`` (the free rows)."""
        if self.rows.size:
            w, _, g = self._slip(u)
            R[self.rows] += (self.weight * g)[:, None] * w

    def add_jacobian(self, data: np.ndarray, diagonal: np.ndarray, u: np.ndarray) -> None:
        """Add the term's dR/du (kg), mu j (g P + g'(s) / s w w^T) with P = I - n n^T, into the Jacobian's
        diagonal blocks (``data[diagonal[row]]``, the free rows' (dim, dim) blocks)."""
        if not self.rows.size:
            return
        w, s, g = self._slip(u)
        n = self.normals
        P = np.eye(n.shape[1])[None] - n[:, :, None] * n[:, None, :]
        bend = np.where(s < SMOOTHING, -1.0 / SMOOTHING ** 2, -1.0 / np.maximum(s, SMOOTHING) ** 2) \
            / np.maximum(s, 1e-300)  # g'(s) / s
        data[diagonal[self.rows]] += self.weight[:, None, None] * (
            g[:, None, None] * P + bend[:, None, None] * w[:, :, None] * w[:, None, :])
