"""Contact inside the implicit solve: the contacts of a step solved as bounds n . u >= b on the new velocity.

The contact stage (inertia.contact) applies contact after the solve. An unconstrained solve moves resting
particles into the collider and the stage pushes them back out against their neighbours, storing energy in
the springs between. With ``contact_in_solve`` the solve bounds each candidate particle's normal velocity,
n . u >= b (n the stage's outward normal at the particle's step-start position, separable half-spaces):

- touching a collider at the step's start (the stage's test: psi = phi - thickness <= skin, the first such
  collider): b = n . v_s (v_s the surface's velocity there: restitution 0, the stage's meaning of resting
  contact);
- speculative, for a collider of restitution 0: a particle not touching, within 2 alpha |v_N| of it
  (v_N = n . (u_b - v_s)): b = n . v_s - (psi + n . (x_b - x_0)) / alpha, so that the solve's position
  x_b + alpha u stops on the surface's tangent plane (for backward Euler, where the step ends). A collider
  with restitution above 0 gets no speculative candidates: the bound is an inelastic landing, which the
  stage's rebound would then contradict.

A held candidate is on its bound (n . u = b) and moves only on its tangent plane (Baraff and Witkin 1998's
filtered solve, the direction projected by S = I - n n^T). Its multiplier is lambda = n . R (the
constraint's impulse, kg m/s): a held particle whose lambda would be adhesive (lambda < 0) is released, a
candidate an iteration moves past its bound is put on it and held. At the solution R = lambda n with
lambda >= 0 on the held candidates, n . u >= b on the others and R = 0 there and on every other particle.

A solve with candidates starts from u_b, not from the method's guess (backward Euler's v + h/2 a carries
the last step's acceleration, which after a landing is the landing's deceleration away from the surface),
and holds at once the candidates on their bound whose multiplier presses (``press``): a particle resting on
its surface starts on its bound, the first direction points into the surface, and unheld the projection
would cancel that step and the search find no decrease.

The solve returns the touching held particles' velocities with - lambda / m n added: the velocity the contact
force would cancel, so that the contact stage, which still runs after the solve, sees the pressing
acceleration (a normal velocity change of lambda / m over the step) and applies friction and the projection
onto the surface exactly as it does for every integrator. lambda there is the multiplier less the particle's
tangential residual, at least 0 (``handed_back``): unconverged, n . R is mostly the solve's error, which the
stage's friction would read as a pressing force (with friction_in_solve, the normal force of the next step's
friction term, inertia.solve.friction). A speculative one is returned as solved: it lands on its
tangent plane at the step's end, where the stage's impact response takes it.

Where the method declares that the solve's position is the step's end on a straight line from its start
(``ImplicitProblem.chord``: x_b = x_0, backward Euler's x1 = x0 + h u), every candidate returned as solved
(all but the touching held ones) moves along the chord x0 -> x1 and ends on or above its tangent plane, so the chord never enters a convex collider: the solve names them
(``chord``, ``StepPath.chord``) and the stage follows them along it, not along its curved path through the
step's ends, which for backward Euler starts at (v0 + v1) / 2 and dips below the plane the solve stopped
them on (the stage would resolve that impact a second time and throw the particle up). Other methods'
solves name none: their path is not the chord (the trapezoidal rule's end velocity after such a landing
points away from the surface, a rebound the stage's curved path catches)."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._vec import dot
from ..colliders.base import active_colliders
from ..response import contact_skin

#: a candidate within this many times the round-off of n . u and b of its bound is on it (``press``)
ON_BOUND = 64.0 * np.finfo(float).eps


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
        self.colliders = active_colliders(system.colliders) if enabled else []
        self.free = free
        self.mass = system.mass
        self.dim = system.dim
        self.clear()

    def clear(self) -> None:
        """No candidates: the next solve is unconstrained."""
        dim = self.dim
        self._x0 = None  # the step's start positions (m)
        self._touch = (np.zeros(0, np.int64), np.zeros((0, dim)), np.zeros(0))  # rows, normals, n . v_s
        self._near = []  # per collider of restitution 0: (rows, psi, normals, n . v_s) of those not touching
        self._use(*self._touch, np.ones(0, bool))
        #: the candidates the step's last active solve returned as solved (not handed back), where its position
        #: is x0 + alpha u (module docstring): particle indices
        self.chord = np.zeros(0, np.int64)
        self.straight = False

    def _use(self, rows, normals, bound, touching) -> None:
        """The candidates of the coming solve, sorted by row, none held."""
        order = np.argsort(rows, kind="stable")
        self.rows = rows[order]  # candidates, in the residual's (free) numbering
        self.particles = self.free[self.rows]  # the same, as particle indices
        self.normals = normals[order]
        self.bound = bound[order]  # b of n . u >= b (m/s)
        self.touching = touching[order]  # touching at the step's start (the others are speculative)
        self.held = np.zeros(len(self.rows), bool)

    def begin(self, x: np.ndarray, t: float) -> None:
        """The step starting at positions ``x`` (m), shape (N, dim), and time ``t`` (s): the free particles
        touching a collider's offset surface, each with the first collider it touches, are the candidates;
        for each collider of restitution 0, the others' distances and normals are kept for ``start``'s
        speculative candidates."""
        rows, normals, speeds, near = [], [], [], []
        taken = np.zeros(len(self.free), bool)
        for col in self.colliders:
            left = np.flatnonzero(~taken)
            if left.size == 0:
                break
            xl = x[self.free[left]]
            phi, n = col.distance(xl, t)
            psi = phi - col.thickness
            touching = psi <= contact_skin(col)
            if col.restitution == 0.0:  # the others are speculative candidates: n . v_s of all
                speed = dot(col.surface_velocity(xl, t), n)
                away = ~touching
                near.append((left[away], psi[away], n[away], speed[away]))
                speed = speed[touching]
            elif np.any(touching):
                speed = dot(col.surface_velocity(xl[touching], t), n[touching])
            if not np.any(touching):
                continue
            taken[left[touching]] = True
            rows.append(left[touching])
            normals.append(n[touching])
            speeds.append(speed)
        self.clear()
        self._x0, self._near = x, near
        if rows:
            self._touch = (np.concatenate(rows), np.concatenate(normals), np.concatenate(speeds))
            self._use(*self._touch, np.ones(len(self._touch[0]), bool))

    def _speculative(self, p):
        """The speculative candidates of problem ``p`` (module docstring): rows, normals, bounds."""
        rows, normals, bounds = [], [], []
        if p is None or p.alpha <= 0.0 or self._x0 is None:
            return rows, normals, bounds
        taken = np.zeros(len(self.free), bool)
        taken[self._touch[0]] = True
        for r, psi, n, speed in self._near:
            keep = ~taken[r]
            g = self.free[r]
            approach = np.abs(dot(p.u_base[g], n) - speed)
            keep &= psi <= 2.0 * p.alpha * approach
            if not np.any(keep):
                continue
            r, g, n, speed, psi = r[keep], g[keep], n[keep], speed[keep], psi[keep]
            taken[r] = True
            rows.append(r)
            normals.append(n)
            bounds.append(speed - (psi + dot(p.x_base[g] - self._x0[g], n)) / p.alpha)
        return rows, normals, bounds

    def start(self, u: np.ndarray, p=None, active: bool = True) -> None:
        """A solve of problem ``p`` (an ImplicitProblem; None: the touching candidates only) from ``u``
        begins: its candidates gathered, nothing held yet, then the candidates ``u`` moves past their bound
        put on it and held. Inactive (a solve that holds nothing, or no candidates), the methods below
        leave everything as it is."""
        rows, normals, bounds = self._speculative(p) if active else ([], [], [])
        if rows:
            touch = self._touch
            self._use(np.concatenate([touch[0], *rows]), np.concatenate([touch[1], *normals]),
                      np.concatenate([touch[2], *bounds]),
                      np.concatenate([np.ones(len(touch[0]), bool), np.zeros(sum(map(len, rows)), bool)]))
        elif len(self.rows) != len(self._touch[0]):
            self._use(*self._touch, np.ones(len(self._touch[0]), bool))
        self.active = active and len(self.rows) > 0
        self.straight = p is not None and p.chord  # declared by the method (ImplicitProblem.chord)
        self.held[:] = False
        if self.active and p is not None:  # the method's guess may carry the last step's contact deceleration
            u[self.free] = p.u_base[self.free]
        self.clamp(u)

    def press(self, u: np.ndarray, R: np.ndarray) -> bool:
        """At the solve's start (``u``, its residual ``R`` on the free rows): the candidates on their bound (to
        round-off) whose multiplier presses (n . R > 0) held, so that the first direction, which points into
        their surface, moves them on their tangent plane (an active-set start); True if any was."""
        if not self.active:
            return False
        on = self.gap(u) <= ON_BOUND * (np.abs(dot(u[self.particles], self.normals)) + np.abs(self.bound))
        return self.take(on & (self.multipliers(R) > 0.0))

    def gap(self, u: np.ndarray) -> np.ndarray:
        """n . u - b of every candidate (m/s): negative is past the bound (into the surface)."""
        return dot(u[self.particles], self.normals) - self.bound

    def put_on(self, u: np.ndarray) -> np.ndarray:
        """Candidates ``u`` moves past their bound put on it (in place); which were (the held set unchanged)."""
        if not self.active:
            return np.zeros(len(self.rows), bool)
        gap = self.gap(u)
        into = gap < 0.0
        if np.any(into):
            u[self.particles[into]] -= gap[into, None] * self.normals[into]
        return into

    def take(self, into: np.ndarray) -> bool:
        """The candidates ``into`` (a mask) held; True if the held set grew."""
        grew = bool(np.any(into & ~self.held))
        self.held |= into
        return grew

    def clamp(self, u: np.ndarray) -> bool:
        """Candidates moving past their bound put on it and held (in place); True if the held set grew."""
        return self.take(self.put_on(u))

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
        """The touching held particles' velocities with -lambda/m n added (in place; lambda the multiplier's
        part the solve's error at the particle does not explain, ``handed_back``), the other candidates kept
        as ``chord`` (module docstring)."""
        if not self.active:
            return u
        self.chord = self.particles[~(self.held & self.touching)] if self.straight else self.particles[:0]
        back = self.held & self.touching
        r, g, n = self.rows[back], self.particles[back], self.normals[back]
        lam = handed_back(R[r], n)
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


def handed_back(R: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """The impulse (kg m/s) handed back to held particles with residual rows ``R`` and normals ``normals``
    (k, dim each): their multiplier n . R less their residual on the tangent plane |R - (n . R) n|, at least 0.

    At the solution a held particle's residual is lambda n, so this is lambda; an unconverged solve leaves an
    error in R of which the tangential part is seen and the normal part is not, and the normal part is taken
    to be as large, so that the solve's error is not handed to the contact stage as a pressing force (which
    the stage's friction reads)."""
    lam = dot(R, normals)
    return np.maximum(lam - np.linalg.norm(R - lam[:, None] * normals, axis=1), 0.0)
