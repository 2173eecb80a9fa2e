"""Fixtures of the design-chart tests: small grids and their computed charts, shared."""

from __future__ import annotations

import numpy as np
import pytest

from tests.chart import _helpers  # noqa: F401  (puts the source tree on sys.path if needed)

from caster_bench.chart.chart import compute_chart
from caster_bench.chart.designs import build_grid
from caster_bench.chart.sweep import ProcessExecutor, SweepEngine

E_CASE1, E_CASE7 = 0.020, 0.050
# Coarse on purpose: the refinement, not the grid, has to find the occurrence speed.
SPEEDS = [float(v) for v in np.geomspace(0.3, 9.0, 16)]
RESOLUTION = 0.01


@pytest.fixture(scope='session')
def chart_1_7():
    """The chart of Table II cases 1 and 7 (local processes, no cache)."""
    grid = build_grid([E_CASE1, E_CASE7], SPEEDS)
    engine = SweepEngine(ProcessExecutor(2))
    try:
        return compute_chart(grid, engine, resolution=RESOLUTION)
    finally:
        engine.close()
