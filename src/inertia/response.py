"""The contact laws the collision stage (inertia.contact) applies: the contact skin, the seed's collision
response and contact sliding under Coulomb friction."""
from __future__ import annotations

import numpy as np

from ._vec import dot, norm
from .colliders import Collider

#: contact skin (times the collider's size, at least 1 m): a particle this close to a surface is touching it
SKIN = 1e-9


def contact_skin(collider: Collider) -> float:
    """The collider's contact skin, m: SKIN times its size, at least 1 m."""
    return SKIN * max(1.0, collider.size)


def respond(w, n, vs, eps, mu):
    """The seed's collision response on velocities w (k, dim) at normals n, surface velocities vs:
    approaching particles (v_N < 0) get v_N' = -eps v_N and v_T' = max(0, 1 - mu (1 + eps)|v_N|/|v_T|) v_T."""
    vrel = w - vs
    vn = dot(vrel, n)
    vt = vrel - vn[:, None] * n
    speed = norm(vt)
    with np.errstate(divide="ignore", invalid="ignore"):
        keep = np.where(speed > 0, np.maximum(0.0, 1.0 - mu * (1.0 + eps) * np.abs(vn) / speed), 0.0)
    new = vs + (-eps * vn)[:, None] * n + keep[:, None] * vt
    approaching = vn < 0.0
    return np.where(approaching[:, None], new, w), approaching


def slide(X, W, a, n, vs, mu, mus, r):
    """Contact over time r from position X, velocity W under acceleration a, on a surface of normal n moving
    at vs (k, dim each): the normal relative motion is removed, Coulomb friction acts on the tangential
    relative velocity (static from rest while |a_T| <= mus f_N; mu and mus scalars or one per particle).
    Returns (X_end, W_end, f_N)."""
    aN = dot(a, n)
    fN = np.maximum(-aN, 0.0)
    mu = np.broadcast_to(mu, fN.shape)
    aT = a - aN[:, None] * n
    vrel = W - vs
    vT = vrel - dot(vrel, n)[:, None] * n
    speed = norm(vT)
    disp = np.zeros_like(X)
    vend = np.zeros_like(X)
    r = np.broadcast_to(r, speed.shape).astype(float)
    moving = speed > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        uhat = np.where(moving[:, None], vT / speed[:, None], 0.0)
        acc = aT - (mu * fN)[:, None] * uhat
        dec = -dot(acc, uhat)
        ts = np.where(moving & (dec > 0.0), speed / dec, np.inf)
    stops = moving & (ts < r)
    go = moving & ~stops
    disp[go] = vT[go] * r[go, None] + 0.5 * acc[go] * (r[go] ** 2)[:, None]
    vend[go] = vT[go] + acc[go] * r[go, None]
    disp[stops] = vT[stops] * ts[stops, None] + 0.5 * acc[stops] * (ts[stops] ** 2)[:, None]
    # from rest (at the start, or after stopping within the step): static unless |a_T| > mus f_N
    rest = ~moving | stops
    r0 = np.where(stops, r - np.where(stops, ts, 0.0), r)
    aTn = norm(aT)
    slip = rest & (aTn > mus * fN)
    if np.any(slip):
        acc2 = ((aTn[slip] - mu[slip] * fN[slip]) / aTn[slip])[:, None] * aT[slip]
        disp[slip] += 0.5 * acc2 * (r0[slip] ** 2)[:, None]
        vend[slip] = acc2 * r0[slip, None]
    return X + vs * r[:, None] + disp, vs + vend, fN
