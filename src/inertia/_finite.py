"""The run's per-step divergence test, ``math.isfinite(float(np.sum(a)))``, answered by a compiled pass."""
from __future__ import annotations

import math

import numpy as np
from numba import prange

from ._parallel import builds, variant

#: slices of the entries summed one each (in parallel, a thread reads the rows the update just wrote)
SLICES = 64
#: below this sum of |a|, no partial sum of np.sum can overflow, in any order and with its rounding
SAFE_ABS_SUM = float(np.finfo(np.float64).max) / 4.0


def _abs_sum(a, parts):
    """The sum of |a| over a 1-D array, by slices into ``parts``; NaN or inf where a holds one."""
    n = a.shape[0]
    k = parts.shape[0]
    for c in prange(k):
        s = 0.0
        for i in range(c * n // k, (c + 1) * n // k):
            s += abs(a[i])
        parts[c] = s
    total = 0.0
    for c in range(k):
        total += parts[c]
    return total


# reassociation only (no NaN or infinity assumptions): the sum is compared with a bound, never kept
_abs_sum_serial, _abs_sum_parallel = builds(_abs_sum, cache=True, fastmath={"reassoc"})


def sum_is_finite(a: np.ndarray, abs_sum: float | None = None) -> bool:
    """Exactly ``math.isfinite(float(np.sum(a)))`` for a float64 array ``a`` of rows: a NaN or infinity
    makes the sum of |a| non-finite, and a sum of |a| up to SAFE_ABS_SUM bounds every partial sum of np.sum;
    np.sum itself decides only above it (a NaN, an infinity, or near overflow).

    Args:
        a: the array, (N, dim).
        abs_sum: the sum of |a|'s entries where the caller has it (in any order: an update that wrote a), or
            None to compute it here.
    """
    if abs_sum is None:
        if a.dtype != np.float64 or not a.flags.c_contiguous:
            return math.isfinite(float(np.sum(a)))
        abs_sum = variant(a.shape[0], _abs_sum_serial, _abs_sum_parallel)(a.reshape(-1), np.empty(SLICES))
    return abs_sum <= SAFE_ABS_SUM or math.isfinite(float(np.sum(a)))
