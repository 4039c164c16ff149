"""Compiled hot loops. Forces are gathered per particle in a fixed order (no atomics), so results are
independent of the thread count. Each kernel is compiled twice from one source: serial for small systems
(no thread start-up per call) and parallel for large ones, picked by one rule (``inertia._parallel.variant``)."""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .._parallel import builds, variant

#: the smallest normal float64: a zero-length spring's direction d/l is used only where l^2 >= TINY
#: (below, 1/l^2 overflows)
TINY = float(np.finfo(np.float64).tiny)
#: fast-math without the no-NaN / no-infinity assumptions, so a blow-up still shows as NaN
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


@njit(cache=True, inline="always", fastmath=FASTMATH)
def spring_coefficients(l2, dvd, Kl, invL, Kz, dL, simple):
    """The seed's spring law as F_i = c_d d + c_v dv, with d = x_i - x_j, dv = v_i - v_j, l = |d|:

        nonzero rest length L:  F = -K (l/L - 1) d/l = K (1/l - 1/L) d      (K per unit strain)
        zero rest length:       F = -K d                                   (K in N/m)
        along damping:          F += -D ((dv . u)/L) u = -(D/L) (dv . d)/l^2 d  (L taken as 1 if L = 0)
        simple damping:         F += -D dv

    with per-spring constants set once: Kl = K, invL = 1/L, Kz = 0 for L > 0; Kl = invL = 0, Kz = K for
    L = 0; dL = D/L (D if L = 0 or simple). One square root, one division; a spring at its rest length gives
    exactly zero force when invL was computed by ``inverse_length`` from the same positions. A
    zero-length spring takes no square root, except for along damping where l^2 >= TINY (below it, as at
    l = 0, the direction is undefined and that damping term is left out).
    """
    if invL == 0.0:  # zero rest length: -K d needs no direction, and along damping only a representable one
        if simple:
            return -Kz, -dL
        if dL == 0.0 or not l2 >= TINY:
            return -Kz, 0.0
    inv_l = 1.0 / math.sqrt(l2) if l2 > 0.0 else 0.0
    if simple:
        return Kl * (inv_l - invL) - Kz, -dL
    return Kl * (inv_l - invL) - Kz - dL * dvd * inv_l * inv_l, 0.0


@njit(cache=True, fastmath=FASTMATH)
def inverse_length(x, pairs):
    """1/|x_i - x_j| per pair, with the force kernel's own arithmetic."""
    m = pairs.shape[0]
    dim = x.shape[1]
    out = np.empty(m)
    for s in range(m):
        l2 = 0.0
        for k in range(dim):
            dk = x[pairs[s, 0], k] - x[pairs[s, 1], k]
            l2 += dk * dk
        out[s] = 1.0 / math.sqrt(l2) if l2 > 0.0 else 0.0
    return out


def _spring_pass(x, v, pairs, constants, simple, f):
    """Per spring s: its force on its first particle, f[s] (``constants[s]`` = Kl, invL, Kz, dL of
    spring_coefficients). Written out for 2-D and 3-D (the z terms vanish in 2-D) with 32-bit indices and
    the four constants of a spring side by side, to keep the memory traffic low."""
    m = pairs.shape[0]
    three = x.shape[1] == 3
    for s in prange(m):
        i = pairs[s, 0]
        j = pairs[s, 1]
        d0 = x[i, 0] - x[j, 0]
        d1 = x[i, 1] - x[j, 1]
        d2 = x[i, 2] - x[j, 2] if three else 0.0
        w0 = v[i, 0] - v[j, 0]
        w1 = v[i, 1] - v[j, 1]
        w2 = v[i, 2] - v[j, 2] if three else 0.0
        c_d, c_v = spring_coefficients(d0 * d0 + d1 * d1 + d2 * d2, d0 * w0 + d1 * w1 + d2 * w2,
                                       constants[s, 0], constants[s, 1], constants[s, 2], constants[s, 3],
                                       simple)
        f[s, 0] = c_d * d0 + c_v * w0
        f[s, 1] = c_d * d1 + c_v * w1
        if three:
            f[s, 2] = c_d * d2 + c_v * w2


@njit(cache=True, inline="always")
def spring_gather(i, f, offsets, incident, three):
    """The spring forces on particle i from the per-spring forces f of ``_spring_pass``, summed over
    its incident springs in a fixed order, +f[s] as first particle, -f[s] as second (``incident`` holds s,
    or -1 - s for the second particle), in register accumulators."""
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for p in range(offsets[i], offsets[i + 1]):
        q = incident[p]
        if q >= 0:
            a0 += f[q, 0]
            a1 += f[q, 1]
            if three:
                a2 += f[q, 2]
        else:
            q = -1 - q
            a0 -= f[q, 0]
            a1 -= f[q, 1]
            if three:
                a2 -= f[q, 2]
    return a0, a1, a2


def _spring_add(f, offsets, incident, out):
    """out[i] += the spring forces on particle i (``spring_gather``), particle by particle."""
    three = out.shape[1] == 3
    for i in prange(out.shape[0]):
        a0, a1, a2 = spring_gather(i, f, offsets, incident, three)
        out[i, 0] += a0
        out[i, 1] += a1
        if three:
            out[i, 2] += a2


