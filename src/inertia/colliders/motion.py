"""Rigid motion of a collider: a translation d(t) (constant velocity or keyframed path) and a rotation
R(t) = exp(t [omega]) about its centre c, so that a rest-frame point X is at c + d(t) + R(t) (X - c) at time t."""
from __future__ import annotations

import math

import numpy as np

from .._checks import finite_vector, number_in
from .._vec import norm
from ..errors import SceneError
from ..keyframes import Keyframes


def _cross(w, r):
    """omega x r: omega a 3-vector (3-D) or a scalar (2-D)."""
    if r.shape[1] == 2:
        return float(w) * np.column_stack([-r[:, 1], r[:, 0]])
    return np.cross(w, r)


def rotation_matrix(dim: int, rotvec) -> np.ndarray:
    """The rotation matrix of an angle (2-D) or an axis-angle vector (3-D).

    Args:
        dim: 2 or 3.
        rotvec: The angle (rad) in 2-D, the axis-angle vector (rad) in 3-D.

    Returns:
        The (dim, dim) matrix.
    """
    if dim == 2:
        c, s = math.cos(float(rotvec)), math.sin(float(rotvec))
        return np.array([[c, -s], [s, c]])
    from scipy.spatial.transform import Rotation
    return Rotation.from_rotvec(np.asarray(rotvec, dtype=float)).as_matrix()


def rotations(dim: int, omega, t: np.ndarray) -> np.ndarray:
    """R(t_k) = exp(t_k [omega]) for each time, (k, dim, dim)."""
    if dim == 2:
        ang = float(omega) * t
        c, s = np.cos(ang), np.sin(ang)
        return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    from scipy.spatial.transform import Rotation
    return Rotation.from_rotvec(np.outer(t, omega)).as_matrix()


class Motion:
    """Rigid motion of a collider: translation d(t) and rotation R(t) = exp(t [omega]) about ``center``.

    ``velocity``: constant translation velocity (m/s) from t = 0; ``keyframes``: rows [t, dx, dy(, dz)] (s, m)
    of the translation (piecewise linear, held outside the keyed times); ``angular_velocity``: rad/s, a
    3-vector in 3-D, a number in 2-D. At most one of ``velocity`` and ``keyframes``. ``dim``: 2 or 3;
    ``center``: the rotation's centre (m).
    """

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
            if self.path.interpolation != "linear":  # the motion's path and velocity are linear between keys
                raise SceneError(f"a collider moves linearly between its keyframes, not "
                                 f"{self.path.interpolation!r}", key="keyframes")
        if angular_velocity is None:
            self.omega = None
        elif dim == 2:
            self.omega = number_in(angular_velocity, "angular_velocity", -math.inf) or None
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
        """The translation's velocity d'(t) (m/s) at each time of ``t`` (s), shape (k, dim)."""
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
        R = rotations(self.dim, self.omega, t)
        return np.einsum("kji,kj->ki", R, y) + self.center, R

    def to_world(self, X: np.ndarray, t: float) -> np.ndarray:
        """Rest-frame points X at time t: c + d(t) + R(t) (X - c)."""
        if self.static:
            return X
        d = self.offset(np.array([t]))[0]
        if self.omega is None:
            return X + d
        R = rotations(self.dim, self.omega, np.array([t]))[0]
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
