"""Coulomb friction of resting contacts inside the implicit solve (``friction_in_solve``).

The contact stage (inertia.contact) applies friction after the solve, a velocity change bounded by mu times
the normal one. With stiff springs an implicit solve moves a resting particle only by what its springs relax
within the step; the stage's friction cancels that motion, and a compressed spring stays frozen whatever its
force, which no Coulomb contact with that normal force could hold. With ``friction_in_solve`` the friction of
the last step's resting contacts is a force in the solve's residual, weighted like every force by the
problem's c:

    R_i(u) += c mu_k N_ik f1(|w_i|) w_i / |w_i|,    w_i = (I - n_k n_k^T) (u_i - v_s,k),

for each free particle i and collider k it touches at the step's start (normal n_k, surface velocity v_s,k,
kinetic coefficient mu_k) on which it rested in the step before with normal force N_ik > 0: the normal
impulse of the stage's contact there over that step's length (lagged by one step, as IPC lags its normal
forces; Li et al. 2020). An impact's impulse is not one: its friction is the stage's. f1 is IPC's mollifier,
f1(s) = 2 s / eps - s^2 / eps^2 below eps = ``SMOOTHING``, 1 above: sticking is a stiff viscous term below
eps, and there is no separate static coefficient. The term is the gradient of the dissipation potential
c mu N f0(|w|) (f0' = f1), so its Jacobian is symmetric positive semi-definite (Newton adds it; local/global's
constant bound includes it only where it is stiff, ``LocalGlobal._solver_for``). In that step the stage
applies no friction to these particles on these colliders (``StepPath.frictionless``); it still does their
normal response, and friction for every other contact. The methods whose solve spans the whole interval of
their velocity update take it (``Integrator.whole_step_solve``); the others carry part of a step's force
into the next step, which would count the friction twice or not at all."""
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
        self.colliders = [(system.colliders.index(c), c) for c in active_colliders(system.colliders)]
        self.free = free
        self._row = np.full(system.n, -1, dtype=np.int64)
        self._row[free] = np.arange(len(free))
        self.begin(system.x0, 0.0, None)

    def begin(self, x: np.ndarray, t: float, contact_force: np.ndarray | None) -> None:
        """The step starting at positions ``x`` (m) and time ``t`` (s), after a step whose contact stage held
        particle i on collider k with normal force ``contact_force[i, k]`` (N, shape (N, colliders); None:
        none): the term's (particle, collider) pairs."""
        dim = x.shape[1]
        rows, which, normals, surface, weight = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)], \
            [np.zeros((0, dim))], [np.zeros((0, dim))], [np.zeros(0)]
        if contact_force is not None:
            for k, col in self.colliders:
                p = self.free[contact_force[self.free, k] > 0.0]
                if p.size == 0 or col.friction == 0.0:
                    continue
                phi, n = col.distance(x[p], t)
                touching = phi - col.thickness <= contact_skin(col)
                p = p[touching]
                rows.append(self._row[p])
                which.append(np.full(p.size, k, np.int64))
                normals.append(n[touching])
                surface.append(col.surface_velocity(x[p], t))
                weight.append(col.friction * contact_force[p, k])
        self.rows = np.concatenate(rows)  # in the residual's (free) numbering; a row per collider it touches
        self.pairs = np.stack([self.free[self.rows], np.concatenate(which)], axis=1)  # (particle, collider)
        self.particles = self.pairs[:, 0]
        self.normals, self.surface = np.concatenate(normals), np.concatenate(surface)
        self.weight = np.concatenate(weight)  # mu N (N): the largest friction force of each pair

    def stiffness(self, c: float) -> np.ndarray:
        """The term's largest stiffness on each pair's row, c mu N f1'(0) = 2 c mu N / eps (kg): a bound on
        its Jacobian's eigenvalues there."""
        return 2.0 * c * self.weight / SMOOTHING

    def _slip(self, u: np.ndarray):
        """The tangential relative velocities w (m/s), their speeds s and g = f1(s) / s (s/m)."""
        w = u[self.particles] - self.surface
        w -= dot(w, self.normals)[:, None] * self.normals
        s = norm(w)
        g = np.where(s < SMOOTHING, 2.0 / SMOOTHING - s / SMOOTHING ** 2, 1.0 / np.maximum(s, SMOOTHING))
        return w, s, g

    def add(self, u: np.ndarray, R: np.ndarray, c: float) -> None:
        """Add the friction impulses c F at new velocities ``u`` (m/s, (N, dim)) into ``R`` (the free rows)."""
        if self.rows.size:
            w, _, g = self._slip(u)
            np.add.at(R, self.rows, (c * self.weight * g)[:, None] * w)

    def add_jacobian(self, data: np.ndarray, diagonal: np.ndarray, u: np.ndarray, c: float) -> None:
        """Add the term's dR/du (kg), c mu N (g P + g'(s) / s w w^T) with P = I - n n^T, into the Jacobian's
        diagonal blocks (``data[diagonal[row]]``, the free rows' (dim, dim) blocks)."""
        if not self.rows.size:
            return
        w, s, g = self._slip(u)
        n = self.normals
        P = np.eye(n.shape[1])[None] - n[:, :, None] * n[:, None, :]
        bend = np.where(s < SMOOTHING, -1.0 / SMOOTHING ** 2, -1.0 / np.maximum(s, SMOOTHING) ** 2) \
            / np.maximum(s, 1e-300)  # g'(s) / s
        np.add.at(data, diagonal[self.rows], (c * self.weight)[:, None, None] * (
            g[:, None, None] * P + bend[:, None, None] * w[:, :, None] * w[:, None, :]))
