"""The run's per-step divergence test (inertia._finite.sum_is_finite): exactly math.isfinite(np.sum(v)), by its
compiled sum of |v| where that decides and by np.sum where it does not, in its serial and parallel builds."""
import math
import warnings

import numpy as np
import pytest

from inertia._finite import SAFE_ABS_SUM, SLICES, _abs_sum_parallel, _abs_sum_serial, sum_is_finite
from inertia._parallel import PARALLEL_MIN_WORK


def _np_finite(a):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return math.isfinite(float(np.sum(a)))


@pytest.mark.parametrize("build", [_abs_sum_serial, _abs_sum_parallel])
@pytest.mark.parametrize("rows", [0, 1, 63, 65, 1000])
def test_abs_sum_is_exact_on_integers(build, rows):
    """Integer entries sum exactly in any order: the sliced sum of |a| is np.sum(np.abs(a)) to the bit."""
    a = np.random.default_rng(rows).integers(-1000, 1000, size=(rows, 3)).astype(float)
    assert build(a.reshape(-1), np.empty(SLICES)) == np.sum(np.abs(a))


@pytest.mark.parametrize("rows", [10, PARALLEL_MIN_WORK + 7])
@pytest.mark.parametrize("dim", [2, 3])
def test_same_answer_as_numpy_sum(rows, dim):
    """NaN, infinities of one or both signs, sums that overflow (np.sum infinite) and sums of |v| beyond the
    safe bound whose np.sum is finite (the fallback decides): each answered as np.sum answers it."""
    rng = np.random.default_rng(dim)
    base = rng.normal(size=(rows, dim))
    cases = [base]
    for values in ([np.nan], [np.inf], [-np.inf], [np.inf, -np.inf], [1e308, 1e308], [1e308, -1e308],
                   [SAFE_ABS_SUM, -SAFE_ABS_SUM], [-1e308, -1e308, 1e308]):
        a = base.copy()
        for k, value in enumerate(values):
            a[(7 * k) % rows, k % dim] = value
        cases.append(a)
    for a in cases:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            assert sum_is_finite(a) is _np_finite(a)
    assert _np_finite(cases[6]) and not _np_finite(cases[5])  # the fallback's cases do occur


def test_other_layouts_and_empty():
    """A strided view, a float32 array and an empty one: the same answer as np.sum."""
    a = np.random.default_rng(1).normal(size=(40, 3))
    a[30, 2] = np.nan
    for b in (a[::2], a[1::2], a[:, :2], a.astype(np.float32), np.zeros((0, 3))):
        assert sum_is_finite(b) is _np_finite(b)
