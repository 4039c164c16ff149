"""Compiled direct summation of softened mutual gravity, its forces and its potential.

Targets are taken in tiles of TILE particles; for each source in index order the innermost loop runs over the
tile's targets, which are independent, so it vectorises without reassociating any sum: every target adds its
sources one by one in index order, exactly the scalar gather's arithmetic. Tiles are spread over threads and no
two threads write one particle, so results do not depend on the thread count. Each kernel is compiled serial
and parallel from one source and picked by ``inertia._parallel.variant``."""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .._parallel import builds, variant

#: targets per tile: their coordinates and sums stay in L1 while every source streams past them
TILE = 64


@njit(cache=True, inline="always")
def gather_coordinates(x, m, idx):
    """The group's coordinates and masses as contiguous columns (z = 0 in 2-D)."""
    n = idx.shape[0]
    three = x.shape[1] == 3
    px = np.empty(n)
    py = np.empty(n)
    pz = np.zeros(n)
    pm = np.empty(n)
    for a in range(n):
        i = idx[a]
        px[a] = x[i, 0]
        py[a] = x[i, 1]
        if three:
            pz[a] = x[i, 2]
        pm[a] = m[i]
    return px, py, pz, pm


@njit(cache=True, inline="always")
def load_tile(px, py, pz, a0, buf):
    """The coordinates of targets a0 .. a0 + TILE - 1 into buf[0:3 TILE] (past the end: the last particle's,
    computed and dropped) and zero sums in buf[3 TILE:]."""
    n = px.shape[0]
    for t in range(TILE):
        a = min(a0 + t, n - 1)
        buf[t] = px[a]
        buf[TILE + t] = py[a]
        buf[2 * TILE + t] = pz[a]
    buf[3 * TILE:] = 0.0


@njit(cache=True, inline="always")
def separation(buf, t, stride, x, y, z, eps2):
    """d = (target t of a tile buffer, its x, y, z ``stride`` apart) - (x, y, z), and |d|^2 + eps^2."""
    d0 = buf[t] - x
    d1 = buf[stride + t] - y
    d2 = buf[2 * stride + t] - z
    return d0, d1, d2, d0 * d0 + d1 * d1 + d2 * d2 + eps2


def _direct_sums(px, py, pz, pm, eps2, potential, buf, a0):
    """For the tile of targets from a0: with ``potential``, sum_{b != a} m_b / s_ab into buf[3 TILE:4 TILE];
    else sum_{b != a} m_b (x_a - x_b) / s_ab^3 into buf[3 TILE:6 TILE] (s^2 = |x_a - x_b|^2 + eps^2)."""
    for b in range(px.shape[0]):
        xb = px[b]
        yb = py[b]
        zb = pz[b]
        mb = pm[b]
        self_t = b - a0
        if potential:
            for t in range(TILE):
                _, _, _, s2 = separation(buf, t, TILE, xb, yb, zb, eps2)
                w = mb / math.sqrt(s2)
                buf[3 * TILE + t] += 0.0 if t == self_t else w
        else:
            for t in range(TILE):
                d0, d1, d2, s2 = separation(buf, t, TILE, xb, yb, zb, eps2)
                w = mb / (s2 * math.sqrt(s2))
                w = 0.0 if t == self_t else w  # no self-force (and no 0/0 without softening)
                buf[3 * TILE + t] += w * d0
                buf[4 * TILE + t] += w * d1
                buf[5 * TILE + t] += w * d2


def _direct(x, m, idx, G, eps2, potential, out, phi):
    """With ``potential``: phi_a = sum_{b != a} m_b / (|x_a - x_b|^2 + eps^2)^0.5 per group member a (G and
    the sign left out). Else F_i = -G m_i sum_{j != i} m_j (x_i - x_j) / (|x_i - x_j|^2 + eps^2)^1.5 added into
    ``out``.

    One flat buffer per tile with constant offsets (targets' x, y, z, then their sums) lets the compiler see
    that the innermost loop's stores never overlap its loads."""
    n = idx.shape[0]
    px, py, pz, pm = gather_coordinates(x, m, idx)
    three = x.shape[1] == 3
    tiles = (n + TILE - 1) // TILE
    for tile in prange(tiles):
        a0 = tile * TILE
        buf = np.empty(6 * TILE)
        load_tile(px, py, pz, a0, buf)
        direct_sums(px, py, pz, pm, eps2, potential, buf, a0)
        for t in range(min(TILE, n - a0)):
            if potential:
                phi[a0 + t] = buf[3 * TILE + t]
                continue
            i = idx[a0 + t]
            c = -G * pm[a0 + t]
            out[i, 0] += c * buf[3 * TILE + t]
            out[i, 1] += c * buf[4 * TILE + t]
            if three:
                out[i, 2] += c * buf[5 * TILE + t]


#: error_model "numpy": a division by zero gives inf (no Python exception check), so the loops vectorise
COMPILE = {"cache": True, "error_model": "numpy"}
direct_sums = njit(inline="always", **COMPILE)(_direct_sums)
direct_serial, direct_parallel = builds(_direct, **COMPILE)


def direct_forces(x, m, idx, G, eps2, out):
    """Add the group's mutual gravity by direct summation into ``out`` (N, dim)."""
    n = idx.shape[0]
    variant(n * n, direct_serial, direct_parallel)(x, m, idx, G, eps2, False, out, np.zeros(0))


def direct_energy(x, m, idx, G, eps2) -> float:
    """-G sum_{a < b} m_a m_b / (|x_a - x_b|^2 + eps^2)^0.5, as half the sum over ordered pairs."""
    n = idx.shape[0]
    phi = np.zeros(n)
    variant(n * n, direct_serial, direct_parallel)(x, m, idx, G, eps2, True, np.zeros((0, x.shape[1])), phi)
    return -0.5 * G * float(np.sum(m[idx] * phi))
