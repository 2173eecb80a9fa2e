"""`caster-bench chart --bench-dask SECONDS`: a large sweep on Dask, its throughput per core.

The sweep: full ten-second-criterion runs (12 s, the 20 N hit, judged as the chart judges
them) of the seven Table II cases at distinct speeds from 0.2 to 10 m/s, as many as make
the simulated seconds asked for. It runs through the chart's sweep engine (cache off) on a
``dask.distributed`` cluster: a LocalCluster of ``workers`` processes with one thread each
started here, or the cluster at ``scheduler``. Then the same points run in a plain loop in
this process (``simulate()`` + ``judge()`` each,
:func:`caster_bench.perf.chart_baseline.baseline_point`), so the ratio of the two is
measured on the same machine at about the same time, and their verdicts are compared
point by point. The solver is loaded into every worker before the clock starts (as the
local workers do when they start).

Throughput per core: simulated seconds integrated per second of wall time, divided by the
cluster's worker threads (the plain loop: one core).
"""

from __future__ import annotations

import logging
import math
import os
import time

import numpy as np

from caster_sim.physics.params import CasterParams, ParameterError

from .chart_baseline import baseline_point
from .machine import machine
from ..chart.sweep import DaskExecutor, PointTask, SweepEngine, warm_up

RUN_S = 12.0
CASES = range(1, 8)


def sweep_tasks(simulated_s: float) -> list[PointTask]:
    """Return distinct full 12 s runs after the standard hit, ``simulated_s`` s in all.

    The seven cases, each at its share of speeds from 0.2 to 10 m/s (rounded up to whole
    runs).
    """
    n = max(len(CASES), int(math.ceil(simulated_s / RUN_S)))
    per_case = int(math.ceil(n / len(CASES)))
    return [PointTask.make(CasterParams.from_case(c), float(v), duration=RUN_S)
            for c in CASES for v in np.linspace(0.2, 10.0, per_case)][:n]


def benchmark_dask(simulated_s: float, workers: int = 2, scheduler: str | None = None) -> dict:
    """Run the sweep on the cluster, then the same points in a plain loop (module doc)."""
    from distributed import Client, LocalCluster
    warm_up()
    tasks = sweep_tasks(simulated_s)
    cluster = None
    if scheduler is None:
        # silence_logs: the workers' heartbeat complaints while the cluster shuts down
        # (a task's error still comes back through its future)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.CRITICAL)
    try:
        client = Client(cluster if cluster is not None else scheduler, timeout='10s')
    except (OSError, TimeoutError, ValueError) as exc:
        raise ParameterError(f'--scheduler {scheduler!r}: cannot reach the Dask scheduler '
                             f'there ({exc})') from None
    try:
        client.run(warm_up)   # the JIT cache into every worker, untimed
        executor = DaskExecutor(client)
        engine = SweepEngine(executor)
        load = round(os.getloadavg()[0], 2)
        t0 = time.perf_counter()
        results = engine.run(tasks, phase='sweep')
        wall = time.perf_counter() - t0
        cores = executor.workers
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    t1 = time.perf_counter()
    plain = [baseline_point(t) for t in tasks]
    baseline = time.perf_counter() - t1
    integrated = sum(r['integrated_s'] for r in results)
    mismatches = sum(1 for r, v in zip(results, plain) if r.get('shimmy') != v)
    return {'points': len(tasks), 'run_s': RUN_S, 'simulated_s': integrated,
            'executor': 'dask LocalCluster' if scheduler is None else f'dask {scheduler}',
            'cores': cores, 'wall_s': wall,
            'throughput_per_core': integrated / wall / cores,
            'baseline_wall_s': baseline, 'baseline_throughput_per_core': integrated / baseline,
            'ratio': baseline / wall, 'efficiency': baseline / wall / cores,
            'shimmy_points': sum(1 for r in results if r.get('shimmy')),
            'verdicts_agree': mismatches == 0, 'mismatched_points': mismatches,
            'machine': {**machine(), 'load_average_1min_before': load}}


def print_dask_benchmark(f: dict) -> None:
    """Print the figures, one line each."""
    print(f"sweep of {f['points']} runs x {f['run_s']:g} s = {f['simulated_s']:,.0f} simulated "
          f"s ({f['shimmy_points']} shimmy)")
    print(f"  {f['executor']}, {f['cores']} worker threads: {f['wall_s']:.1f} s wall, "
          f"{f['throughput_per_core']:,.0f} simulated s per s per core")
    print(f"  plain loop, 1 core: {f['baseline_wall_s']:.1f} s wall, "
          f"{f['baseline_throughput_per_core']:,.0f} simulated s per s; ratio "
          f"{f['ratio']:.2f} ({100 * f['efficiency']:.0f} % of {f['cores']} cores); verdicts "
          f"agree: {f['verdicts_agree']} ({f['mismatched_points']} mismatched)")
    m = f['machine']
    print(f"  machine: {m['cpu']}, {m['cores']} cores, load {m['load_average_1min_before']}")
