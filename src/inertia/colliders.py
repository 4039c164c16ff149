"""Colliders: signed-distance objects with an outward normal and a surface velocity, moving over time.

Each collider is defined in world coordinates at t = 0 (its *rest frame*) by a signed distance phi (> 0
outside, gradient = outward unit normal) and moved by a rigid :class:`Motion`: a translation d(t) (constant
velocity or keyframed path) and a rotation R(t) = exp(t [omega]) about its centre c, so that a rest-frame
point X is at c + d(t) + R(t) (X - c) at time t.

Shapes: ``Plane`` (a line in 2-D), ``Sphere`` (a circle in 2-D), ``Box`` (oriented), ``Capsule`` and, in
3-D, ``Mesh`` (a closed triangle mesh from OBJ / PLY / STL through trimesh). Each gives phi and its gradient
in closed form, and the Hessian of phi (the derivative of the normal) that repulsion forces need for their
Jacobians. Time of impact along a particle's path is found by :meth:`Collider.first_hit`: an exact root for
planes and (zero-thickness, non-spinning) boxes moving at constant velocity, conservative advancement (never
steps past a surface) for the rest.

The material (``restitution``, ``friction``, ``friction_static``, ``thickness``) has one meaning for every
integrator; see :mod:`inertia.contact`.
"""
from __future__ import annotations

import math
from pathlib import Path

import numba
import numpy as np

from ._checks import finite_vector
from ._vec import dot, norm
from .errors import SceneError
from .keyframes import Keyframes

DETECTIONS = ("continuous", "interference", "none")
#: a hit is declared within this distance of the surface (times the collider's size, at least 1 m)
HIT_TOLERANCE = 1e-12
#: conservative-advancement iterations per path before the path is split where it got to
MAX_ADVANCE = 100


def _cross(w, r):
    """omega x r: omega a 3-vector (3-D) or a scalar (2-D)."""
    if r.shape[1] == 2:
        return float(w) * np.column_stack([-r[:, 1], r[:, 0]])
    return np.cross(w, r)


def _rotation(dim: int, rotvec) -> np.ndarray:
    """The rotation matrix of an angle (2-D) or an axis-angle vector (3-D)."""
    if dim == 2:
        c, s = math.cos(float(rotvec)), math.sin(float(rotvec))
        return np.array([[c, -s], [s, c]])
    from scipy.spatial.transform import Rotation
    return Rotation.from_rotvec(np.asarray(rotvec, dtype=float)).as_matrix()


def _rotations(dim: int, omega, t: np.ndarray) -> np.ndarray:
    """R(t_k) = exp(t_k [omega]) for each time, (k, dim, dim)."""
    if dim == 2:
        ang = float(omega) * t
        c, s = np.cos(ang), np.sin(ang)
        return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    from scipy.spatial.transform import Rotation
    return Rotation.from_rotvec(np.outer(t, omega)).as_matrix()


