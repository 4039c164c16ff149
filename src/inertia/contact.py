"""The collision stage: after each integrator step, contact, collision and interference against colliders.

One meaning for every integrator. The stage sees the step's start (x0, v0) and the integrator's end (x1, v1)
and models the motion within the step as the path of constant acceleration through both ends:

    x(tau) = x0 + u tau + a tau^2 / 2,   a = (v1 - v0) / h,   u = (x1 - x0) / h - a h / 2,

whose velocity u + a tau is the particle's velocity within the step (exact for every method that is exact on
constant acceleration, staggered ones included), except for the particles the method declares on the straight
chord (``StepPath.chord``: the implicit solve moved them along it, on or above a collider's tangent plane),
whose path is x0 + (x1 - x0) tau / h, and that the (particle, collider) pairs whose contact friction the
implicit solve applied (``StepPath.frictionless``, inertia.solve.friction) get none here. Per particle, in this order:

1. **Contact** (velocity continuous, not a stream of collisions): a particle on a collider's offset surface
   (psi = phi - thickness <= skin), not separating, whose acceleration presses into it (a . n < 0) is held on
   it: the normal acceleration is cancelled, giving the normal force per mass f_N = -a . n, and Coulomb
   friction acts on the tangential velocity relative to the surface: static while |a_T| <= mu_static f_N
   from rest, otherwise kinetic, a deceleration mu f_N against the sliding direction that stops the particle
   exactly (the sliding distance is v^2 / (2 mu g) on flat ground).
2. **Collision** (velocity jumps), for ``detection = "continuous"``: the first time of impact along the path
   ([``Collider.first_hit``][inertia.colliders.base.Collider.first_hit]), the seed's response there with velocities
   relative to the surface point,

       v_N' = -eps v_N,    v_T' = max(0, 1 - mu (1 + eps) |v_N| / |v_T|) v_T,

   and the rest of the step continued from the impact, for up to ``MAX_PASSES`` impacts per step (a ball in
   a corner). A rebound lower than the contact skin becomes contact (no Zeno sequence of tiny bounces).
3. **Interference**, for ``detection = "interference"`` (the seed's end-of-step test, fine while v h < w/2)
   and as the safety net for every collider: a particle that ends inside is pushed out along the normal and
   gets the same response.

The stage returns the corrected end state and the events (``Events``) of the step. What it does that the
result may not show is a ``ContactWarning``, once per run per kind and collider: particles that start
inside a collider (``ContactStage.check_start``, which the run calls first) and particles whose impacts
in one step outnumber ``MAX_PASSES``.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ._vec import dot
from .colliders import Collider
from .response import contact_skin, respond, slide
from .colliders._kernels import step_bounds
from .colliders.base import active_colliders, finite_corners
from .events import COLLISION, CONTACT, INTERFERENCE, Events
from .system import State, System

#: impacts handled per particle per step before the rest of the step is left to the interference test
MAX_PASSES = 8
#: particle indices a warning names before it says how many there are in all
NAMED = 5


class ContactWarning(UserWarning):
    """Particles the contact stage moved in a way the result may not show: they started inside a collider, or
    had more impacts in one step than it follows (MAX_PASSES)."""


def particles_named(particles: np.ndarray) -> str:
    """'particle 3', or 'particles 3, 7, 12' or 'particles 3, 7, 12, 15, 20, ... (35 in all)'."""
    shown = ", ".join(str(int(i)) for i in particles[:NAMED])
    if len(particles) == 1:
        return f"particle {shown}"
    return f"particles {shown}" + (f", ... ({len(particles)} in all)" if len(particles) > NAMED else "")


@dataclass
class ContactStage:
    """Applies the colliders of a System after each step (see the module docstring)."""

    system: System
    colliders: list[Collider] = field(init=False)
    counts: dict = field(init=False)

    def __post_init__(self):
        self.colliders = active_colliders(self.system.colliders)
        self.index = [self.system.colliders.index(c) for c in self.colliders]
        self.skins = [contact_skin(c) for c in self.colliders]  # each collider's contact skin, m
        self.counts = {"collisions": 0, "contacts": 0, "interference": 0, "split_paths": 0,
                       "unresolved_impacts": 0}
        self.mass = self.system.mass
        self.free = np.nonzero(self.system.free)[0]
        self.warned: set[tuple[str, int]] = set()  # (kind, collider) pairs warned about in this run
        self.no_events = Events.empty(self.system.dim, writeable=False)  # what a step touching nothing returns
        self._rough = None  # resolve's per-particle friction scale (``_mu``)

    def check_start(self, state: State) -> list[str]:
        """At the start of a run: a ContactWarning for the free particles inside a collider (or within its
        thickness of the surface), which the first step moves onto the surface; the warnings of the run start
        afresh.

        Args:
            state: The run's first state.

        Returns:
            The warnings' messages.
        """
        self.warned = set()
        out = []
        idx = self.free
        for ci, col in enumerate(self.colliders):
            if idx.size == 0:
                break
            phi, _ = col.distance(state.x[idx], state.t)
            depth = col.thickness - phi
            inside = np.nonzero(depth > col.tolerance)[0]
            if inside.size:
                surface = "its surface" + (f" offset by its thickness {col.thickness:g}" if col.thickness else "")
                out.append(self._warn("start", ci, idx[inside], "inside {collider} at the start (up to "
                                      f"{depth[inside].max():.3g} m within {surface}); the first step moves "
                                      "{them} onto that surface"))
        return [m for m in out if m is not None]

    def __bool__(self) -> bool:
        return bool(self.colliders)

    def apply(self, stepper, s0: State, s1: State, h: float) -> tuple[State, Events]:
        """The end state of one step corrected for the colliders, and the step's events.

        The step is seen through the method's declared path (``stepper.path``: a staggered method's half-step
        velocities and their lags); a change is handed back through ``stepper.with_velocity_change``, which applies
        the velocity change to what the method carries.

        Args:
            stepper: The run's stepper.
            s0: The state before the step.
            s1: The state after it, from the method.
            h: The step (s).

        Returns:
            (the corrected end state, the step's events).
        """
        p = stepper.path(s0, s1, h)
        x, v, events = self.resolve(s0.t, h, p.x0, p.v0, p.x1, p.v1, (p.lag0, p.lag1), p.bounds, p.chord,
                                    p.frictionless)
        if x is p.x1:
            return s1, events
        force = self.contact_forces(events, h) if stepper.wants_contact_forces else None
        return stepper.with_velocity_change(s1, x, v - p.v1, force), events

    def contact_forces(self, events: Events, h: float) -> np.ndarray:
        """The normal forces (N) of the step's resting contacts (its CONTACT events' normal impulses over h),
        shape (N, the system's colliders); impacts and push-outs are not counted."""
        force = np.zeros((self.system.n, len(self.system.colliders)))
        rest = events.kind == CONTACT
        jn = np.maximum(np.sum(events.impulse[rest] * events.normal[rest], axis=1), 0.0)
        np.add.at(force, (events.particle[rest], events.collider[rest]), jn / h)
        return force

    def at_frame(self, state: State) -> State:
        """``state`` with no velocity component into a surface for a particle held on it.

        A staggered method estimates its whole-step velocity from the forces alone, which do not include contact.
        """
        v = None
        idx = self.free
        for col, skin in zip(self.colliders, self.skins):
            phi, n = col.distance(state.x[idx], state.t)
            touching = np.nonzero(phi - col.thickness <= skin)[0]
            if touching.size == 0:
                continue
            cur = state.v if v is None else v
            g = idx[touching]
            vn = dot(cur[g] - col.surface_velocity(state.x[g], state.t), n[touching])
            inward = vn < 0.0
            if np.any(inward):
                v = cur.copy() if v is None else v
                v[g[inward]] -= vn[inward, None] * n[touching][inward]
        return state if v is None else State(state.t, state.x, v, state.carried)

    def resolve(self, t, h, x0, v0, x1, v1, lags=(0.0, 0.0), bounds=None, chord=None, frictionless=None):
        """(x, v, events) at the end of the step [t, t + h]; x is x1 itself when nothing touched anything.

        Args:
            t: The step's start (s).
            h: The step (s).
            x0: Positions at t (m), shape (N, dim).
            v0: Velocities (m/s) at t - l0.
            x1: Positions at t + h (m), from the method.
            v1: Velocities (m/s) at t + h - l1.
            lags: (l0, l1) in s: the velocities given are those at t - l0 and t + h - l1 (a staggered method's
                half-step velocities), so the step's acceleration is (v1 - v0) / (h + l0 - l1).
            bounds: the step's broad-phase bounds from the method (``StepPath.bounds``), or None.
            chord: particles whose path is the straight chord x0 -> x1 (``StepPath.chord``), or None.
            frictionless: (particle, collider index) pairs whose friction the solve applied
                (``StepPath.frictionless``): none here.
        """
        dim = x0.shape[1]
        near = None
        if bounds is not None and bounds.of(x0, v0, x1, v1, h):  # the method's: step_bounds' numbers
            lo, hi, reach = bounds.lo, bounds.hi, bounds.reach
        else:
            lo, hi = np.empty(dim), np.empty(dim)
            reach = step_bounds(x0, x1, v0, v1, h, lo, hi)  # one pass: most steps touch no collider
        corners = finite_corners(lo, hi, reach)  # once for every collider's whole-step test (None: test them all)
        for col, skin in zip(self.colliders, self.skins):
            if not (corners and col.far_from_corners(*corners, reach, h, t, skin)):
                mask = col.near(x0, x1, v0, v1, h, t, skin)
                near = mask if near is None else near | mask
        if near is None:
            return x1, v1, self.no_events
        idx = self.free[near[self.free]]
        if idx.size == 0:
            return x1, v1, self.no_events
        a = (v1[idx] - v0[idx]) / (h + lags[0] - lags[1])
        u = (x1[idx] - x0[idx]) / h - 0.5 * h * a
        if chord is not None:
            line = np.isin(idx, chord)
            a[line] = 0.0
            u[line] = (x1[idx[line]] - x0[idx[line]]) / h
        # the end velocity's offset from the path velocity there (-h/2 a for a half-step velocity, else ~0)
        delta = v1[idx] - u - a * h
        # the velocity contact starts from: the state's (u differs from it for methods not exact on a = g; a
        # staggered method's lagging velocity is that of a particle held since the previous step)
        vstart = v0[idx]
        p0 = x0[idx]
        xe, ve = x1[idx].copy(), v1[idx].copy()
        changed = np.zeros(len(idx), dtype=bool)
        contact = np.full(len(idx), -1)
        # per collider, per idx: 1, or 0 where the solve applied that contact's friction (its mu scaled by it)
        self._rough = None if frictionless is None else \
            [(~np.isin(idx, frictionless[frictionless[:, 1] == k, 0])).astype(float) for k in self.index]
        ev: list[Events] = []
        te = t + h

        # 1. contact
        for ci, col in enumerate(self.colliders):
            cand = np.nonzero(contact < 0)[0]
            if cand.size == 0:
                break
            phi, n = col.distance(p0[cand], t)
            skin = self.skins[ci]
            near = phi - col.thickness <= skin
            cand, n = cand[near], n[near]
            if cand.size == 0:
                continue
            vs = col.surface_velocity(p0[cand], t)
            vn = dot(vstart[cand] - vs, n)
            press = self._rests(np.maximum(vn, 0.0), dot(a[cand], n), skin)
            cand, n, vs = cand[press], n[press], vs[press]
            if cand.size == 0:
                continue
            free_v = ve[cand].copy()
            self._hold(ci, cand, p0[cand], vstart[cand], a[cand], n, vs, h, te, xe, ve, changed, contact)
            ev.append(self._events(idx[cand], ci, np.full(cand.size, te), n, ve[cand] - free_v, CONTACT))

        # 2. collisions along the path
        ccd = [ci for ci, c in enumerate(self.colliders) if c.detection == "continuous"]
        if ccd:
            self._continuous(ccd, t, h, idx, p0, u, a, delta, xe, ve, changed, contact, ev)

        # 3. interference (and the safety net of continuous detection)
        for ci, col in enumerate(self.colliders):
            phi, n = col.distance(xe, te)
            tol = col.tolerance if col.detection == "continuous" else 0.0
            inside = np.nonzero(phi - col.thickness < -tol)[0]
            if inside.size == 0:
                continue
            n = n[inside]
            vs = col.surface_velocity(xe[inside], te)
            w = ve[inside] - delta[inside]
            w2, _ = respond(w, n, vs, col.restitution, self._mu(ci, inside)[0])
            xe[inside] = col.project(xe[inside], te)
            old = ve[inside].copy()
            d = delta[inside]
            ve[inside] = w2 + d - dot(d, n)[:, None] * n
            changed[inside] = True
            ev.append(self._events(idx[inside], ci, np.full(inside.size, te), n, ve[inside] - old, INTERFERENCE))

        events = Events.concat(ev, dim)
        for kind, key in ((COLLISION, "collisions"), (CONTACT, "contacts"), (INTERFERENCE, "interference")):
            self.counts[key] += int(np.sum(events.kind == kind))
        if not np.any(changed):
            return x1, v1, events
        x, v = x1.copy(), v1.copy()
        x[idx], v[idx] = xe, ve
        return x, v, events

    def _mu(self, ci, g):
        """Collider ci's (kinetic, static) friction coefficients for the particles ``g`` (positions in this
        step's idx): 0 for those whose friction on it the solve applied."""
        col = self.colliders[ci]
        if self._rough is None:
            return col.friction, col.friction_static
        return col.friction * self._rough[ci][g], col.friction_static * self._rough[ci][g]

    @staticmethod
    def _rests(vn, aN, skin):
        """Pressed into the surface (a . n < 0) and not leaving it faster than a rebound of height skin."""
        return (aN < 0.0) & (vn * vn <= -2.0 * aN * skin)

    def _hold(self, ci, g, X, W, acc, n, vs, r, t_end, xe, ve, changed, contact):
        """Particles g held on collider ci for time r from (X, W): slide with friction, snap onto the
        surface, and record the end state. Held on the surface, a particle's velocity is the contact's (no
        offset of a lagging velocity)."""
        col = self.colliders[ci]
        Xs, Ws, _ = slide(X, W, acc, n, vs, *self._mu(ci, g), r)
        xe[g], ve[g] = col.project(Xs, t_end, snap=True), Ws
        changed[g] = True
        contact[g] = ci

    def _warn(self, kind: str, ci: int, particles: np.ndarray, what: str) -> str | None:
        """A ContactWarning "<particles>: <what>", what naming collider ci at ``{collider}`` and the particles
        at ``{them}``, unless one of this kind was given for that collider in this run. Returns the message,
        or None."""
        if (kind, ci) in self.warned:
            return None
        self.warned.add((kind, ci))
        col = self.colliders[ci]
        collider = f"collider {self.index[ci]} ({col.type_name}" + (f" {col.name!r})" if col.name else ")")
        them = "it" if len(particles) == 1 else "them"
        message = f"{particles_named(particles)}: " + what.format(collider=collider, them=them)
        warnings.warn(message, ContactWarning, stacklevel=3)
        return message

    def _events(self, particles, ci, time, n, dv, kind) -> Events:
        return Events(particles.astype(np.int64), np.full(len(particles), self.index[ci], np.int64),
                      np.asarray(time, float), n.copy(), self.mass[particles, None] * dv,
                      np.full(len(particles), kind, np.int8))

    def _continuous(self, ccd, t, h, idx, p0, u, a, delta, xe, ve, changed, contact, ev):
        """Time of impact, response, continue; up to MAX_PASSES impacts per particle per step."""
        k = len(idx)
        # the current segment of each particle: start offset s, position p, path velocity w, time left r
        s = np.zeros(k)
        p = p0.copy()
        w = u.copy()
        acc = a.copy()
        # contact particles follow the contact-corrected path (through their new end, same construction)
        held = contact >= 0
        if np.any(held):
            acc[held] = (ve[held] - delta[held] - u[held]) / h  # keeps the path through the contact-corrected end
            w[held] = (xe[held] - p0[held]) / h - 0.5 * h * acc[held]
        r = np.full(k, h)
        last = np.full(k, -1)  # the collider of each particle's latest impact or cut search
        cut = np.zeros(k, dtype=np.int64)  # each particle's searches cut short (grazing) in this step
        active = np.arange(k)
        for _ in range(MAX_PASSES):
            if active.size == 0:
                break
            best = np.full(active.size, np.inf)
            who = np.full(active.size, -1)
            split = np.zeros(active.size, dtype=bool)
            for ci in ccd:
                col = self.colliders[ci]
                sel = np.nonzero(contact[active] != ci)[0]
                q = active[sel]
                tau, splits = col.first_hit(p[q], w[q], acc[q], t + s[q], r[q])
                better = tau < best[sel]
                best[sel[better]] = tau[better]
                who[sel[better]] = ci
                split[sel[better]] = splits[better]
            hit = np.isfinite(best)
            if not np.any(hit):
                break
            q, tau, who, split = active[hit], best[hit], who[hit], split[hit]
            X = p[q] + w[q] * tau[:, None] + 0.5 * acc[q] * (tau * tau)[:, None]
            W = w[q] + acc[q] * tau[:, None]
            self.counts["split_paths"] += int(np.sum(split))
            cut[q] += split
            nxt = []
            for ci in np.unique(who):
                m = who == ci
                col = self.colliders[ci]
                qq, Xm, Wm, tm = q[m], X[m], W[m], t + s[q[m]] + tau[m]
                last[qq] = ci
                real = ~split[m]
                Wn = Wm.copy()
                keep = np.ones(m.sum(), dtype=bool)  # still in flight after this impact
                if np.any(real):
                    _, n = col.distance(Xm[real], tm[real])
                    vs = col.surface_velocity(Xm[real], tm[real])
                    Wr, appr = respond(Wm[real], n, vs, col.restitution, self._mu(ci, qq[real])[0])
                    Wn[real] = Wr
                    Xm[real] = col.project(Xm[real], tm[real])
                    rr = np.nonzero(real)[0]
                    ev.append(self._events(idx[qq[rr[appr]]], ci, tm[real][appr], n[appr],
                                           (Wr - Wm[real])[appr], COLLISION))
                    # a rebound lower than the skin is contact for the rest of the step
                    rests = self._rests(dot(Wr - vs, n), dot(acc[qq[rr]], n), self.skins[ci])
                    if np.any(rests):
                        j = rr[rests]
                        g = qq[j]
                        left = r[g] - tau[m][j]
                        self._hold(ci, g, Xm[j], Wn[j], acc[g], n[rests], vs[rests], left, tm[j] + left,
                                   xe, ve, changed, contact)
                        r[g] = 0.0
                        keep[j] = False
                g = qq[keep]
                s[g] += tau[m][keep]
                r[g] -= tau[m][keep]
                p[g], w[g] = Xm[keep], Wn[keep]
                # end of the rest of the step in free flight from the impact
                rg = r[g][:, None]
                xe[g] = p[g] + w[g] * rg + 0.5 * acc[g] * rg * rg
                ve[g] = w[g] + acc[g] * rg + delta[g]
                changed[g] = True
                nxt.append(g[r[g] > 0.0])
            active = np.concatenate(nxt) if nxt else np.zeros(0, np.int64)
        else:
            self.counts["unresolved_impacts"] += int(active.size)
            for ci in np.unique(last[active]):
                g = active[last[active] == ci]
                grazing = int(np.sum(cut[g]))
                self._warn("unresolved", int(ci), idx[g],
                           f"still in flight after {MAX_PASSES} impacts or grazing searches in the step ending at "
                           f"t = {t + h:.6g} s ({MAX_PASSES * len(g) - grazing} impacts, {grazing} searches for "
                           "the time of impact cut short along a surface; the last at {collider}). The rest of "
                           "that step was left to the interference test, which pushes out a particle that ends "
                           "inside but does not follow its path. Fine now and then (a particle grazing a surface, "
                           "a ball's last tiny bounces); where it is frequent, a smaller dt follows more of the "
                           "path. summary.json's contact.unresolved_impacts counts them over the run")
