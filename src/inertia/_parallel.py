"""The one rule that picks a compiled kernel's serial or parallel build."""
from __future__ import annotations

#: a kernel runs in parallel once one call does this many loop iterations (springs, particles or particle
#: pairs): below it, starting the threads costs more than the loop
PARALLEL_MIN_WORK = 8192


def variant(work: int, serial, parallel):
    """The parallel build of a kernel for a call of at least PARALLEL_MIN_WORK iterations, else the serial
    one (both sum in the same order, so the choice never changes a result)."""
    return parallel if work >= PARALLEL_MIN_WORK else serial
