"""The one rule that picks a compiled kernel's serial or parallel build."""
from __future__ import annotations

#: a kernel runs in parallel once one call does this many loop iterations (springs, particles or particle
#: pairs): below it, starting the threads costs more than the loop
PARALLEL_MIN_WORK = 8192


def variant(work: int, serial, parallel):
    """The parallel build of a kernel for a call of at least PARALLEL_MIN_WORK iterations, else the serial
    one. Both sum in the same order, but a kernel compiled with fast-math reassociation (the spring pass) may
    round differently in its two builds: the choice depends on the size of the call only, never on the
    thread count, so a result does not depend on the thread count either."""
    return parallel if work >= PARALLEL_MIN_WORK else serial


def builds(fn, parallel_options=None, **options):
    """(serial, parallel): the two compiled builds of the loop function ``fn`` with Numba options ``options``
    (and ``parallel_options`` on top for the parallel one).

    The parallel build compiles a copy of ``fn`` under another qualified name: Numba's disk cache keys a
    function by its module, name and line but not by its options (numba#6845), so two builds of one function
    would share one cache entry and a process would load the other build's machine code."""
    import types

    from numba import njit

    twin = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__, fn.__closure__)
    twin.__qualname__ = f"{fn.__qualname__}__parallel"
    twin.__module__ = fn.__module__
    return njit(**options)(fn), njit(parallel=True, **{**options, **(parallel_options or {})})(twin)
