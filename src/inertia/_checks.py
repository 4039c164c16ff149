"""Input checks shared by every constructor: each raises a SceneError naming the offending key."""
from __future__ import annotations

import math

import numpy as np

from .errors import SceneError


def per_item(value, count: int, key: str, *, positive: bool = False, what: str = "item") -> np.ndarray:
    """A number broadcast to ``count`` items, or exactly one per item; finite and >= 0 (> 0 if positive)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(count, float(arr))
    if arr.shape != (count,):
        raise SceneError(f"must be a number or one per {what} ({count}), got {arr.shape[0] if arr.ndim else 0}",
                         key=key)
    if not np.all(np.isfinite(arr)):
        raise SceneError("must be finite numbers (found NaN or infinity)", key=key)
    bad = arr <= 0 if positive else arr < 0
    if np.any(bad):
        raise SceneError(f"must be {'positive' if positive else 'non-negative'}, got {arr[bad][0]!r}", key=key)
    return arr


def finite_vector(value, dim: int, key: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (dim,) or not np.all(np.isfinite(arr)):
        raise SceneError(f"must be a finite {dim}-vector", key=key)
    return arr


def number(value, key: str, *, positive: bool = False) -> float:
    """One finite number >= 0 (> 0 if positive), as a float."""
    arr = np.asarray(value)
    if arr.ndim != 0 or arr.dtype.kind not in "biuf" or not np.isfinite(arr):
        raise SceneError(f"must be a finite number, got {value!r}", key=key)
    if arr <= 0 if positive else arr < 0:
        raise SceneError(f"must be {'positive' if positive else 'non-negative'}, got {value!r}", key=key)
    return float(arr)


def number_in(value, key: str, lo: float = 0.0, hi: float = math.inf, *, lo_name: str = "") -> float:
    """A finite int or float in [lo, hi], as a float; ``lo_name`` names the lower bound in the error."""
    if not isinstance(value, (int, float)) or not math.isfinite(value) or not lo <= value <= hi:
        low = f"{lo_name} ({lo:g})" if lo_name else f"{lo:g}"
        if math.isfinite(hi):
            rng = f" in [{low}, {hi:g}]"
        else:
            rng = f" >= {low}" if math.isfinite(lo) else ""
        raise SceneError(f"must be a finite number{rng}, got {value!r}", key=key)
    return float(value)
