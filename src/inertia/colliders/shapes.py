"""The analytic shapes: Plane (a line in 2-D), Sphere (a circle in 2-D), Box (oriented) and Capsule, each with
its signed distance and curvature in closed form, its exact time of impact where it has one, and its drawing."""
from __future__ import annotations

import math

import numpy as np

from .._checks import finite_vector, number
from .._vec import dot, norm
from ..errors import SceneError
from ._kernels import near_halfspace, sphere_advance
from .base import FAR_SLACK, MAX_ADVANCE, Collider
from .motion import rotation_matrix


class Plane(Collider):
    """The half-space n . (x - point) <= 0 is solid: the ground (a line in 2-D).

    Args:
        point: a point of the surface, m.
        normal: the outward normal (normalised here); the side it points away from is solid.
        dim: 2 or 3 (default: the length of ``point``).
        **material: the Collider keywords: ``restitution``, ``friction``, ``friction_static``, ``thickness``
            (m), ``detection``, the motion (``velocity``, ``angular_velocity``, ``keyframes``) and ``name``.

    Example:
        ```python
        ground = Plane([0, 0, 0], [0, 1, 0], restitution=0.5, friction=0.3)
        ```
    """

    type_name = "plane"

    def __init__(self, point, normal, dim: int | None = None, **material):
        dim = dim or len(point)
        self.point = finite_vector(point, dim, "point")
        normal = finite_vector(normal, dim, "normal")
        length = float(np.linalg.norm(normal))
        if length == 0.0:
            raise SceneError("must not be the zero vector", key="normal")
        self.normal = normal / length
        self._normal_floats = self.normal.tolist()  # for _far, which runs every step
        self.center, self.size = self.point, 1.0
        super().__init__(dim, **material)

    def _sdf(self, X):
        return (X - self.point) @ self.normal, np.broadcast_to(self.normal, X.shape).copy()

    def _hessian(self, X, phi, g):
        return np.zeros((len(X), self.dim, self.dim))

    def first_hit(self, p, u, a, t0, r):
        """Exact: for a plane moving at constant velocity V, psi(tau) = psi0 + w tau + alpha tau^2 / 2 with
        w = n . (u - V), alpha = n . a; the first root where psi decreases.

        ``p``, ``u``, ``a``, ``t0``, ``r``: see Collider.first_hit.
        """
        if not self.motion.translating_uniformly:
            return super().first_hit(p, u, a, t0, r)
        n = self.normal
        V = np.zeros(self.dim) if self.motion.velocity is None else self.motion.velocity
        q = self.point + np.outer(t0, V)
        psi0 = dot(p - q, np.broadcast_to(n, p.shape)) - self.thickness
        w = (u - V) @ n
        al = a @ n
        tau = np.full(len(p), np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            disc = w * w - 2.0 * al * psi0
            sq = np.sqrt(np.maximum(disc, 0.0))
            # the root with psi' = w + alpha tau = -sqrt(disc), written without cancellation
            root = np.where(w < 0.0, 2.0 * psi0 / (sq - w), (-w - sq) / al)
            lin = np.where(w < 0.0, -psi0 / w, np.inf)
        root = np.where(al == 0.0, lin, np.where(disc >= 0.0, root, np.inf))
        touching = (psi0 <= self.tolerance) & (w < 0.0)
        root = np.where(touching, 0.0, root)
        ok = (root >= 0.0) & (root <= r)
        tau[ok] = root[ok]
        return tau, np.zeros(len(p), dtype=bool)

    def _far(self, lo, hi, reach, c, margin):
        """The box's lowest corner above the plane by more than the margin plus the reach."""
        if self.motion.omega is not None:
            return False
        low = 0.0
        scale = 1.0
        for a, b, ck, nk in zip(lo, hi, c, self._normal_floats):
            low += min((a - ck) * nk, (b - ck) * nk)
            scale += max(abs(a), abs(b)) + abs(ck)
        return low - margin > reach * FAR_SLACK + 1e-12 * scale

    def _near(self, x0, x1, v0, v1, h, c, margin):
        if self.motion.omega is not None:  # a spinning plane sweeps all of space
            return np.ones(len(x0), dtype=bool)
        out = np.empty(len(x0), dtype=bool)
        near_halfspace(x0, x1, v0, v1, h, c, self.normal, margin, out)
        return out

    def geometry(self):
        """The shape's own scene keys (see Collider.geometry)."""
        return {"point": self.point.tolist(), "normal": self.normal.tolist()}

    def tessellate(self, lo, hi):
        """A segment (2-D) or a square (3-D) through the point nearest the bounds' centre, spanning them.

        ``lo``, ``hi``: the drawing's bounds (m), see Collider.tessellate.
        """
        n = self.normal
        if self.dim == 2:
            tang = np.array([-n[1], n[0]])
            L = 2.0 * float(np.linalg.norm(hi - lo)) + 1.0
            c = self.point + tang * float((0.5 * (lo + hi) - self.point) @ tang)
            return np.array([c - L * tang, c + L * tang])
        u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        w = np.cross(n, u)
        c = 0.5 * (lo + hi)
        c = c - float((c - self.point) @ n) * n
        L = 0.5 * float(np.linalg.norm(hi - lo))
        verts = np.array([c - L * u - L * w, c + L * u - L * w, c + L * u + L * w, c - L * u + L * w])
        return verts, np.array([[0, 1, 2], [0, 2, 3]])



class Sphere(Collider):
    """A solid ball (a disc in 2-D).

    Args:
        center: its centre, m.
        radius: its radius (> 0), m.
        dim: 2 or 3 (default: the length of ``center``).
        **material: the Collider keywords: ``restitution``, ``friction``, ``friction_static``, ``thickness``
            (m), ``detection``, the motion (``velocity``, ``angular_velocity``, ``keyframes``) and ``name``.
    """

    type_name = "sphere"

    def __init__(self, center, radius, dim: int | None = None, **material):
        dim = dim or len(center)
        self.center = finite_vector(center, dim, "center")
        self.radius = number(radius, "radius", positive=True)
        self.size = self.radius
        super().__init__(dim, **material)

    def _sdf(self, X):
        d = X - self.center
        r = norm(d)
        g = d / np.where(r > 0, r, 1.0)[:, None]
        g[r == 0] = np.eye(self.dim)[-1]  # the centre: any direction is outward
        return r - self.radius, g

    def _hessian(self, X, phi, g):
        r = phi + self.radius
        eye = np.eye(self.dim)[None]
        return (eye - g[:, :, None] * g[:, None, :]) / np.maximum(r, 1e-300)[:, None, None]

    def bounding_radius(self):
        """The radius about ``center`` that holds the shape, m (see Collider.bounding_radius)."""
        return self.radius

    def first_hit(self, p, u, a, t0, r):
        """A fixed sphere: the same conservative advancement as Collider.first_hit, in one compiled loop.

        ``p``, ``u``, ``a``, ``t0``, ``r``: see Collider.first_hit.
        """
        if not self.motion.static:
            return super().first_hit(p, u, a, t0, r)
        out = np.full(len(p), np.inf)
        split = np.zeros(len(p), dtype=bool)
        sphere_advance(np.ascontiguousarray(p), np.ascontiguousarray(u), np.ascontiguousarray(a),
                        np.ascontiguousarray(r, dtype=float), self.center, self.radius + self.thickness,
                        self.tolerance, MAX_ADVANCE, out, split)
        return out, split

    def geometry(self):
        """The shape's own scene keys (see Collider.geometry)."""
        return {"center": self.center.tolist(), "radius": self.radius}

    def tessellate(self, lo, hi):
        """A 64-gon (2-D) or an icosphere of three subdivisions (3-D).

        ``lo``, ``hi``: the drawing's bounds (m), see Collider.tessellate.
        """
        if self.dim == 2:
            a = np.linspace(0, 2 * np.pi, 65)
            return self.center + self.radius * np.column_stack([np.cos(a), np.sin(a)])
        import trimesh
        m = trimesh.creation.icosphere(3, self.radius)
        return np.asarray(m.vertices) + self.center, np.asarray(m.faces)


class Box(Collider):
    """A solid oriented box: centre, half extents, rotation (axis-angle vector in 3-D, angle in 2-D).

    Args:
        center: its centre, m.
        half_extents: half its size along each of its axes, m.
        rotation: axis-angle vector (3-D, rad) or angle (2-D, rad) from the world axes; None: aligned.
        dim: 2 or 3 (default: the length of ``center``).
        **material: the Collider keywords: ``restitution``, ``friction``, ``friction_static``, ``thickness``
            (m), ``detection``, the motion (``velocity``, ``angular_velocity``, ``keyframes``) and ``name``.
    """

    type_name = "box"

    def __init__(self, center, half_extents, rotation=None, dim: int | None = None, **material):
        dim = dim or len(center)
        self.center = finite_vector(center, dim, "center")
        half = finite_vector(half_extents, dim, "half_extents")
        if np.any(half <= 0):
            raise SceneError(f"must be {dim} positive numbers, got {half_extents!r}", key="half_extents")
        self.half = half
        if rotation is None:
            rotation = 0.0 if dim == 2 else np.zeros(3)
        if dim == 2 and not isinstance(rotation, (int, float)):
            raise SceneError("must be an angle in radians in 2-D", key="rotation")
        if dim == 3:
            rotation = finite_vector(rotation, 3, "rotation")
        self.rotation = rotation
        self.R0 = rotation_matrix(dim, rotation)
        self.size = float(np.max(half))
        super().__init__(dim, **material)

    def _local(self, X):
        return (X - self.center) @ self.R0

    def _sdf(self, X):
        q = self._local(X)
        d = np.abs(q) - self.half
        pos = np.maximum(d, 0.0)
        outside = norm(pos)
        inside = np.minimum(np.max(d, axis=1), 0.0)
        sign = np.where(q >= 0.0, 1.0, -1.0)
        g = np.where(outside[:, None] > 0, sign * pos / np.where(outside > 0, outside, 1.0)[:, None], 0.0)
        face = np.argmax(d, axis=1)
        ins = outside == 0
        g[ins, face[ins]] = sign[ins, face[ins]]
        return outside + inside, g @ self.R0.T

    def _hessian(self, X, phi, g):
        q = self._local(X)
        d = np.abs(q) - self.half
        active = (d > 0).astype(float)
        gl = g @ self.R0
        H = np.zeros((len(X), self.dim, self.dim))
        out = phi > 0
        if np.any(out):
            P = active[out][:, :, None] * np.eye(self.dim)[None]
            H[out] = (P - gl[out][:, :, None] * gl[out][:, None, :]) / phi[out][:, None, None]
        return np.einsum("ia,kab,jb->kij", self.R0, H, self.R0)

    def bounding_radius(self):
        """The radius about ``center`` that holds the shape, m (see Collider.bounding_radius)."""
        return float(np.linalg.norm(self.half))

    def first_hit(self, p, u, a, t0, r):
        """Exact for a box of zero thickness moving at constant velocity (no spin): in the box's frame the
        path is quadratic in each coordinate, q(tau) = q0 + w tau + alpha tau^2 / 2; the time of impact is
        the earliest inward crossing of a face plane, q_k = +-h_k with q_k moving inward, at which the
        other coordinates lie on the face. Other boxes: conservative advancement.

        ``p``, ``u``, ``a``, ``t0``, ``r``: see Collider.first_hit.
        """
        if self.thickness != 0.0 or not self.motion.translating_uniformly or len(p) == 0:
            return super().first_hit(p, u, a, t0, r)
        V = np.zeros(self.dim) if self.motion.velocity is None else self.motion.velocity
        q0 = (p - self.center - np.outer(t0, V)) @ self.R0
        w = (u - V) @ self.R0
        al = a @ self.R0
        k = len(p)
        phi0, _ = self._sdf(p - np.outer(t0, V))
        start = phi0 <= self.tolerance
        best = np.full(k, np.inf)
        slack = 1e-12 * max(1.0, self.size)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # discarded roots may overflow
            for axis in range(self.dim):
                for side in (1.0, -1.0):
                    c0 = q0[:, axis] - side * self.half[axis]
                    A, B = 0.5 * al[:, axis], w[:, axis]
                    disc = B * B - 4.0 * A * c0
                    sq = np.sqrt(np.maximum(disc, 0.0))
                    qq = -0.5 * (B + np.copysign(sq, B))
                    roots = [np.where(A != 0, qq / A, np.where(B != 0, -c0 / B, np.inf)),
                             np.where(qq != 0, c0 / qq, np.inf)]
                    for tau in roots:
                        tau = np.where((disc >= 0) & np.isfinite(tau), tau, np.inf)
                        inward = side * (B + 2.0 * A * tau) < 0.0
                        ok = inward & (tau >= 0.0) & (tau <= r) & (tau < best)
                        if not np.any(ok):
                            continue
                        qt = q0 + w * tau[:, None] + al * (0.5 * tau * tau)[:, None]
                        on_face = np.ones(k, dtype=bool)
                        for other in range(self.dim):
                            if other != axis:
                                on_face &= np.abs(qt[:, other]) <= self.half[other] + slack
                        best = np.where(ok & on_face, tau, best)
        out = best
        split = np.zeros(k, dtype=bool)
        if np.any(start):  # starting on (or within round-off of) the surface: the generic search decides
            g, sp = super().first_hit(p[start], u[start], a[start], t0[start], r[start])
            out[start], split[start] = g, sp
        return out, split

    def geometry(self):
        """The shape's own scene keys (see Collider.geometry)."""
        rot = self.rotation if self.dim == 2 else np.asarray(self.rotation).tolist()
        return {"center": self.center.tolist(), "half_extents": self.half.tolist(), "rotation": rot}

    def tessellate(self, lo, hi):
        """The outline (2-D) or the twelve triangles of the faces (3-D).

        ``lo``, ``hi``: the drawing's bounds (m), see Collider.tessellate.
        """
        if self.dim == 2:
            corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * self.half
            return self.center + corners @ self.R0.T
        import trimesh
        m = trimesh.creation.box(2 * self.half)
        return np.asarray(m.vertices) @ self.R0.T + self.center, np.asarray(m.faces)


class Capsule(Collider):
    """All points within ``radius`` of the segment a-b (a stadium in 2-D).

    Args:
        a: one end of the segment, m.
        b: the other end, m.
        radius: the distance from the segment that is solid (> 0), m.
        dim: 2 or 3 (default: the length of ``a``).
        **material: the Collider keywords: ``restitution``, ``friction``, ``friction_static``, ``thickness``
            (m), ``detection``, the motion (``velocity``, ``angular_velocity``, ``keyframes``) and ``name``.
    """

    type_name = "capsule"

    def __init__(self, a, b, radius, dim: int | None = None, **material):
        dim = dim or len(a)
        self.a = finite_vector(a, dim, "a")
        self.b = finite_vector(b, dim, "b")
        self.radius = number(radius, "radius", positive=True)
        self.axis = self.b - self.a
        self.length2 = float(self.axis @ self.axis)
        self.center = 0.5 * (self.a + self.b)
        self.size = self.radius + 0.5 * math.sqrt(self.length2)
        super().__init__(dim, **material)

    def _closest(self, X):
        s = np.zeros(len(X)) if self.length2 == 0 else np.clip((X - self.a) @ self.axis / self.length2, 0.0, 1.0)
        return s, self.a + s[:, None] * self.axis

    def _sdf(self, X):
        s, c = self._closest(X)
        d = X - c
        r = norm(d)
        g = d / np.where(r > 0, r, 1.0)[:, None]
        if np.any(r == 0):
            perp = np.eye(self.dim)[np.argmin(np.abs(self.axis))]
            perp = perp - (perp @ self.axis) / max(self.length2, 1e-300) * self.axis
            g[r == 0] = perp / np.linalg.norm(perp)
        return r - self.radius, g

    def _hessian(self, X, phi, g):
        s, _ = self._closest(X)
        r = np.maximum(phi + self.radius, 1e-300)
        eye = np.eye(self.dim)[None]
        H = eye - g[:, :, None] * g[:, None, :]
        if self.length2 > 0:
            e = self.axis / math.sqrt(self.length2)
            side = (s > 0) & (s < 1)
            H[side] -= np.outer(e, e)[None]
        return H / r[:, None, None]

    def bounding_radius(self):
        """The radius about ``center`` that holds the shape, m (see Collider.bounding_radius)."""
        return self.size

    def geometry(self):
        """The shape's own scene keys (see Collider.geometry)."""
        return {"a": self.a.tolist(), "b": self.b.tolist(), "radius": self.radius}

    def tessellate(self, lo, hi):
        """The stadium (2-D: the convex hull of the end circles) or trimesh's capsule turned onto a-b (3-D).

        ``lo``, ``hi``: the drawing's bounds (m), see Collider.tessellate.
        """
        if self.dim == 2:
            from scipy.spatial import ConvexHull
            ang = np.linspace(0, 2 * np.pi, 64, endpoint=False)
            ring = self.radius * np.column_stack([np.cos(ang), np.sin(ang)])
            pts = np.concatenate([self.a + ring, self.b + ring])
            hull = pts[ConvexHull(pts).vertices]
            return np.concatenate([hull, hull[:1]])
        import trimesh
        from scipy.spatial.transform import Rotation
        length = math.sqrt(self.length2)
        m = trimesh.creation.capsule(height=length, radius=self.radius, count=[16, 16])
        v = np.asarray(m.vertices)  # along z, centred
        z = np.array([0.0, 0.0, 1.0])
        e = self.axis / length if length > 0 else z
        axis = np.cross(z, e)
        s = np.linalg.norm(axis)
        rot = Rotation.from_rotvec(axis / s * math.atan2(s, z @ e)) if s > 1e-12 else \
            Rotation.from_rotvec([0, 0, 0] if e @ z > 0 else [np.pi, 0, 0])
        return rot.apply(v) + self.center, np.asarray(m.faces)


