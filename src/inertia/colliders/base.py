"""The generic signed-distance collider: distance, normal and curvature in world coordinates, surface velocity,
projection onto the surface, time of impact by conservative advancement, and the broad phase."""
from __future__ import annotations

import math

import numpy as np

from .._checks import number_in
from .._vec import dot, norm
from ..errors import SceneError
from ._kernels import near_ball
from .motion import Motion

DETECTIONS = ("continuous", "interference", "none")
#: far_from's relative margin above the rounding of near's arithmetic
FAR_SLACK = 1.0 + 1e-7
#: a hit is declared within this distance of the surface (times the collider's size, at least 1 m)
HIT_TOLERANCE = 1e-12
#: conservative-advancement iterations per path before the path is split where it got to
MAX_ADVANCE = 100


def finite_corners(lo: np.ndarray, hi: np.ndarray, reach: float):
    """The box [lo, hi]'s corners as lists of Python floats (a few numbers: they cost less than NumPy calls), or
    None where a corner or ``reach`` is NaN or infinite and the whole-step test cannot tell."""
    lo, hi = lo.tolist(), hi.tolist()
    return (lo, hi) if math.isfinite(sum(lo) + sum(hi) + reach) else None


def active_colliders(colliders) -> list:
    """The colliders the contact stage applies: those whose detection is not ``"none"`` (a ``"none"`` collider
    acts through repulsion forces only)."""
    return [c for c in colliders if c.detection != "none"]


