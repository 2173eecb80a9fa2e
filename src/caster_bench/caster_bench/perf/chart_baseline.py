"""`caster-bench chart --bench`: the chart's wall time against a plain loop, same run.

The chart is computed once with the sweep engine (cache off, so every point is computed),
then every point it computed is run again by the baseline: a plain loop in this process,
one ``simulate()`` of the full run length plus ``judge()`` per point (``find_cycle()`` per
cycle point of the persistence search), in the same order. Both see the same machine at
about the same time; the ratio is what to compare across machines. The verdicts of the two
must agree point for point (``verdicts_agree``).
"""

from __future__ import annotations

import os
import time

from caster_sim.physics import shimmy

from ..chart.chart import ChartResult, compute_chart
from ..chart.sweep import CycleTask, PointTask, _run, evaluate_cycle, warm_up
from .machine import machine


def baseline_point(task: PointTask | CycleTask):
    """Judge one point the plain way: the full run, then the criterion (or its cycle)."""
    if isinstance(task, CycleTask):
        return evaluate_cycle(task)['cycle']
    traj = _run(task, task.caster_params(), task.duration)
    v = shimmy.judge(traj.t, traj.a_lateral, task.hit_time, threshold=task.threshold)
    return None if v is None else bool(v.shimmy)


def _cpu() -> float:
    """CPU seconds of this process and of its finished children (the local workers)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def run_benchmark(grid, engine, **chart_kw) -> tuple[ChartResult, dict]:
    """Compute the chart with ``engine``, then its points with the baseline; both timed."""
    warm_up()   # load the JIT cache once, untimed (both sides need it)
    load_before = os.getloadavg()[0]
    c0 = _cpu()
    t0 = time.perf_counter()
    result = compute_chart(grid, engine, **chart_kw)
    wall = time.perf_counter() - t0
    engine.close()   # the workers end here, so their CPU time is counted
    cpu = _cpu() - c0

    runs = list(engine.tasks_run)
    phases: dict[str, dict] = {}
    verdicts = []
    c1 = _cpu()
    t1 = time.perf_counter()
    for phase, task in runs:
        ts = time.perf_counter()
        verdicts.append(baseline_point(task))
        ph = phases.setdefault(phase, {'points': 0, 'baseline_wall_s': 0.0})
        ph['points'] += 1
        ph['baseline_wall_s'] += time.perf_counter() - ts
    baseline = time.perf_counter() - t1
    baseline_cpu = _cpu() - c1
    mismatches = sum(1 for (_, task), verdict in zip(runs, verdicts)
                     if engine.results_by_key[task.key()].get(
                         'cycle' if isinstance(task, CycleTask) else 'shimmy') != verdict)
    duration = _duration(runs)
    for name, st in engine.stats.items():
        ph = phases.setdefault(name, {'points': 0, 'baseline_wall_s': 0.0})
        ph.update(integrated_s=st.integrated_s, simulated_s=ph['points'] * duration)
    n = len(runs)
    grid_pts = len(grid.designs) * len(grid.speeds)
    figures = {
        'designs': len(grid.designs), 'speeds': len(grid.speeds),
        'grid_points': grid_pts, 'points': n,
        'run_s': duration,
        'simulated_s': n * duration,
        'grid_simulated_s': grid_pts * duration,
        'integrated_s': sum(st.integrated_s for st in engine.stats.values()),
        'wall_s': wall,
        'baseline_wall_s': baseline,
        'speedup': baseline / wall if wall > 0 else None,
        'cpu_s': cpu if engine.executor.name != 'dask' else None,
        'baseline_cpu_s': baseline_cpu,
        'grid_wall_s': engine.wall.get('grid'),
        'grid_baseline_wall_s': phases.get('grid', {}).get('baseline_wall_s'),
        'batch_wall_s': dict(engine.wall),
        'executor': engine.executor.name, 'workers': engine.executor.workers,
        'phases': phases,
        'verdicts_agree': mismatches == 0, 'mismatched_points': mismatches,
        'machine': {**machine(), 'load_average_1min_before': round(load_before, 2)},
    }
    return result, figures


def _duration(runs) -> float:
    return runs[0][1].duration if runs else 0.0
