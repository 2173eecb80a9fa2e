"""``design --safe-speed --uncertain ... --benchmark``: the answer against plain Monte Carlo.

Side by side in one run, on the same samples (same seed), cache off:

- **linear**: the answer (exact for one uncertain variable, else the vectorised Monte Carlo
  by continuation) against the loop a user would write: for each sample
  :func:`caster_sim.physics.stability.critical_speed` (eigenvalues on a 240-speed scan,
  then brentq), then the order statistic. The loop runs on the first PLAIN_LINEAR samples
  and its time is scaled to the answer's samples; on those samples both give the same
  order statistics.
- **simulated**: the answer (each sample's search only as far as the order statistics need:
  :func:`caster_bench.chart.uncertain_search.select`) against every sample's complete
  searches (:func:`caster_bench.chart.inverse.speed_limits`), on the same workers: the
  paper's criterion alone (the ten-second criterion), then with persistence. Both give the
  same order statistics, exactly.

Wall time and CPU time (this process and the local workers, :mod:`caster_bench.perf.cpu`)
are printed for each, with their ratios: on a shared machine the CPU time is the figure.
"""

from __future__ import annotations

import time

import numpy as np

from caster_sim.physics.stability import critical_speed

from ..chart.order_stats import from_order_statistics, order_statistics, ranks
from ..chart.sweep import SweepEngine, warm_up
from ..chart.uncertain_design import simulated_safe_speeds
from ..chart.uncertain_linear import (exact_safe_speed, monte_carlo_safe_speed,
                                      sample_critical_speeds)
from ..chart.uncertain_search import HIT, PERSISTENT_C, complete_safe_speeds
from .cpu import CpuClock
from .machine import machine

PLAIN_LINEAR = 2000     # samples the plain linear loop runs (its time is scaled)


def _timed(fn, executor=None, repeats: int = 1):
    """Return (wall [s], cpu [s] or None, result) of the best of ``repeats`` calls."""
    best = None
    for _ in range(repeats):
        clock = CpuClock(executor)
        result = fn()
        t = clock.read()
        if best is None or t['wall_s'] < best[0]:
            best = (t['wall_s'], t['cpu_s'], result)
    return best


def _ratio(a, b):
    return None if a is None or b is None or b <= 0 else a / b


def _linear(unc, budget) -> dict:
    P = unc.confidence
    exact = unc.single is not None
    n = budget.n_linear
    samples = unc.sample(max(n, PLAIN_LINEAR), budget.seed)
    if exact:
        wall, cpu, ans = _timed(lambda: exact_safe_speed(unc, P), repeats=3)
        n_answer = None
    else:
        wall, cpu, (ans, _) = _timed(lambda: monte_carlo_safe_speed(unc, samples.head(n), P),
                                     repeats=3)
        n_answer = n
    k = min(PLAIN_LINEAR, samples.n)
    head = samples.head(k)

    def plain():
        out = []
        for i in range(k):
            h = critical_speed(unc.design.caster(**head.at(i)))
            out.append(np.inf if h is None else h.speed)
        return np.array(out)
    p_wall, p_cpu, vals = _timed(plain)
    scale = (n if not exact else k) / k
    plain_ans = from_order_statistics('linear', vals, P, 'plain loop')
    fig = {'method': ans.method, 'samples': n_answer, 'answer_mps': ans.speed,
           'wall_s': wall, 'cpu_s': cpu,
           'plain_samples_run': k, 'plain_scaled_to': n if not exact else k,
           'plain_wall_s': p_wall * scale, 'plain_cpu_s': p_cpu * scale,
           'plain_answer_mps': plain_ans.speed,
           'plain_sampling_interval_mps': list(plain_ans.interval)}
    fig['ratio_wall'] = _ratio(fig['plain_wall_s'], wall)
    fig['ratio_cpu'] = _ratio(fig['plain_cpu_s'], cpu)
    if exact:
        lo, hi = plain_ans.interval
        fig['exact_inside_plain_interval'] = (ans.speed is None and hi is None) or (
            ans.speed is not None and (lo is None or lo <= ans.speed)
            and (hi is None or ans.speed <= hi))
    else:
        vc = sample_critical_speeds(unc, head)
        ours = order_statistics(np.where(np.isnan(vc), np.inf, vc), ranks(k, P))
        theirs = order_statistics(vals, ranks(k, P))
        fig['same_order_statistics_on_plain_samples'] = bool(np.allclose(
            ours, theirs, rtol=1e-8, atol=0.0))
    return fig


