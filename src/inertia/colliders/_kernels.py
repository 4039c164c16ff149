"""The colliders' compiled kernels: the broad-phase tests, a fixed sphere's conservative advancement and the
triangle mesh's signed distance."""
from __future__ import annotations

import math

import numba
import numpy as np

from .._bounds import BOUND_SLICES, merge_bounds, reach_term
from .._parallel import variant


@numba.njit(cache=True, inline="always")
def _reach(x0, x1, v0, v1, h, i):
    """sqrt(2 (|x1 - x0|^2 + h^2 |v1 - v0|^2)) >= |x1 - x0| + h |v1 - v0|: how far the path can get."""
    s = 0.0
    for j in range(x0.shape[1]):
        s += reach_term(x0[i, j], x1[i, j], v0[i, j], v1[i, j], h)
    return math.sqrt(2.0 * s)

@numba.njit(cache=True)
def near_ball(x0, x1, v0, v1, h, c, R, out):
    """out[i]: the path from x0[i] may reach the ball of radius R about c."""
    for i in range(x0.shape[0]):
        d2 = 0.0
        for j in range(x0.shape[1]):
            e = x0[i, j] - c[j]
            d2 += e * e
        lim = R + _reach(x0, x1, v0, v1, h, i)
        out[i] = d2 <= lim * lim

@numba.njit(cache=True)
def near_halfspace(x0, x1, v0, v1, h, p, n, margin, out):
    """out[i]: the path from x0[i] may come within margin of the plane through p with unit normal n."""
    for i in range(x0.shape[0]):
        d = 0.0
        for j in range(x0.shape[1]):
            d += (x0[i, j] - p[j]) * n[j]
        out[i] = d - margin <= _reach(x0, x1, v0, v1, h, i)

@numba.njit(cache=True)
def path_bounds(x0, x1, v0, v1, h, lo, hi):
    """The box [lo, hi] of the x0 rows, and the largest reach of near_ball's test (the square root taken
    once, of the largest sum); one pass for every collider's whole-step test (Collider.far_from). Written
    out for 2-D and 3-D with register accumulators."""
    three = x0.shape[1] == 3
    lo0 = lo1 = lo2 = math.inf
    hi0 = hi1 = hi2 = -math.inf
    s_max = 0.0
    for i in range(x0.shape[0]):
        a0 = x0[i, 0]
        a1 = x0[i, 1]
        lo0 = min(lo0, a0)
        hi0 = max(hi0, a0)
        lo1 = min(lo1, a1)
        hi1 = max(hi1, a1)
        s = 0.0
        s += reach_term(a0, x1[i, 0], v0[i, 0], v1[i, 0], h)
        s += reach_term(a1, x1[i, 1], v0[i, 1], v1[i, 1], h)
        if three:
            a2 = x0[i, 2]
            lo2 = min(lo2, a2)
            hi2 = max(hi2, a2)
            s += reach_term(a2, x1[i, 2], v0[i, 2], v1[i, 2], h)
        s_max = max(s_max, s)
    lo[0], lo[1], hi[0], hi[1] = lo0, lo1, hi0, hi1
    if three:
        lo[2], hi[2] = lo2, hi2
    return math.sqrt(2.0 * s_max)


@numba.njit(parallel=True, cache=True)
def _path_bounds_sliced(x0, x1, v0, v1, h, lo, hi):
    """path_bounds in parallel: path_bounds of BOUND_SLICES consecutive slices of the rows, merged in slice
    order (merge_bounds), which gives exactly path_bounds' result."""
    n, dim = x0.shape
    k = BOUND_SLICES
    parts = np.empty((k, 2 * dim + 1))
    for c in numba.prange(k):
        a = c * n // k
        b = (c + 1) * n // k
        parts[c, 2 * dim] = path_bounds(x0[a:b], x1[a:b], v0[a:b], v1[a:b], h, parts[c, :dim],
                                        parts[c, dim:2 * dim])
    return merge_bounds(parts, lo, hi)


def step_bounds(x0, x1, v0, v1, h, lo, hi) -> float:
    """path_bounds (the box [lo, hi] of the x0 rows, written, and the largest reach, returned) by its serial
    or its parallel build, by the one rule of inertia._parallel; both give the same numbers."""
    return variant(x0.shape[0], path_bounds, _path_bounds_sliced)(x0, x1, v0, v1, h, lo, hi)


