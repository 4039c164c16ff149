"""The arithmetic of a step's broad-phase bounds (the box of the start positions and the largest reach of the
contact stage's per-particle test), shared by the stage's own pass (``colliders._kernels.path_bounds``) and
by an explicit update that computes them in its loop (``forces.fused``), so that both give the same bits."""
from __future__ import annotations

import math

import numba

#: the slices of the rows that a sliced pass bounds one each, before ``merge_bounds`` merges them in order
BOUND_SLICES = 64


@numba.njit(cache=True, inline="always")
def reach_term(a, b, u, w, h):
    """One coordinate's part of a row's reach sum: (b - a)^2 + h^2 (w - u)^2, for x0 = a, x1 = b (m) and
    v0 = u, v1 = w (m/s); the reach is sqrt(2 x the largest sum)."""
    dx = b - a
    dv = w - u
    return dx * dx + h * h * dv * dv


@numba.njit(cache=True)
def merge_bounds(parts, lo, hi):
    """The bounds of consecutive slices merged in slice order: ``parts`` holds one row per slice, [its box's
    lower corner (dim), its upper corner (dim), its reach]; writes the whole box into lo and hi and returns the
    largest reach. The same min and max as one pass over the rows, so the same numbers (NaN rows are ignored
    alike, ties keep the first row's value)."""
    dim = lo.shape[0]
    reach = 0.0
    for j in range(dim):
        lo[j] = math.inf
        hi[j] = -math.inf
    for c in range(parts.shape[0]):
        for j in range(dim):
            lo[j] = min(lo[j], parts[c, j])
            hi[j] = max(hi[j], parts[c, dim + j])
        reach = max(reach, parts[c, 2 * dim])
    return reach
