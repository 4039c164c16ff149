"""Piecewise-linear keyframed paths: moving spring targets ("the mouse"), time-varying wind."""
from __future__ import annotations

import numpy as np

from ._checks import finite_vector
from .errors import SceneError


#: how a path goes from one key to the next: "linear", or "step" (each key's value holds from just after its
#: time to the next key's: a pointer sampled at frames, as inertia live's mouse spring moves)
INTERPOLATIONS = ("linear", "step")


class Keyframes:
    """A path through (t_k, value_k), linear between keys (or stepping, ``interpolation = "step"``) and held
    constant outside them.

    ``value(t)`` is the interpolated position; ``rate(t)`` its time derivative (the velocity of a moving
    target), piecewise constant, zero outside the keyed range (and everywhere for a stepping path). A stepping
    path's value at t is that of the last key before t (the first key's at and before the first time): it
    jumps just after each key time, so a step that ends at a key time still sees the value before.

    Args:
        times: the key times, s, strictly increasing.
        values: one value per time (a vector each, or a number).
        interpolation: "linear" or "step" (``INTERPOLATIONS``).

    Example:
        ```python
        mouse = Keyframes([0.0, 1.0, 2.0], [[0, 0], [1, 0], [1, 1]])
        mouse.value(0.5), mouse.rate(0.5)      # [0.5, 0], [1, 0] per s
        ```
    """

    def __init__(self, times, values, interpolation: str = "linear"):
        if interpolation not in INTERPOLATIONS:
            raise SceneError(f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}",
                             key="interpolation")
        self.interpolation = interpolation
        times = np.asarray(times, dtype=float)
        values = np.asarray(values, dtype=float)
        if times.ndim != 1 or len(times) == 0:
            raise SceneError("keyframes need at least one [t, ...] entry")
        if values.ndim == 1:
            values = values[:, None]
        if len(values) != len(times):
            raise SceneError("keyframes: one value per time is needed")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values))):
            raise SceneError("keyframes must be finite numbers")
        if np.any(np.diff(times) <= 0):
            raise SceneError("keyframe times must be strictly increasing")
        self.times = times
        self.values = values

    @classmethod
    def from_rows(cls, rows, dim: int, interpolation: str = "linear") -> "Keyframes":
        """From scene rows ``[[t, x, y(, z)], ...]`` of ``dim`` + 1 numbers each, with ``interpolation``."""
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != dim + 1:
            raise SceneError(f"keyframes must be rows [t, {', '.join('xyz'[:dim])}]")
        return cls(rows[:, 0], rows[:, 1:], interpolation)

    @property
    def dim(self) -> int:
        """The number of components of a value."""
        return self.values.shape[1]

    def _segment(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2))

    def value(self, t: float) -> np.ndarray:
        """The interpolated value at time t (s)."""
        if self.interpolation == "step":
            return self.values[max(int(np.searchsorted(self.times, t, side="left")) - 1, 0)].copy()
        if len(self.times) == 1 or t <= self.times[0]:
            return self.values[0].copy()
        if t >= self.times[-1]:
            return self.values[-1].copy()
        k = self._segment(t)
        s = (t - self.times[k]) / (self.times[k + 1] - self.times[k])
        return (1.0 - s) * self.values[k] + s * self.values[k + 1]

    def rate(self, t: float) -> np.ndarray:
        """The value's time derivative at time t (s): piecewise constant, zero outside the keyed range (and
        everywhere on a stepping path)."""
        if len(self.times) == 1 or t < self.times[0] or t >= self.times[-1] or self.interpolation == "step":
            return np.zeros(self.dim)
        k = self._segment(t)
        return (self.values[k + 1] - self.values[k]) / (self.times[k + 1] - self.times[k])

    def to_rows(self) -> list:
        """The scene rows ``[[t, value...], ...]`` (what ``from_rows`` reads)."""
        return np.column_stack([self.times, self.values]).tolist()


def constant_or_keyframes(value, dim: int, key: str = "value"):
    """A constant vector or a Keyframes path: what wind and spring targets accept.

    Args:
        value: a vector of ``dim`` numbers, or a Keyframes (returned as it is).
        dim: 2 or 3.
        key: the key to name in the error for a bad vector.
    """
    if isinstance(value, Keyframes):
        return value
    return Keyframes([0.0], finite_vector(value, dim, key)[None, :])