@numba.njit(cache=True)
def sphere_advance(p, u, a, r, c, R, tol, max_iter, out, split):
    """Collider.first_hit for a fixed sphere of radius R (thickness included), particle by particle."""
    dim = p.shape[1]
    X = np.empty(dim)
    for i in range(p.shape[0]):
        su = sa = sua = 0.0
        for j in range(dim):
            su += u[i, j] * u[i, j]
            w = u[i, j] + a[i, j] * r[i]
            sua += w * w
            sa += a[i, j] * a[i, j]
        speed = max(math.sqrt(su), math.sqrt(sua))
        if speed < 1e-300:
            speed = 1e-300
        tau = 0.0
        done = False
        for _ in range(max_iter):
            d2 = 0.0
            vn = 0.0
            for j in range(dim):
                X[j] = p[i, j] + u[i, j] * tau + 0.5 * a[i, j] * tau * tau - c[j]
                d2 += X[j] * X[j]
            dist = math.sqrt(d2)
            psi = dist - R
            if dist > 0:
                for j in range(dim):
                    vn += (u[i, j] + a[i, j] * tau) * X[j] / dist
            else:
                vn = u[i, dim - 1] + a[i, dim - 1] * tau
            near = psi <= tol
            if near and vn < 0.0:
                out[i] = tau
                done = True
                break
            # moving with the surface, or leaving it with too little of the path left to move tol: no impact
            if near and (vn <= 1e-9 * speed or speed * (r[i] - tau) <= tol):
                done = True
                break
            if tau >= r[i]:  # the path's end was looked at: a particle may reach the surface exactly there
                done = True
                break
            if near:
                step = min(max(2.0 * tol / max(vn, 1e-300), r[i] * 2.0 ** -20), r[i] * 2.0 ** -10)
            else:
                step = psi / speed
            tau = min(tau + step, r[i])
        if not done:
            out[i] = tau
            split[i] = True

@numba.njit(cache=True)
def closest_on_triangle(p, a, b, c):
    """Closest point to p on triangle abc (Ericson, Real-Time Collision Detection, 5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = ab @ ap, ac @ ap
    if d1 <= 0.0 and d2 <= 0.0:
        return a
    bp = p - b
    d3, d4 = ab @ bp, ac @ bp
    if d3 >= 0.0 and d4 <= d3:
        return b
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        return a + d1 / (d1 - d3) * ab
    cp = p - c
    d5, d6 = ab @ cp, ac @ cp
    if d6 >= 0.0 and d5 <= d6:
        return c
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        return a + d2 / (d2 - d6) * ac
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b)
    denom = 1.0 / (va + vb + vc)
    return a + ab * (vb * denom) + ac * (vc * denom)

@numba.njit(cache=True)
def mesh_sdf(X, tris, normals, phi, grad):
    """Signed distance to a closed mesh: the nearest point over all triangles, the sign from the generalized
    winding number (robust for closed meshes: 1 inside, 0 outside)."""
    for k in range(X.shape[0]):
        p = X[k]
        best = np.inf
        bq = p.copy()
        bt = 0
        wind = 0.0
        for f in range(tris.shape[0]):
            a, b, c = tris[f, 0], tris[f, 1], tris[f, 2]
            q = closest_on_triangle(p, a, b, c)
            d = p - q
            dd = d @ d
            if dd < best:
                best, bq, bt = dd, q, f
            # solid angle of the triangle seen from p (Van Oosterom & Strackee)
            ra, rb, rc = a - p, b - p, c - p
            la, lb, lc = math.sqrt(ra @ ra), math.sqrt(rb @ rb), math.sqrt(rc @ rc)
            num = ra[0] * (rb[1] * rc[2] - rb[2] * rc[1]) - ra[1] * (rb[0] * rc[2] - rb[2] * rc[0]) \
                + ra[2] * (rb[0] * rc[1] - rb[1] * rc[0])
            den = la * lb * lc + (ra @ rb) * lc + (rb @ rc) * la + (rc @ ra) * lb
            wind += 2.0 * math.atan2(num, den)
        dist = math.sqrt(best)
        inside = wind / (4.0 * math.pi) > 0.5
        phi[k] = -dist if inside else dist
        if dist > 1e-14:
            g = (p - bq) / dist
            if inside:
                g = -g
        else:
            g = normals[bt].copy()
        grad[k] = g