def _anchor_add(x, v, idx, xt, vt, Kl, invL, Kz, dL, simple, out):
    dim = x.shape[1]
    for a in range(idx.shape[0]):
        i = idx[a]
        l2 = 0.0
        dvd = 0.0
        for k in range(dim):
            dk = x[i, k] - xt[a, k]
            l2 += dk * dk
            dvd += dk * (v[i, k] - vt[a, k])
        c_d, c_v = spring_coefficients(l2, dvd, Kl[a], invL[a], Kz[a], dL[a], simple)
        for k in range(dim):
            out[i, k] += c_d * (x[i, k] - xt[a, k]) + c_v * (v[i, k] - vt[a, k])


# the parallel build is compiled in each process, not loaded from Numba's disk cache: loaded, it computed other
# bits than compiled (tests/test_determinism.py), so a run and its resume in another process differed
spring_pass_serial, spring_pass_parallel = builds(_spring_pass, cache=True, fastmath=FASTMATH,
                                                  parallel_options={"cache": False})
_spring_add_serial, _spring_add_parallel = builds(_spring_add, cache=True)
anchor_add = njit(cache=True, fastmath=FASTMATH)(_anchor_add)


def spring_pass(x, v, pairs, constants, simple, f):
    variant(pairs.shape[0], spring_pass_serial, spring_pass_parallel)(x, v, pairs, constants, simple, f)


def spring_forces(x, v, pairs, constants, simple, f, offsets, incident, out):
    """Pass 1 per spring (``_spring_pass``, into the scratch f), pass 2 per particle (``_spring_add``:
    a gather in a fixed order, no two threads writing one particle)."""
    spring_pass(x, v, pairs, constants, simple, f)
    variant(pairs.shape[0], _spring_add_serial, _spring_add_parallel)(f, offsets, incident, out)


def _drag_add(v, idx, coeff, wind, out):
    """F_i = -c_i (v_i - w) for i in idx."""
    dim = v.shape[1]
    for a in prange(idx.shape[0]):
        i = idx[a]
        for k in range(dim):
            out[i, k] -= coeff[a] * (v[i, k] - wind[k])


_drag_serial, _drag_parallel = builds(_drag_add, cache=True)


def drag_add(v, idx, coeff, wind, out):
    variant(idx.shape[0], _drag_serial, _drag_parallel)(v, idx, coeff, wind, out)


@njit(cache=True)
def scatter_blocks(data, pos, blocks, weight):
    """data[pos[k]] += weight * blocks[k] for pos[k] >= 0 (serial: a fixed summation order)."""
    dim = blocks.shape[1]
    for k in range(pos.shape[0]):
        p = pos[k]
        if p >= 0:
            for a in range(dim):
                for b in range(dim):
                    data[p, a, b] += weight * blocks[k, a, b]


@njit(cache=True)
def spring_jacobian_scatter(data, pos, x, v, pairs, K, L, D, simple, mode, cx, cv):
    """The blocks of springs.spring_jacobian_blocks, computed and added in one pass: for spring s with
    blocks Bx = dF_i/dd, Bv = dF_i/ddv, adds cx Bx + cv Bv at the pair_structure positions pos[s] (i,i),
    pos[m+s] (i,j) with the opposite sign, pos[2m+s] (j,j), pos[3m+s] (j,i) with the opposite sign.
    mode: 0 exact, 1 symmetric, 2 definite, 3 velocity (Bx left out)."""
    m = pairs.shape[0]
    dim = x.shape[1]
    B = np.zeros((dim, dim))
    u = np.zeros(dim)
    pdv = np.zeros(dim)
    for s in range(m):
        i, j = pairs[s, 0], pairs[s, 1]
        l2 = 0.0
        for a in range(dim):
            u[a] = x[i, a] - x[j, a]
            l2 += u[a] * u[a]
        l = np.sqrt(l2)
        # a zero-length spring needs its direction only for along damping, and only where l^2 >= TINY
        if L[s] == 0.0 and (simple or D[s] == 0.0 or not l2 >= TINY):
            l = 0.0
        if l > 0:
            for a in range(dim):
                u[a] /= l
        Ls = L[s] if L[s] > 0 else 1.0
        B[:, :] = 0.0
        if mode != 3 and cx != 0.0:
            if L[s] > 0:
                k = K[s] / L[s]
                ratio = L[s] / l if l > 0 else 0.0
            else:
                k = K[s]
                ratio = 0.0
            lateral = 1.0 - ratio
            if mode == 2 and lateral < 0.0:
                lateral = 0.0
            for a in range(dim):
                for b in range(dim):
                    B[a, b] = -cx * k * ratio * u[a] * u[b]
                B[a, a] -= cx * k * lateral
            if mode == 0 and D[s] != 0.0 and not simple and l > 0:
                c = D[s] / Ls
                udv = 0.0
                for a in range(dim):
                    udv += u[a] * (v[i, a] - v[j, a])
                for a in range(dim):
                    pdv[a] = (v[i, a] - v[j, a]) - udv * u[a]
                for a in range(dim):
                    for b in range(dim):
                        P = (1.0 if a == b else 0.0) - u[a] * u[b]
                        B[a, b] -= cx * (c / l) * (u[a] * pdv[b] + udv * P)
        if D[s] != 0.0 and cv != 0.0:
            if simple:
                for a in range(dim):
                    B[a, a] -= cv * D[s]
            elif l > 0:
                c = D[s] / Ls
                for a in range(dim):
                    for b in range(dim):
                        B[a, b] -= cv * c * u[a] * u[b]
        for q in range(4):
            p = pos[q * m + s]
            if p >= 0:
                sign = 1.0 if q % 2 == 0 else -1.0
                for a in range(dim):
                    for b in range(dim):
                        data[p, a, b] += sign * B[a, b]
