"""Fixtures of the design-chart tests: small grids and their computed charts, shared."""

from __future__ import annotations

import numpy as np
import pytest

from tests.chart import _helpers  # noqa: F401  (puts the source tree on sys.path if needed)

from caster_bench.chart.chart import compute_chart
from caster_bench.chart.designs import build_grid
from caster_bench.chart.sweep import ProcessExecutor, SweepEngine
from caster_sim.physics.params import TABLE_II

E_CASE1, E_CASE7 = 0.020, 0.050
# Coarse on purpose: the refinement, not the grid, has to find the occurrence speed.
SPEEDS = [float(v) for v in np.geomspace(0.3, 9.0, 16)]
RESOLUTION = 0.01


def _chart(eccentric_lengths):
    grid = build_grid(eccentric_lengths, SPEEDS)
    engine = SweepEngine(ProcessExecutor(2))
    try:
        return compute_chart(grid, engine, resolution=RESOLUTION)
    finally:
        engine.close()


@pytest.fixture(scope='session')
def chart_all():
    """Return the chart of the seven Table II cases (local processes, no cache)."""
    return _chart([TABLE_II[c][0] for c in sorted(TABLE_II)])


@pytest.fixture(scope='session')
def chart_1_7():
    """Return the chart of Table II cases 1 and 7 (local processes, no cache)."""
    return _chart([E_CASE1, E_CASE7])
