"""The wall time of a benchmarked call."""

from __future__ import annotations

import time


def best_of(fn, repeats: int):
    """Return the best wall time [s] of ``repeats`` calls of ``fn`` and the last call's result.

    The best is the least disturbed by the rest of the machine.
    """
    best, result = float('inf'), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result
