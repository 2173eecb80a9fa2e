"""Local processes, this process and a Dask cluster compute the same chart, bit for bit."""

from __future__ import annotations

import pytest

from tests.chart import _helpers  # noqa: F401

from caster_bench.chart.chart import compute_chart
from caster_bench.chart.designs import build_grid
from caster_bench.chart.sweep import DaskExecutor, ProcessExecutor, SerialExecutor, SweepEngine

GRID = dict(eccentric_lengths=[0.02, 0.0325], speeds=[0.4, 0.6, 0.75, 0.9, 1.2, 1.6, 2.2, 3.0])


def _chart(executor):
    engine = SweepEngine(executor)
    try:
        return compute_chart(build_grid(**GRID), engine, resolution=0.02)
    finally:
        engine.close()


@pytest.fixture(scope='module')
def reference():
    return _chart(ProcessExecutor(2))


def test_serial_equals_processes(reference):
    serial = _chart(SerialExecutor())
    assert serial.points == reference.points
    assert serial.designs == reference.designs


def test_dask_local_cluster_equals_processes(reference):
    distributed = pytest.importorskip('distributed')
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            dask = _chart(DaskExecutor(client))
            assert DaskExecutor(client).workers == 2
    assert dask.points == reference.points
    assert dask.designs == reference.designs
    assert sum(1 for rows in dask.points for r in rows if r['shimmy']) > 0


def test_dask_by_address(reference):
    distributed = pytest.importorskip('distributed')
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=True,
                                  dashboard_address=None) as cluster:
        ex = DaskExecutor(cluster.scheduler_address)
        dask = _chart(ex)
    assert dask.points == reference.points


def test_dask_sweep_bench_small_agrees_with_the_plain_loop():
    """A small version of `chart --bench-dask` (the long one is a benchmark, not a test).

    Its LocalCluster's verdicts equal the plain loop's point by point, and the simulated
    seconds it reports are the runs' own.
    """
    pytest.importorskip('distributed')
    from caster_bench.perf.dask_sweep import RUN_S, benchmark_dask
    f = benchmark_dask(240.0, workers=2)
    assert f['points'] == 20 and f['cores'] == 2
    assert f['simulated_s'] == pytest.approx(20 * RUN_S)
    assert f['verdicts_agree'] and f['mismatched_points'] == 0
    assert 0 < f['shimmy_points'] < f['points']
    assert f['throughput_per_core'] == pytest.approx(f['simulated_s'] / f['wall_s'] / 2)
