"""A Barnes-Hut octree for softened mutual gravity: monopole and quadrupole moments, built deterministically
and walked per target particle.

Build: particles sorted by their 63-bit Morton key (a stable sort, so ties keep index order); the nodes are
the key-prefix cells that hold particles, stored in depth-first pre-order (a node's first child is the next
node, ``skip`` jumps past its subtree), a cell with at most LEAF particles (or at the deepest level) is a leaf.
Moments are taken per node from its own particles in sorted order. Walk: one target per iteration of a
parallel loop, each visiting the nodes in the same fixed order and writing only its own sums, so the result
is the same for every thread count. A node is accepted when the target lies farther from its centre of mass
than side/theta + delta (delta: the centre of mass's offset from the cell's centre, which keeps the error
bounded for lopsided cells); otherwise its children are opened, and a leaf's particles are summed directly.

With s^2 = |d|^2 + eps^2, d = x - c (c the node's centre of mass, M its mass, Q its second moment about c),
the Taylor expansion of the softened potential -G m/s to second order gives

    phi(x) = -G (M/s + (3 d.Q.d/s^5 - tr Q/s^3)/2)
    a(x)   = -G (M d/s^3 - 3 Q d/s^5 - (3/2 tr Q/s^5 - 15/2 d.Q.d/s^7) d).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .._parallel import builds, variant
from ._gravity_kernels import separation

#: particles a leaf holds at most
LEAF = 16
#: targets a walk serves at most (a node's particles, taken together)
GROUP = 64
#: bits per coordinate of the Morton key (3 x 21 = 63)
LEVELS = 21
#: columns of the node arrays: integers (first particle, one past the last, skip, is-leaf) and floats
#: (centre of mass x, y, z, mass, Q xx, yy, zz, xy, xz, yz, squared acceptance distance)
I_START, I_END, I_SKIP, I_LEAF = range(4)
F_CX, F_CY, F_CZ, F_M, F_QXX, F_QYY, F_QZZ, F_QXY, F_QXZ, F_QYZ, F_R2 = range(11)
COMPILE = {"cache": True, "error_model": "numpy"}


def _spread(q):
    """The 21 low bits of each uint64 of ``q`` spread to every third bit."""
    q = q & np.uint64(0x1FFFFF)
    for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF), (8, 0x100F00F00F00F00F),
                        (4, 0x10C30C30C30C30C3), (2, 0x1249249249249249)):
        q = (q | (q << np.uint64(shift))) & np.uint64(mask)
    return q


def morton_order(p: np.ndarray):
    """(order, keys, lower corner, side) for points ``p`` (n, 3): the stable order of their Morton keys in the
    bounding cube, the sorted keys as int64, and the cube."""
    lo = p.min(axis=0)
    side = float(np.max(p.max(axis=0) - lo))
    side = side * (1.0 + 1e-12) if side > 0.0 else 1.0
    top = (1 << LEVELS) - 1
    q = np.clip(((p - lo) * ((1 << LEVELS) / side)).astype(np.int64), 0, top).astype(np.uint64)
    keys = (_spread(q[:, 0]) << np.uint64(2)) | (_spread(q[:, 1]) << np.uint64(1)) | _spread(q[:, 2])
    order = np.argsort(keys, kind="stable")
    return order, keys[order].astype(np.int64), lo, side


@njit(cache=True)
def _grow(ints, floats):
    """The node arrays with twice the rows (the first rows copied)."""
    ni = np.zeros((2 * ints.shape[0], ints.shape[1]), dtype=np.int64)
    nf = np.zeros((2 * floats.shape[0], floats.shape[1]))
    ni[:ints.shape[0]] = ints
    nf[:floats.shape[0]] = floats
    return ni, nf


@njit(cache=True)
def build_nodes(keys, lo, side):
    """The cells in depth-first pre-order: (ints, centres, count). ``ints`` rows are I_START .. I_LEAF;
    ``centres`` rows the cell's geometric centre and side."""
    n = keys.shape[0]
    cap = max(64, 2 * n // LEAF + 16)
    ints = np.zeros((cap, 4), dtype=np.int64)
    geo = np.zeros((cap, 4))
    parent = np.full(cap, -1, dtype=np.int64)
    depth = 8 * (LEVELS + 2)
    st_range = np.zeros((depth, 4), dtype=np.int64)  # start, end, level, parent
    st_geo = np.zeros((depth, 4))
    st_range[0, 0], st_range[0, 1], st_range[0, 2], st_range[0, 3] = 0, n, 0, -1
    st_geo[0, 0], st_geo[0, 1], st_geo[0, 2], st_geo[0, 3] = lo[0] + side / 2, lo[1] + side / 2, lo[2] + side / 2, side
    sp = 1
    count = 0
    bounds = np.zeros(9, dtype=np.int64)
    while sp > 0:
        sp -= 1
        s, e, level, up = st_range[sp, 0], st_range[sp, 1], st_range[sp, 2], st_range[sp, 3]
        cx, cy, cz, h = st_geo[sp, 0], st_geo[sp, 1], st_geo[sp, 2], st_geo[sp, 3]
        if count == ints.shape[0]:
            ints, geo = _grow(ints, geo)
            bigger = np.full(ints.shape[0], -1, dtype=np.int64)
            bigger[:count] = parent[:count]
            parent = bigger
        node = count
        count += 1
        ints[node, I_START] = s
        ints[node, I_END] = e
        parent[node] = up
        geo[node, 0], geo[node, 1], geo[node, 2], geo[node, 3] = cx, cy, cz, h
        if e - s <= LEAF or level == LEVELS:
            ints[node, I_LEAF] = 1
            continue
        shift = 3 * (LEVELS - 1 - level)
        bounds[0] = s
        for octant in range(8):  # first particle past octant: binary search, the octant rises along the range
            a, b = bounds[octant], e
            while a < b:
                mid = (a + b) // 2
                if (keys[mid] >> shift) & 7 <= octant:
                    a = mid + 1
                else:
                    b = mid
            bounds[octant + 1] = a
        for octant in range(7, -1, -1):  # pushed in reverse, so octant 0 comes off the stack first
            if bounds[octant + 1] > bounds[octant]:
                st_range[sp, 0], st_range[sp, 1], st_range[sp, 2], st_range[sp, 3] = \
                    bounds[octant], bounds[octant + 1], level + 1, node
                q = h / 4
                st_geo[sp, 0] = cx + (q if octant & 4 else -q)
                st_geo[sp, 1] = cy + (q if octant & 2 else -q)
                st_geo[sp, 2] = cz + (q if octant & 1 else -q)
                st_geo[sp, 3] = h / 2
                sp += 1
    size = np.ones(count, dtype=np.int64)  # nodes in each subtree: children come after their parent
    for node in range(count - 1, 0, -1):
        size[parent[node]] += size[node]
    for node in range(count):
        ints[node, I_SKIP] = node + size[node]
    return ints[:count].copy(), geo[:count].copy(), count


def _moments(px, py, pz, pm, ints, geo, theta, out):
    """Each node's centre of mass, mass, second moment about it and squared acceptance distance, from its own
    particles in sorted order."""
    for node in prange(ints.shape[0]):
        s, e = ints[node, I_START], ints[node, I_END]
        mass = 0.0
        sx = 0.0
        sy = 0.0
        sz = 0.0
        for j in range(s, e):
            mass += pm[j]
            sx += pm[j] * px[j]
            sy += pm[j] * py[j]
            sz += pm[j] * pz[j]
        if mass > 0.0:
            cx, cy, cz = sx / mass, sy / mass, sz / mass
        else:
            cx, cy, cz = geo[node, 0], geo[node, 1], geo[node, 2]
        qxx = 0.0
        qyy = 0.0
        qzz = 0.0
        qxy = 0.0
        qxz = 0.0
        qyz = 0.0
        for j in range(s, e):
            dx = px[j] - cx
            dy = py[j] - cy
            dz = pz[j] - cz
            qxx += pm[j] * dx * dx
            qyy += pm[j] * dy * dy
            qzz += pm[j] * dz * dz
            qxy += pm[j] * dx * dy
            qxz += pm[j] * dx * dz
            qyz += pm[j] * dy * dz
        ox, oy, oz = cx - geo[node, 0], cy - geo[node, 1], cz - geo[node, 2]
        reach = geo[node, 3] / theta + math.sqrt(ox * ox + oy * oy + oz * oz)
        row = out[node]
        row[F_CX], row[F_CY], row[F_CZ], row[F_M] = cx, cy, cz, mass
        row[F_QXX], row[F_QYY], row[F_QZZ], row[F_QXY], row[F_QXZ], row[F_QYZ] = qxx, qyy, qzz, qxy, qxz, qyz
        row[F_R2] = reach * reach


@njit(cache=True)
def target_groups(ints, size):
    """The walk's target groups: the highest nodes with at most ``size`` particles (or leaves), disjoint and in
    sorted order, as (start, end) rows."""
    count = ints.shape[0]
    out = np.zeros((count, 2), dtype=np.int64)
    k = 0
    node = 0
    while node < count:
        if ints[node, I_END] - ints[node, I_START] <= size or ints[node, I_LEAF]:
            out[k, 0] = ints[node, I_START]
            out[k, 1] = ints[node, I_END]
            k += 1
            node = ints[node, I_SKIP]
        else:
            node += 1
    return out[:k].copy()


def _walk(px, py, pz, pm, ints, nodes, groups, eps2, potential, acc, phi):
    """Per target group (a parallel loop): one walk accepts a node when the group's bounding box lies farther
    than its acceptance distance from its centre of mass (so it is accepted for every target of the group),
    and each accepted node or leaf particle is applied to the group's targets in turn, in a loop over the
    targets that vectorises. acc[a] = a(x_a)/G and, if ``potential``, phi[a] = -phi(x_a)/G (sorted order)."""
    count = ints.shape[0]
    for g in prange(groups.shape[0]):
        s = groups[g, 0]
        ng = groups[g, 1] - s
        buf = np.zeros(7 * GROUP)  # the targets' x, y, z, then their sums: a x, y, z and -phi/G
        lo0 = hi0 = px[s]
        lo1 = hi1 = py[s]
        lo2 = hi2 = pz[s]
        for t in range(ng):
            buf[t] = px[s + t]
            buf[GROUP + t] = py[s + t]
            buf[2 * GROUP + t] = pz[s + t]
            lo0, hi0 = min(lo0, px[s + t]), max(hi0, px[s + t])
            lo1, hi1 = min(lo1, py[s + t]), max(hi1, py[s + t])
            lo2, hi2 = min(lo2, pz[s + t]), max(hi2, pz[s + t])
        node = 0
        while node < count:
            cx = nodes[node, F_CX]
            cy = nodes[node, F_CY]
            cz = nodes[node, F_CZ]
            gx = max(lo0 - cx, 0.0, cx - hi0)
            gy = max(lo1 - cy, 0.0, cy - hi1)
            gz = max(lo2 - cz, 0.0, cz - hi2)
            if gx * gx + gy * gy + gz * gz > nodes[node, F_R2]:
                mass = nodes[node, F_M]
                qxx = nodes[node, F_QXX]
                qyy = nodes[node, F_QYY]
                qzz = nodes[node, F_QZZ]
                qxy = nodes[node, F_QXY]
                qxz = nodes[node, F_QXZ]
                qyz = nodes[node, F_QYZ]
                trq = qxx + qyy + qzz
                for t in range(ng):
                    dx, dy, dz, s2 = separation(buf, t, GROUP, cx, cy, cz, eps2)
                    inv = 1.0 / math.sqrt(s2)
                    inv2 = inv * inv
                    inv3 = inv * inv2
                    inv5 = inv3 * inv2
                    qx = qxx * dx + qxy * dy + qxz * dz
                    qy = qxy * dx + qyy * dy + qyz * dz
                    qz = qxz * dx + qyz * dy + qzz * dz
                    dqd = dx * qx + dy * qy + dz * qz
                    radial = -mass * inv3 + 1.5 * trq * inv5 - 7.5 * dqd * inv5 * inv2
                    buf[3 * GROUP + t] += radial * dx + 3.0 * inv5 * qx
                    buf[4 * GROUP + t] += radial * dy + 3.0 * inv5 * qy
                    buf[5 * GROUP + t] += radial * dz + 3.0 * inv5 * qz
                    if potential:
                        buf[6 * GROUP + t] += mass * inv + 0.5 * (3.0 * dqd * inv5 - trq * inv3)
                node = ints[node, I_SKIP]
            elif ints[node, I_LEAF]:
                for j in range(ints[node, I_START], ints[node, I_END]):
                    xj = px[j]
                    yj = py[j]
                    zj = pz[j]
                    mj = pm[j]
                    self_t = j - s
                    for t in range(ng):
                        ex, ey, ez, s2 = separation(buf, t, GROUP, xj, yj, zj, eps2)
                        inv = 1.0 / math.sqrt(s2)
                        w = mj * inv
                        w3 = w * inv * inv
                        if t == self_t:  # no self-force (and no 1/0 without softening)
                            w = 0.0
                            w3 = 0.0
                        buf[3 * GROUP + t] -= w3 * ex
                        buf[4 * GROUP + t] -= w3 * ey
                        buf[5 * GROUP + t] -= w3 * ez
                        if potential:
                            buf[6 * GROUP + t] += w
                node = ints[node, I_SKIP]
            else:
                node += 1
        for t in range(ng):
            acc[s + t, 0] = buf[3 * GROUP + t]
            acc[s + t, 1] = buf[4 * GROUP + t]
            acc[s + t, 2] = buf[5 * GROUP + t]
            if potential:
                phi[s + t] = buf[6 * GROUP + t]


moments_serial, moments_parallel = builds(_moments, **COMPILE)
walk_serial, walk_parallel = builds(_walk, **COMPILE)


class Octree:
    """The tree of one set of positions: ``p`` (n, 3) and masses ``m`` (n,), opening angle ``theta``."""

    def __init__(self, p: np.ndarray, m: np.ndarray, theta: float):
        self.order, keys, lo, side = morton_order(p)
        sorted_p = p[self.order]
        self.px, self.py, self.pz = (np.ascontiguousarray(sorted_p[:, k]) for k in range(3))
        self.pm = np.ascontiguousarray(m[self.order])
        self.ints, geo, _ = build_nodes(keys, lo, side)
        self.nodes = np.zeros((self.ints.shape[0], 11))
        self.groups = target_groups(self.ints, GROUP)
        variant(len(self.px), moments_serial, moments_parallel)(self.px, self.py, self.pz, self.pm, self.ints,
                                                                geo, theta, self.nodes)

    def field(self, eps2: float, potential: bool):
        """(acceleration / G, (n, 3), and -potential / G per particle (n,) or None), in the input's order."""
        n = len(self.px)
        acc = np.empty((n, 3))
        phi = np.empty(n if potential else 0)
        variant(n * 64, walk_serial, walk_parallel)(self.px, self.py, self.pz, self.pm, self.ints, self.nodes,
                                                   self.groups, eps2, potential, acc, phi)
        out_acc = np.empty_like(acc)
        out_acc[self.order] = acc
        if not potential:
            return out_acc, None
        out_phi = np.empty(n)
        out_phi[self.order] = phi
        return out_acc, out_phi