class Collider:
    """A signed-distance object that particles collide with: the material and motion every shape shares.

    Subclasses implement the rest-frame ``_sdf(X) -> (phi, grad)`` and ``_hessian(X, phi, grad) -> (k, dim,
    dim)``, and set ``center`` (the pivot of rotation) and ``size``.

    Args:
        dim: 2 or 3.
        restitution: eps in [0, 1]: the normal velocity relative to the surface becomes -eps v_N at an impact.
        friction: Coulomb coefficient mu (>= 0) while sliding.
        friction_static: static coefficient (>= friction; default friction): a particle at rest stays while the
            tangential force is at most this times the normal force.
        thickness: particles are kept this far outside the surface, m.
        detection: ``"continuous"`` (the time of impact along the path), ``"interference"`` (the end of the
            step only) or ``"none"`` (for repulsion forces only).
        velocity: a constant translation velocity from t = 0, m/s (at most one of it and ``keyframes``).
        angular_velocity: rad/s about ``center`` (a vector in 3-D, a number in 2-D).
        keyframes: the translation over time, rows ``[t, dx, dy(, dz)]`` (s, m).
        name: a name for messages and outputs.
    """

    type_name = "collider"

    def __init__(self, dim: int, *, restitution=0.0, friction=0.0, friction_static=None, thickness=0.0,
                 detection="continuous", velocity=None, angular_velocity=None, keyframes=None, name=None):
        self.dim = dim
        self.name = name
        self.restitution = number_in(restitution, "restitution", 0.0, 1.0)
        self.friction = number_in(friction, "friction")
        self.thickness = number_in(thickness, "thickness")
        mus = self.friction if friction_static is None else friction_static
        self.friction_static = number_in(mus, "friction_static", self.friction, lo_name="friction")
        if detection not in DETECTIONS:
            raise SceneError(f"must be one of {', '.join(DETECTIONS)}, got {detection!r}", key="detection")
        self.detection = detection
        self.motion = Motion(dim, self.center, velocity, angular_velocity, keyframes)
        self.tolerance = HIT_TOLERANCE * max(1.0, self.size)
        #: a static collider's centre as floats for far_from_corners (the geometry is fixed at construction)
        self._center_floats = self.center.tolist() if self.motion.static else None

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
        """The velocity of the surface point under each of the world points x (k, dim), m/s, at time(s) t."""
        return self.motion.surface_velocity(x, self._times(t, len(x)))

    def project(self, x: np.ndarray, t, snap: bool = False) -> np.ndarray:
        """Points moved along the normal onto the offset surface phi = thickness: those inside it, or with
        ``snap`` (a particle held in contact) all of them.

        Args:
            x: World points (m), shape (k, dim).
            t: Time (s), one or one per point.
            snap: Move every point, not only those inside.

        Returns:
            The moved points (a copy), shape (k, dim).
        """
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
            # on the surface moving with it (resting against it, sliding along it), or leaving it with too little
            # of the path left to move tol (an impact within round-off of the step's end): no impact in this
            # step; what the rest of the step does there is left to contact and the interference test
            along = near & ~hit & ((vn <= 1e-9 * speed[q]) | (speed[q] * (r[q] - tau) <= tol))
            # near the surface and separating: step until it would be 2 tol away at its separation speed
            step = np.where(near, np.minimum(np.maximum(2.0 * tol / np.maximum(vn, 1e-300), r[q] * 2.0 ** -20),
                                             r[q] * 2.0 ** -10), psi / speed[q])
            # the path's end is looked at too: a particle may reach the surface exactly at the step's end
            done = hit | along | (tau >= r[q])
            tau_next = np.minimum(tau + step, r[q])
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
        motion. ``x0``, ``x1`` (m) and ``v0``, ``v1`` (m/s) are the step's ends, shape (k, dim); ``skin`` (m) is
        the contact skin added to the margin.
        """
        c, margin = self._broad_phase(h, t, skin)
        return self._near(x0, x1, v0, v1, h, c, margin)

    def far_from(self, lo, hi, reach: float, h: float, t: float, skin: float) -> bool:
        """True when [``near``][inertia.colliders.base.Collider.near] is False for every particle whose step starts in
        the box [lo, hi] and reaches at most ``reach`` (the largest reach of near's test): the stage then skips the
        per-particle test. Conservative, with a margin above rounding; False where it cannot tell. ``h``, ``t``
        and ``skin`` are as for ``near``; lengths in m.
        """
        corners = finite_corners(lo, hi, reach)
        return corners is not None and self.far_from_corners(*corners, reach, h, t, skin)

    def far_from_corners(self, lo: list, hi: list, reach: float, h: float, t: float, skin: float) -> bool:
        """[``far_from``][inertia.colliders.base.Collider.far_from] for a box whose corners ``lo``, ``hi`` are
        lists of finite floats and a finite ``reach``, as the stage converts and checks them once for all its
        colliders."""
        c, margin = self._broad_phase(h, t, skin)
        return self._far(lo, hi, reach, self._center_floats or c.tolist(), margin)

    def _broad_phase(self, h: float, t: float, skin: float):
        """The centre at t and the margin (skin, thickness and the surface's motion over h) of near."""
        margin = skin + self.thickness + self.motion.max_translation_speed * h
        if self.motion.static:
            return self.center, margin
        return self.center + self.motion.offset(np.array([t]))[0], margin

    def _far(self, lo: list, hi: list, reach: float, c: list, margin: float) -> bool:
        """far_from for _near's ball: the box's distance from c beyond the ball's radius plus the reach (the
        box's corners and c as lists of floats)."""
        R = self.bounding_radius() + margin
        if not math.isfinite(R):
            return False
        gap2 = 0.0
        for a, b, ck in zip(lo, hi, c):
            g = max(a - ck, ck - b, 0.0)
            gap2 += g * g
        return gap2 > (R + reach) ** 2 * FAR_SLACK

    def _near(self, x0, x1, v0, v1, h: float, c: np.ndarray, margin: float) -> np.ndarray:
        """The broad-phase mask for a shape within ``bounding_radius()`` of its centre c at the step's start."""
        out = np.empty(len(x0), dtype=bool)
        near_ball(x0, x1, v0, v1, h, c, self.bounding_radius() + margin, out)
        return out

    # ---- description ---------------------------------------------------------------------------------
    def material(self) -> dict:
        """The contact material: restitution, friction, friction_static, thickness and detection."""
        return {"restitution": self.restitution, "friction": self.friction,
                "friction_static": self.friction_static, "thickness": self.thickness,
                "detection": self.detection}

    def describe(self) -> dict:
        """Scene keys that rebuild this collider (``build_collider``), as recorded in trajectory.h5."""
        out = {"type": self.type_name, **self.geometry(), **self.material(), **self.motion.describe()}
        if self.name is not None:
            out["name"] = self.name
        return out

    def geometry(self) -> dict:  # pragma: no cover - abstract
        """The shape's own scene keys (a plane's point and normal, a sphere's center and radius, ...)."""
        raise NotImplementedError

    # ---- drawing -------------------------------------------------------------------------------------
    def tessellate(self, lo: np.ndarray, hi: np.ndarray):
        """The shape at rest (t = 0) for drawing: in 2-D a polyline (k, 2), in 3-D (vertices (V, 3), triangles
        (T, 3)); ``lo``/``hi`` bound the drawing, where unbounded shapes are cut. None: not drawn."""
        return None