class Motion:
    """Rigid motion of a collider: translation d(t) and rotation R(t) = exp(t [omega]) about ``center``.

    ``velocity``: constant translation velocity from t = 0; ``keyframes``: rows [t, dx, dy(, dz)] of the
    translation (piecewise linear, held outside the keyed times); ``angular_velocity``: rad/s, a 3-vector in
    3-D, a number in 2-D. At most one of ``velocity`` and ``keyframes``."""

    def __init__(self, dim: int, center, velocity=None, angular_velocity=None, keyframes=None):
        self.dim = dim
        self.center = finite_vector(center, dim, "center")
        if velocity is not None and keyframes is not None:
            raise SceneError("give velocity or keyframes, not both", key="keyframes")
        self.velocity = None if velocity is None else finite_vector(velocity, dim, "velocity")
        self.path = None
        if keyframes is not None:
            self.path = keyframes if isinstance(keyframes, Keyframes) else Keyframes.from_rows(keyframes, dim)
            if self.path.dim != dim:
                raise SceneError(f"keyframes must be rows [t, {', '.join('xyz'[:dim])}]", key="keyframes")
        if angular_velocity is None:
            self.omega = None
        elif dim == 2:
            if not isinstance(angular_velocity, (int, float)) or not math.isfinite(angular_velocity):
                raise SceneError("must be a finite number (rad/s) in 2-D", key="angular_velocity")
            self.omega = float(angular_velocity) or None
        else:
            w = finite_vector(angular_velocity, 3, "angular_velocity")
            self.omega = w if np.any(w) else None
        if self.velocity is not None and not np.any(self.velocity):
            self.velocity = None
        self.static = self.velocity is None and self.path is None and self.omega is None
        self.translating_uniformly = self.path is None and self.omega is None
        speeds = [0.0]
        if self.velocity is not None:
            speeds.append(float(np.linalg.norm(self.velocity)))
        if self.path is not None and len(self.path.times) > 1:
            speeds.append(float(np.max(np.linalg.norm(np.diff(self.path.values, axis=0), axis=1)
                                       / np.diff(self.path.times))))
        self.max_translation_speed = max(speeds)
        self.omega_norm = 0.0 if self.omega is None else float(np.linalg.norm(np.atleast_1d(self.omega)))

    def offset(self, t: np.ndarray) -> np.ndarray:
        """d(t) for each time, (k, dim)."""
        t = np.asarray(t, dtype=float)
        if self.velocity is not None:
            return t[:, None] * self.velocity[None, :]
        if self.path is not None:
            return np.column_stack([np.interp(t, self.path.times, self.path.values[:, j])
                                    for j in range(self.dim)])
        return np.zeros((len(t), self.dim))

    def translation_rate(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.velocity is not None:
            return np.broadcast_to(self.velocity, (len(t), self.dim))
        if self.path is not None:
            return np.array([self.path.rate(float(s)) for s in t]).reshape(len(t), self.dim)
        return np.zeros((len(t), self.dim))

    def to_rest(self, x: np.ndarray, t: np.ndarray):
        """Rest-frame points X = c + R^T (x - c - d(t)), and the rotations (None when not rotating)."""
        if self.static:
            return x, None
        y = x - self.center - self.offset(t)
        if self.omega is None:
            return y + self.center, None
        R = _rotations(self.dim, self.omega, t)
        return np.einsum("kji,kj->ki", R, y) + self.center, R

    def to_world(self, X: np.ndarray, t: float) -> np.ndarray:
        """Rest-frame points X at time t: c + d(t) + R(t) (X - c)."""
        if self.static:
            return X
        d = self.offset(np.array([t]))[0]
        if self.omega is None:
            return X + d
        R = _rotations(self.dim, self.omega, np.array([t]))[0]
        return self.center + d + (X - self.center) @ R.T

    def describe(self) -> dict:
        """The scene keys of the motion (none for a fixed collider)."""
        out = {}
        if self.velocity is not None:
            out["velocity"] = self.velocity.tolist()
        if self.path is not None:
            out["keyframes"] = self.path.to_rows()
        if self.omega is not None:
            out["angular_velocity"] = float(self.omega) if self.dim == 2 else np.asarray(self.omega).tolist()
        return out

    def surface_velocity(self, x: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Velocity of the collider's material point at world position x: d'(t) + omega x (x - c - d(t))."""
        if self.static:
            return np.zeros_like(x)
        v = np.array(self.translation_rate(t), dtype=float)
        if self.omega is not None:
            v = v + _cross(self.omega, x - self.center - self.offset(t))
        return v

    def speed_bound(self, x: np.ndarray, reach: np.ndarray, r: np.ndarray, t0: np.ndarray) -> np.ndarray:
        """An upper bound of the surface speed near x (within ``reach`` of it) over [t0, t0 + r]: the
        translation speed plus |omega| times the largest lever arm about the (moving) centre."""
        if self.static:
            return np.zeros(len(x))
        bound = np.full(len(x), self.max_translation_speed)
        if self.omega is not None:
            lever = norm(x - self.center - self.offset(t0)) + reach + self.max_translation_speed * r
            bound = bound + self.omega_norm * lever
        return bound


class Collider:
    """A signed-distance object. Subclasses implement the rest-frame ``_sdf(X) -> (phi, grad)`` and
    ``_hessian(X, phi, grad) -> (k, dim, dim)``, and set ``center`` (the pivot of rotation) and ``size``."""

    type_name = "collider"

    def __init__(self, dim: int, *, restitution=0.0, friction=0.0, friction_static=None, thickness=0.0,
                 detection="continuous", velocity=None, angular_velocity=None, keyframes=None, name=None):
        self.dim = dim
        self.name = name
        for key, value, lo, hi in (("restitution", restitution, 0.0, 1.0), ("friction", friction, 0.0, math.inf),
                                   ("thickness", thickness, 0.0, math.inf)):
            if not isinstance(value, (int, float)) or not math.isfinite(value) or not lo <= value <= hi:
                rng = f"in [{lo:g}, {hi:g}]" if math.isfinite(hi) else f">= {lo:g}"
                raise SceneError(f"must be a number {rng}, got {value!r}", key=key)
        self.restitution, self.friction, self.thickness = float(restitution), float(friction), float(thickness)
        mus = self.friction if friction_static is None else friction_static
        if not isinstance(mus, (int, float)) or not math.isfinite(mus) or mus < self.friction:
            raise SceneError(f"must be a number >= friction ({self.friction:g}), got {mus!r}",
                             key="friction_static")
        self.friction_static = float(mus)
        if detection not in DETECTIONS:
            raise SceneError(f"must be one of {', '.join(DETECTIONS)}, got {detection!r}", key="detection")
        self.detection = detection
        self.motion = Motion(dim, self.center, velocity, angular_velocity, keyframes)
        self.tolerance = HIT_TOLERANCE * max(1.0, self.size)

    # ---- geometry in world coordinates -----------------------------------------------------------------
    def _times(self, t, k):
        return np.broadcast_to(np.asarray(t, dtype=float), (k,)).astype(float)

    def distance(self, x: np.ndarray, t) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (> 0 outside) and outward unit normal at world points x (k, dim), time(s) t."""
        t = self._times(t, len(x))
        X, R = self.motion.to_rest(x, t)
        phi, g = self._sdf(X)
        if R is not None:
            g = np.einsum("kij,kj->ki", R, g)
        return phi, g

    def hessian(self, x: np.ndarray, t) -> np.ndarray:
        """d(normal)/dx = Hessian of phi at world points, (k, dim, dim)."""
        t = self._times(t, len(x))
        X, R = self.motion.to_rest(x, t)
        phi, g = self._sdf(X)
        H = self._hessian(X, phi, g)
        if R is not None:
            H = np.einsum("kia,kab,kjb->kij", R, H, R)
        return H

    def surface_velocity(self, x: np.ndarray, t) -> np.ndarray:
        return self.motion.surface_velocity(x, self._times(t, len(x)))

    def project(self, x: np.ndarray, t, snap: bool = False) -> np.ndarray:
        """Points moved along the normal onto the offset surface phi = thickness: those inside it, or with
        ``snap`` (a particle held in contact) all of them."""
        out = x.copy()
        for _ in range(3):  # exact for planes in one pass; curved surfaces converge in two or three
            phi, n = self.distance(out, t)
            psi = phi - self.thickness
            inside = psi != 0.0 if snap else psi < 0.0
            if not np.any(inside):
                break
            out[inside] -= psi[inside, None] * n[inside]
        return out

    # ---- time of impact ----------------------------------------------------------------------------------
    def first_hit(self, p, u, a, t0, r):
        """First time tau in [0, r] at which the path p + u tau + a tau^2/2 (from time t0, per particle)
        reaches the offset surface phi = thickness while approaching it.

        Returns (tau, split): tau = inf where there is none; ``split`` marks paths where the search was cut
        short (grazing paths) at a point that is still outside: the caller continues from there.
        Conservative advancement: phi changes at most as fast as the relative speed, so a step of psi/speed
        never passes the surface, whatever the speed or thickness."""
        k = len(p)
        out = np.full(k, np.inf)
        split = np.zeros(k, dtype=bool)
        if k == 0:
            return out, split
        tol = self.tolerance
        reach = norm(u) * r + 0.5 * norm(a) * r * r
        speed = np.maximum(norm(u), norm(u + a * r[:, None])) + self.motion.speed_bound(p, reach, r, t0)
        speed = np.maximum(speed, 1e-300)
        alive = np.arange(k)
        tau = np.zeros(k)
        for _ in range(MAX_ADVANCE):
            q = alive
            X = p[q] + u[q] * tau[:, None] + 0.5 * a[q] * (tau * tau)[:, None]
            tt = t0[q] + tau
            phi, n = self.distance(X, tt)
            psi = phi - self.thickness
            vn = dot(u[q] + a[q] * tau[:, None] - self.surface_velocity(X, tt), n)
            near = psi <= tol
            hit = near & (vn < 0.0)
            out[q[hit]] = tau[hit]
            # on the surface moving with it (resting against it, sliding along it): no impact in this step;
            # what the rest of the step does there is left to contact and the interference test
            along = near & ~hit & (vn <= 1e-9 * speed[q])
            # near the surface and separating: step until it would be 2 tol away at its separation speed
            step = np.where(near, np.minimum(np.maximum(2.0 * tol / np.maximum(vn, 1e-300), r[q] * 2.0 ** -20),
                                             r[q] * 2.0 ** -10), psi / speed[q])
            tau_next = tau + step
            done = hit | along | (tau_next >= r[q])
            alive, tau = q[~done], tau_next[~done]
            if alive.size == 0:
                break
        if alive.size:
            out[alive] = tau
            split[alive] = True
        return out, split

    # ---- broad phase -----------------------------------------------------------------------------------
    def bounding_radius(self) -> float:
        """Radius of a ball about ``center`` that holds the shape (inf: unbounded)."""
        return math.inf

    def near(self, x0, x1, v0, v1, h: float, t: float, skin: float) -> np.ndarray:
        """A boolean mask of the particles that may touch the collider during the step [t, t + h]: every
        other particle stays farther than its path's reach (|x1 - x0| + |v1 - v0| h bounds how far the path
        of constant acceleration gets from x0; the test uses a cheaper bound of that) plus the surface's
        motion."""
        margin = skin + self.thickness + self.motion.max_translation_speed * h
        if self.motion.omega is not None and not math.isfinite(self.bounding_radius()):
            return np.ones(len(x0), dtype=bool)
        c = self.center + self.motion.offset(np.array([t]))[0]
        out = np.empty(len(x0), dtype=bool)
        R = self.bounding_radius()
        if math.isfinite(R):
            _near_ball(x0, x1, v0, v1, h, c, R + margin, out)
        else:
            _near_halfspace(x0, x1, v0, v1, h, c, self.normal, margin, out)
        return out

    # ---- description ---------------------------------------------------------------------------------
    def material(self) -> dict:
        return {"restitution": self.restitution, "friction": self.friction,
                "friction_static": self.friction_static, "thickness": self.thickness,
                "detection": self.detection}

    def describe(self) -> dict:
        """Scene keys that rebuild this collider (:func:`build_collider`), as recorded in trajectory.h5."""
        out = {"type": self.type_name, **self.geometry(), **self.material(), **self.motion.describe()}
        if self.name is not None:
            out["name"] = self.name
        return out

    def geometry(self) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError


@numba.njit(cache=True, inline="always")
def _reach(x0, x1, v0, v1, h, i):
    """sqrt(2 (|x1 - x0|^2 + h^2 |v1 - v0|^2)) >= |x1 - x0| + h |v1 - v0|: how far the path can get."""
    s = 0.0
    for j in range(x0.shape[1]):
        dx = x1[i, j] - x0[i, j]
        dv = v1[i, j] - v0[i, j]
        s += dx * dx + h * h * dv * dv
    return math.sqrt(2.0 * s)


@numba.njit(cache=True)
def _near_ball(x0, x1, v0, v1, h, c, R, out):
    for i in range(x0.shape[0]):
        d2 = 0.0
        for j in range(x0.shape[1]):
            e = x0[i, j] - c[j]
            d2 += e * e
        lim = R + _reach(x0, x1, v0, v1, h, i)
        out[i] = d2 <= lim * lim


@numba.njit(cache=True)
def _near_halfspace(x0, x1, v0, v1, h, p, n, margin, out):
    for i in range(x0.shape[0]):
        d = 0.0
        for j in range(x0.shape[1]):
            d += (x0[i, j] - p[j]) * n[j]
        out[i] = d - margin <= _reach(x0, x1, v0, v1, h, i)


class Plane(Collider):
    """The half-space n . (x - point) <= 0 is solid: the ground (a line in 2-D)."""

    type_name = "plane"

    def __init__(self, point, normal, dim: int | None = None, **material):
        dim = dim or len(point)
        self.point = finite_vector(point, dim, "point")
        normal = finite_vector(normal, dim, "normal")
        length = float(np.linalg.norm(normal))
        if length == 0.0:
            raise SceneError("must not be the zero vector", key="normal")
        self.normal = normal / length
        self.center, self.size = self.point, 1.0
        super().__init__(dim, **material)

    def _sdf(self, X):
        return (X - self.point) @ self.normal, np.broadcast_to(self.normal, X.shape).copy()

    def _hessian(self, X, phi, g):
        return np.zeros((len(X), self.dim, self.dim))

    def first_hit(self, p, u, a, t0, r):
        """Exact: for a plane moving at constant velocity V, psi(tau) = psi0 + w tau + alpha tau^2 / 2 with
        w = n . (u - V), alpha = n . a; the first root where psi decreases."""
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

    def geometry(self):
        return {"point": self.point.tolist(), "normal": self.normal.tolist()}


@numba.njit(cache=True)
def _sphere_advance(p, u, a, r, c, R, tol, max_iter, out, split):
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
            if near and vn <= 1e-9 * speed:
                done = True
                break
            if near:
                step = min(max(2.0 * tol / max(vn, 1e-300), r[i] * 2.0 ** -20), r[i] * 2.0 ** -10)
            else:
                step = psi / speed
            tau += step
            if tau >= r[i]:
                done = True
                break
        if not done:
            out[i] = tau
            split[i] = True


class Sphere(Collider):
    """A solid ball (a disc in 2-D)."""

    type_name = "sphere"

    def __init__(self, center, radius, dim: int | None = None, **material):
        dim = dim or len(center)
        self.center = finite_vector(center, dim, "center")
        if not isinstance(radius, (int, float)) or not math.isfinite(radius) or radius <= 0:
            raise SceneError(f"must be a positive number, got {radius!r}", key="radius")
        self.radius = float(radius)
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
        return self.radius

    def first_hit(self, p, u, a, t0, r):
        """A fixed sphere: the same conservative advancement as Collider.first_hit, in one compiled loop."""
        if not self.motion.static:
            return super().first_hit(p, u, a, t0, r)
        out = np.full(len(p), np.inf)
        split = np.zeros(len(p), dtype=bool)
        _sphere_advance(np.ascontiguousarray(p), np.ascontiguousarray(u), np.ascontiguousarray(a),
                        np.ascontiguousarray(r, dtype=float), self.center, self.radius + self.thickness,
                        self.tolerance, MAX_ADVANCE, out, split)
        return out, split

    def geometry(self):
        return {"center": self.center.tolist(), "radius": self.radius}


class Box(Collider):
    """A solid oriented box: centre, half extents, rotation (axis-angle vector in 3-D, angle in 2-D)."""

    type_name = "box"

    def __init__(self, center, half_extents, rotation=None, dim: int | None = None, **material):
        dim = dim or len(center)
        self.center = finite_vector(center, dim, "center")
        half = np.asarray(half_extents, dtype=float)
        if half.shape != (dim,) or not np.all(np.isfinite(half)) or np.any(half <= 0):
            raise SceneError(f"must be {dim} positive numbers, got {half_extents!r}", key="half_extents")
        self.half = half
        if rotation is None:
            rotation = 0.0 if dim == 2 else np.zeros(3)
        if dim == 2 and not isinstance(rotation, (int, float)):
            raise SceneError("must be an angle in radians in 2-D", key="rotation")
        if dim == 3:
            rotation = finite_vector(rotation, 3, "rotation")
        self.rotation = rotation
        self.R0 = _rotation(dim, rotation)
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
        return float(np.linalg.norm(self.half))

    def first_hit(self, p, u, a, t0, r):
        """Exact for a box of zero thickness moving at constant velocity (no spin): in the box's frame the
        path is quadratic in each coordinate, q(tau) = q0 + w tau + alpha tau^2 / 2; the time of impact is
        the earliest inward crossing of a face plane, q_k = +-h_k with q_k moving inward, at which the
        other coordinates lie on the face. Other boxes: conservative advancement."""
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
        with np.errstate(divide="ignore", invalid="ignore"):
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
        rot = self.rotation if self.dim == 2 else np.asarray(self.rotation).tolist()
        return {"center": self.center.tolist(), "half_extents": self.half.tolist(), "rotation": rot}


class Capsule(Collider):
    """All points within ``radius`` of the segment a-b (a stadium in 2-D)."""

    type_name = "capsule"

    def __init__(self, a, b, radius, dim: int | None = None, **material):
        dim = dim or len(a)
        self.a = finite_vector(a, dim, "a")
        self.b = finite_vector(b, dim, "b")
        if not isinstance(radius, (int, float)) or not math.isfinite(radius) or radius <= 0:
            raise SceneError(f"must be a positive number, got {radius!r}", key="radius")
        self.radius = float(radius)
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
        return self.size

    def geometry(self):
        return {"a": self.a.tolist(), "b": self.b.tolist(), "radius": self.radius}


# ---- triangle meshes -----------------------------------------------------------------------------------
@numba.njit(cache=True)
def _closest_on_triangle(p, a, b, c):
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
def _mesh_sdf(X, tris, normals, phi, grad):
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
            q = _closest_on_triangle(p, a, b, c)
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


class Mesh(Collider):
    """A closed triangle mesh (OBJ, PLY, STL, ... read by trimesh), scaled, rotated and placed:
    rest-frame vertices = position + R(rotation) (scale * file vertices). Open meshes are refused: inside and
    outside are not defined for them."""

    type_name = "mesh"

    def __init__(self, path=None, scale=1.0, position=None, rotation=None, *, vertices=None, faces=None,
                 dim: int = 3, **material):
        if dim != 3:
            raise SceneError("mesh colliders are 3-D; use line, circle or box colliders in 2-D", key="type")
        import trimesh
        if vertices is None:
            file = Path(path)
            if not file.is_file():
                raise SceneError(f"mesh file not found: {file}", key="path")
            try:
                mesh = trimesh.load(file, force="mesh", process=True)
            except Exception as exc:  # trimesh raises many types for unreadable files
                raise SceneError(f"cannot read mesh {file}: {exc}", key="path") from None
            self.path = str(file)
        else:
            mesh = trimesh.Trimesh(np.asarray(vertices, float), np.asarray(faces, int), process=True)
            self.path = None
        if len(mesh.faces) == 0:
            raise SceneError("the mesh has no triangles", key="path")
        if not mesh.is_watertight:
            raise SceneError("the mesh is open (not watertight): inside and outside are undefined; close it "
                             "or use a box or plane", key="path")
        if mesh.volume < 0:
            mesh.invert()
        scale = np.broadcast_to(np.asarray(scale, dtype=float), (3,))
        if not np.all(np.isfinite(scale)) or np.any(scale <= 0):
            raise SceneError(f"must be a positive number or three, got {scale.tolist()}", key="scale")
        self.scale = scale
        self.position = np.zeros(3) if position is None else finite_vector(position, 3, "position")
        self.rotation = np.zeros(3) if rotation is None else finite_vector(rotation, 3, "rotation")
        R = _rotation(3, self.rotation)
        verts = (np.asarray(mesh.vertices) * scale) @ R.T + self.position
        self.vertices, self.faces = verts, np.asarray(mesh.faces, dtype=np.int64)
        self.tris = np.ascontiguousarray(verts[self.faces])
        n = np.cross(self.tris[:, 1] - self.tris[:, 0], self.tris[:, 2] - self.tris[:, 0])
        self.face_normals = n / np.linalg.norm(n, axis=1)[:, None]
        lo, hi = verts.min(0), verts.max(0)
        self.center = 0.5 * (lo + hi)
        self.size = 0.5 * float(np.linalg.norm(hi - lo))
        super().__init__(3, **material)

    def _sdf(self, X):
        X = np.ascontiguousarray(X, dtype=float)
        phi = np.empty(len(X))
        g = np.empty_like(X)
        _mesh_sdf(X, self.tris, self.face_normals, phi, g)
        return phi, g

    def _hessian(self, X, phi, g, eps=1e-6):
        """Central differences of the normal (meshes have no closed-form curvature)."""
        H = np.empty((len(X), 3, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = eps * max(1.0, self.size)
            H[:, :, j] = (self._sdf(X + e)[1] - self._sdf(X - e)[1]) / (2 * e[j])
        return 0.5 * (H + H.transpose(0, 2, 1))

    def bounding_radius(self):
        return self.size

    def geometry(self):
        return {"path": self.path, "scale": self.scale.tolist(), "position": self.position.tolist(),
                "rotation": self.rotation.tolist()}


COLLIDER_TYPES = {cls.type_name: cls for cls in (Plane, Sphere, Box, Capsule, Mesh)}
#: the 2-D names of the same shapes
COLLIDER_ALIASES = {"ground": "plane", "line": "plane", "circle": "sphere"}


def build_collider(spec: dict, dim: int, base_dir: Path | None = None) -> Collider:
    """A collider from a scene table: ``type`` (plane/ground/line, sphere/circle, box, capsule, mesh), the
    shape's keys, the material (restitution, friction, friction_static, thickness), ``detection`` and the
    motion (velocity, angular_velocity, keyframes)."""
    spec = dict(spec)
    kind = spec.pop("type")
    kind = COLLIDER_ALIASES.get(kind, kind)
    if kind == "plane" and "point" not in spec:
        spec["point"] = [0.0] * dim
    if kind == "plane" and "normal" not in spec:
        spec["normal"] = [0.0, 1.0] + [0.0] * (dim - 2)
    if kind == "mesh":
        if dim != 3:
            raise SceneError("mesh colliders are 3-D; use line, circle or box colliders in 2-D", key="type")
        path = Path(spec.get("path", ""))
        if base_dir is not None and not path.is_absolute():
            path = base_dir / path
        spec["path"] = str(path)
    cls = COLLIDER_TYPES.get(kind)
    if cls is None:
        raise SceneError(f"unknown collider type {kind!r}; known: "
                         f"{', '.join(list(COLLIDER_TYPES) + list(COLLIDER_ALIASES))}", key="type")
    return cls(dim=dim, **spec)
