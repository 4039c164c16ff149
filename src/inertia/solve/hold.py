"""Contact inside the implicit solve: particles resting on a collider solved on its tangent plane.

The contact stage (inertia.contact) applies contact after the solve. An unconstrained solve moves resting
particles into the collider and the stage pushes them back out against their neighbours, storing energy in
the springs between. With ``contact_in_solve`` the solve restricts each particle touching a
collider at the step's start (the stage's test: psi = phi - thickness <= skin, the first such collider) to
n . u >= n . v_s (n the stage's outward normal at the particle, v_s the surface's velocity there: restitution
0, the stage's meaning of resting contact). A held particle's normal velocity is n . v_s and its variable
moves only on the tangent plane (Baraff and Witkin 1998's filtered solve, the direction projected by
S = I - n n^T). The held particle's multiplier is lambda = n . R (the constraint's impulse, kg m/s): a
particle whose lambda would be adhesive (lambda < 0) is released, one that the iterations move into the
surface is held. At the solution R = lambda n with lambda >= 0 on the held particles and R = 0 elsewhere.

The solve returns the held particles' velocities with - lambda / m n added: the velocity the contact force
would cancel, so that the contact stage, which still runs after the solve, sees the pressing acceleration
(a normal velocity change of lambda / m over the step) and applies friction and the projection onto the
surface exactly as it does for every integrator."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._vec import dot
from ..contact import SKIN


class ContactHold:
    """The candidate contacts of one step and the held set of one solve (module docstring).

    Args:
        system: The particle system (its colliders with detection other than ``"none"``, as the stage's).
        free: The free particles' indices (the residual's rows).
        enabled: ``contact_in_solve``: False holds nothing, and every method below is then the identity.
    """

    def __init__(self, system, free: np.ndarray, enabled: bool = True):
        self.enabled = enabled
        self.active = False  # holding in the current solve (``start``)
        self.colliders = [c for c in system.colliders if c.detection != "none"] if enabled else []
        self.free = free
        self.mass = system.mass
        self.dim = system.dim
        self.clear()

    def clear(self) -> None:
        """No candidates: the next solve is unconstrained."""
        dim = self.dim
        self.rows = np.zeros(0, np.int64)  # candidates, in the residual's (free) numbering
        self.particles = np.zeros(0, np.int64)  # the same, as particle indices
        self.normals = np.zeros((0, dim))
        self.normal_speed = np.zeros(0)  # n . v_s (m/s)
        self.held = np.zeros(0, bool)

    def begin(self, x: np.ndarray, t: float) -> None:
        """The candidates of the step starting at positions ``x`` (m), shape (N, dim), and time ``t`` (s):
        the free particles touching a collider's offset surface, each with the first collider it touches."""
        rows, normals, speeds = [], [], []
        taken = np.zeros(len(self.free), bool)
        for col in self.colliders:
            left = np.flatnonzero(~taken)
            if left.size == 0:
                break
            phi, n = col.distance(x[self.free[left]], t)
            touching = phi - col.thickness <= SKIN * max(1.0, col.size)
            if not np.any(touching):
                continue
            r = left[touching]
            taken[r] = True
            g = self.free[r]
            rows.append(r)
            normals.append(n[touching])
            speeds.append(dot(col.surface_velocity(x[g], t), n[touching]))
        if not rows:
            self.clear()
            return
        order = np.argsort(np.concatenate(rows), kind="stable")
        self.rows = np.concatenate(rows)[order]
        self.particles = self.free[self.rows]
        self.normals = np.concatenate(normals)[order]
        self.normal_speed = np.concatenate(speeds)[order]
        self.held = np.zeros(len(self.rows), bool)

    def start(self, u: np.ndarray, active: bool = True) -> None:
        """A solve from ``u`` begins: nothing held yet, then the candidates ``u`` moves into their surface held.
        Inactive (a solve that holds nothing, or no candidates), the methods below leave everything as it is."""
        self.active = active and len(self.rows) > 0
        self.held[:] = False
        self.clamp(u)

    def gap(self, u: np.ndarray) -> np.ndarray:
        """n . u - n . v_s of every candidate (m/s): negative moves into the surface."""
        return dot(u[self.particles], self.normals) - self.normal_speed

    def clamp(self, u: np.ndarray) -> bool:
        """Candidates moving into the surface put on it and held (in place); True if the held set grew."""
        if not self.active:
            return False
        gap = self.gap(u)
        into = gap < 0.0
        if not np.any(into):
            return False
        u[self.particles[into]] -= gap[into, None] * self.normals[into]
        grew = bool(np.any(into & ~self.held))
        self.held |= into
        return grew

    def multipliers(self, R: np.ndarray) -> np.ndarray:
        """lambda = n . R of every candidate (kg m/s), R on the free rows."""
        return dot(R[self.rows], self.normals)

    def release(self, R: np.ndarray) -> bool:
        """Held particles whose multiplier is adhesive (n . R < 0) released; True if any was."""
        if not self.active:
            return False
        out = self.held & (self.multipliers(R) < 0.0)
        self.held &= ~out
        return bool(np.any(out))

    def project(self, w: np.ndarray) -> np.ndarray:
        """``w`` (free rows) with the held particles' normal components removed (a copy; ``w`` itself when
        inactive)."""
        if not self.active:
            return w
        w = w.copy()
        r, n = self.rows[self.held], self.normals[self.held]
        w[r] -= dot(w[r], n)[:, None] * n
        return w

    def finish(self, u: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The held particles' velocities with -lambda/m n added (in place, module docstring)."""
        if not self.active:
            return u
        r, g, n = self.rows[self.held], self.particles[self.held], self.normals[self.held]
        lam = np.maximum(dot(R[r], n), 0.0)
        u[g] -= (lam / self.mass[g])[:, None] * n
        return u

    def restrict(self, J: sp.bsr_matrix) -> sp.bsr_matrix:
        """Newton's matrix on the free directions: S J S with S = I - n n^T on the held rows, plus m n n^T
        there (so the held normal components of the solution are 0), in J's block pattern.

        Args:
            J: The Jacobian on the free particles, (dim, dim) blocks.

        Returns:
            The restricted matrix (J itself when nothing is held).
        """
        if not self.active or not np.any(self.held):
            return J
        dim = self.dim
        nf = J.shape[0] // dim
        r, n = self.rows[self.held], self.normals[self.held]
        S = np.broadcast_to(np.eye(dim), (nf, dim, dim)).copy()
        outer = n[:, :, None] * n[:, None, :]
        S[r] -= outer
        held = np.zeros(nf, bool)
        held[r] = True
        row = np.repeat(np.arange(nf), np.diff(J.indptr))
        col = J.indices
        touched = np.flatnonzero(held[row] | held[col])
        data = J.data.copy()
        data[touched] = np.einsum("kab,kbc,kcd->kad", S[row[touched]], data[touched], S[col[touched]])
        where = np.zeros(nf, np.int64)
        where[r] = np.arange(len(r))
        diagonal = touched[(row[touched] == col[touched]) & held[row[touched]]]
        i = row[diagonal]
        data[diagonal] += self.mass[self.free[i], None, None] * outer[where[i]]
        return sp.bsr_matrix((data, J.indices, J.indptr), shape=J.shape)
