"""Helpers of the design-chart tests (``from tests.chart._helpers import ...``).

The evaluators below run inside the sweep's worker processes: they are module-level
functions (picklable by reference) bound with functools.partial. They count the points
they compute in a file (one ``O_APPEND`` write per chunk, so concurrent workers never
interleave), and one of them raises after a given number of chunks to simulate a sweep
interrupted half-way.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[2] / 'src'

try:   # the workspace is built and sourced: use it; else the source tree
    import caster_bench.chart  # noqa: F401
except ImportError:
    sys.path[:0] = [str(SRC / 'caster_sim'), str(SRC / 'caster_bench')]

from caster_bench.chart.sweep import evaluate_chunk  # noqa: E402


def _append(path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, text.encode())
    finally:
        os.close(fd)


def count_lines(path) -> int:
    p = Path(path)
    return len(p.read_text().splitlines()) if p.exists() else 0


def counting_chunk(chunk, counter):
    """evaluate_chunk, recording one line per point computed in ``counter``."""
    out = evaluate_chunk(chunk)
    _append(counter, 'p\n' * len(chunk))
    return out


class InjectedFailure(RuntimeError):
    pass


def failing_chunk(chunk, counter, chunks_file, fail_after: int):
    """Compute the first ``fail_after`` chunks started (over all workers), then raise."""
    _append(chunks_file, 'c\n')
    if count_lines(chunks_file) > fail_after:
        raise InjectedFailure(f'injected failure after {fail_after} chunks')
    return counting_chunk(chunk, counter)