def _simulated(unc, budget, executor, persistence: bool) -> dict:
    P = unc.confidence
    samples = unc.sample(max(budget.n_sim, 1 if unc.single else budget.n_linear),
                         budget.seed).head(budget.n_sim)
    crit = sample_critical_speeds(unc, samples)
    designs = [unc.design.caster(**samples.at(i)) for i in range(samples.n)]
    r = ranks(samples.n, P)
    rows = {}
    for label, pers in (('hit', False), ('hit_and_persistence', True)):
        if pers and not persistence:
            continue
        eng = SweepEngine(executor)
        wall, cpu, ans = _timed(lambda: simulated_safe_speeds(
            unc, samples, crit, eng, budget.resolution, pers), executor)
        plain_eng = SweepEngine(executor)
        p_wall, p_cpu, full = _timed(lambda: complete_safe_speeds(
            designs, plain_eng, budget.resolution, pers), executor)
        row = {'wall_s': wall, 'cpu_s': cpu, 'plain_wall_s': p_wall, 'plain_cpu_s': p_cpu,
               'ratio_wall': _ratio(p_wall, wall), 'ratio_cpu': _ratio(p_cpu, cpu),
               'points': {k: v.points for k, v in eng.stats.items()},
               'plain_points': {k: v.points for k, v in plain_eng.stats.items()},
               'simulated_s': round(sum(v.integrated_s for v in eng.stats.values()), 1),
               'plain_simulated_s': round(sum(v.integrated_s
                                              for v in plain_eng.stats.values()), 1)}
        for c, key in ((HIT, 'hit'), (PERSISTENT_C, 'persistent')):
            if c in full:
                theirs = order_statistics(full[c], r)
                ours = (ans[c].interval[0], ans[c].speed, ans[c].interval[1])
                row[f'{key}_answer_mps'] = ans[c].speed
                row[f'{key}_sampling_interval_mps'] = list(ans[c].interval)
                row[f'{key}_same_as_plain'] = all(
                    (a is None and not np.isfinite(b)) or (a is not None and a == b)
                    or (a is None and b == 0.0) for a, b in zip(ours, theirs))
        rows[label] = row
    return {'samples': samples.n, 'seed': budget.seed, 'workers': executor.workers,
            'executor': executor.name, **rows}


def benchmark_safe_speed(unc, budget, engine, persistence: bool = True) -> dict:
    """Time the answer of ``design --safe-speed`` under ``unc`` against the plain loop."""
    fig = {'confidence': unc.confidence, 'uncertain': unc.as_json(), 'machine': machine()}
    fig['linear'] = _linear(unc, budget)
    if engine is not None:
        warm_up()
        ensure = getattr(engine.executor, '_ensure', None)
        if ensure is not None:
            ensure()          # the local workers start before the clocks
        t0 = time.perf_counter()
        fig['simulated'] = _simulated(unc, budget, engine.executor, persistence)
        fig['simulated']['total_wall_s'] = time.perf_counter() - t0
    fig['machine_after'] = machine()['load_average_1min']
    return fig


def _mps(v) -> str:
    return 'None' if v is None else f'{v:.6g} m/s'


def _cpu(x) -> str:
    return '-' if x is None else f'{x:.2f} s'


def print_safe_speed_benchmark(f: dict) -> None:
    """Print the figures of :func:`benchmark_safe_speed`."""
    li = f['linear']
    print(f"design --safe-speed at confidence {f['confidence']:g}, "
          f"{', '.join(n for g in f['uncertain'] for n in g['names'])} uncertain")
    print(f"  linear: {li['method']}")
    print(f"    answer {_mps(li['answer_mps'])} in {li['wall_s']:.3f} s wall, "
          f"{_cpu(li['cpu_s'])} CPU; plain loop (stability.critical_speed per sample, "
          f"{li['plain_samples_run']} run, scaled to {li['plain_scaled_to']}) "
          f"{li['plain_wall_s']:.1f} s wall, {_cpu(li['plain_cpu_s'])} CPU; ratio "
          f"{li['ratio_wall']:.0f} (wall), {li['ratio_cpu']:.0f} (CPU)")
    if 'exact_inside_plain_interval' in li:
        print(f"    plain Monte Carlo of {li['plain_samples_run']} samples: "
              f"{_mps(li['plain_answer_mps'])}, interval "
              f"{[_mps(v) for v in li['plain_sampling_interval_mps']]}; "
              f"exact answer inside it: {li['exact_inside_plain_interval']}")
    else:
        print('    same order statistics as the plain loop on its samples: '
              f"{li['same_order_statistics_on_plain_samples']}")
    s = f.get('simulated')
    if s:
        print(f"  simulated criteria: {s['samples']} samples (seed {s['seed']}) on "
              f"{s['workers']} {s['executor']} worker(s)")
        for label, name in (('hit', "paper's criterion (ten seconds)"),
                            ('hit_and_persistence', "paper's criterion and persistence")):
            r = s.get(label)
            if r is None:
                continue
            same = ', '.join(f"{k} {_mps(r[f'{k}_answer_mps'])} same as plain: "
                             f"{r[f'{k}_same_as_plain']}" for k in ('hit', 'persistent')
                             if f'{k}_answer_mps' in r)
            print(f"    {name}: {r['wall_s']:.1f} s wall, {_cpu(r['cpu_s'])} CPU "
                  f"({r['simulated_s']:g} s simulated); plain Monte Carlo loop "
                  f"{r['plain_wall_s']:.1f} s wall, {_cpu(r['plain_cpu_s'])} CPU "
                  f"({r['plain_simulated_s']:g} s simulated); ratio "
                  f"{r['ratio_wall']:.1f} (wall), "
                  + ('-' if r['ratio_cpu'] is None else f"{r['ratio_cpu']:.1f}")
                  + f' (CPU); {same}')
    m = f['machine']
    print(f"  machine: {m['cpu']}, {m['cores']} cores, load {m['load_average_1min']} before, "
          f"{f['machine_after']} after")
