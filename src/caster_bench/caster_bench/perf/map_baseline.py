"""`caster-bench chart --x ... --y ... --bench`: the map's linear part against brute force.

Side by side in one run, on the same designs: the map by continuation of the Hopf crossing
(:func:`caster_bench.chart.map2d.linear_map`), the vectorised full speed scan of every design
(:func:`caster_sim.physics.hopf.critical_speeds`), and the brute-force loop a user would
write: :func:`caster_sim.physics.stability.critical_speed` (eigenvalues on a 240-speed scan,
then brentq) at every design. The loop runs on every ``stride``-th design of both axes and
its time is scaled to the full grid (it is the same work at every design); its answers
are compared with the map's at those designs. ``design --vary``'s linear answer is timed
the same way (the safe values of x at the median critical speed of the map's first row).
"""

from __future__ import annotations

import os
import time

import numpy as np

from caster_sim.physics import hopf
from caster_sim.physics.stability import critical_speed

from .machine import machine
from .timing import best_of
from ..chart.inverse import (_crit, _none, find_intervals, hit_task, persistence_verdicts,
                             safe_linear, vary)
from ..chart.map2d import linear_map
from ..chart.sweep import warm_up, workers_text

BRUTE_POINTS = 20   # per axis


def _best(fn, repeats: int = 3):
    return best_of(fn, repeats)


def _brute(design, names_values):
    """stability.critical_speed for each design of a list of {name: value} dicts."""
    out = []
    for vals in names_values:
        h = critical_speed(design.caster(**vals))
        out.append(np.nan if h is None else h.speed)
    return np.array(out)


def benchmark_map(design, x, y) -> dict:
    """Time the map of ``design`` over axes ``x``, ``y`` against the brute-force loop."""
    load = round(os.getloadavg()[0], 2)
    fig = {'x': x.as_json(), 'y': y.as_json(), 'machine': machine(), 'load_before': load}
    xs = x.values
    stride_x = max(1, x.n // BRUTE_POINTS)
    if y.name == 'speed':
        t_map, vc = _best(lambda: hopf.critical_speeds(design.arrays(**{x.name: xs})))
        sub = [{x.name: float(v)} for v in xs[::stride_x]]
        ref = vc[::stride_x]
        n_total = x.n
    else:
        ys = y.values
        t_map, (vc, stats) = _best(lambda: linear_map(design, x, y))
        fig['continuation'] = stats
        stride_y = max(1, y.n // BRUTE_POINTS)
        t_scan, vs = _best(lambda: hopf.critical_speeds(design.arrays(
            **{x.name: xs[:, None], y.name: ys[None, :]})), repeats=1)
        fig['scan_wall_s'] = t_scan
        fig['scan_ratio'] = t_scan / t_map
        fig['scan_max_rel_diff'] = float(np.nanmax(np.abs(vc / vs - 1)))
        sub = [{x.name: float(a), y.name: float(b)} for a in xs[::stride_x]
               for b in ys[::stride_y]]
        ref = vc[::stride_x, ::stride_y].ravel()
        n_total = x.n * y.n
    t0 = time.perf_counter()
    brute = _brute(design, sub)
    t_brute = (time.perf_counter() - t0) / len(sub) * n_total
    fig.update(points=n_total, map_wall_s=t_map, brute_points_run=len(sub),
               brute_wall_s_scaled=t_brute, brute_ratio=t_brute / t_map,
               brute_same_stable_set=bool(np.array_equal(np.isnan(brute), np.isnan(ref))),
               brute_max_rel_diff=float(np.nanmax(np.abs(ref / brute - 1)))
               if np.isfinite(brute).any() else None)
    # design --vary, linear answer: safe values of x at the median critical speed
    row = vc if vc.ndim == 1 else vc[:, 0]
    V = float(np.nanmedian(row)) if np.isfinite(row).any() else 1.0
    t_vary, iv = _best(lambda: safe_linear(design, x.name, x.lo, x.hi, V))

    def brute_judge(vals):
        v = _brute(design, [{x.name: float(a)} for a in vals])
        return np.isnan(v) | (v > V)
    t0 = time.perf_counter()
    iv_brute = find_intervals(x.lo, x.hi, 401, 1e-9 * (x.hi - x.lo), brute_judge)
    t_vary_brute = time.perf_counter() - t0
    fig['vary'] = {'max_speed_mps': V, 'wall_s': t_vary, 'evaluations': iv.evaluations,
                   'brute_wall_s': t_vary_brute, 'ratio': t_vary_brute / t_vary,
                   'safe_linear': iv.safe, 'brute_safe_linear': iv_brute.safe}
    return fig


def print_map_benchmark(f: dict) -> None:
    """Print the figures of :func:`benchmark_map`."""
    print(f"map {f['x']['name']} x {f['y']['name']}: {f['points']} designs")
    print(f"  continuation {f['map_wall_s']:.3f} s; brute-force loop (stability."
          f"critical_speed, {f['brute_points_run']} run, scaled) {f['brute_wall_s_scaled']:.1f}"
          f" s; ratio {f['brute_ratio']:.0f}; same stable set {f['brute_same_stable_set']}, "
          f"max rel. diff {f['brute_max_rel_diff']:.1e}")
    if 'scan_wall_s' in f:
        print(f"  vectorised full scan {f['scan_wall_s']:.2f} s (ratio {f['scan_ratio']:.1f}),"
              f" max rel. diff {f['scan_max_rel_diff']:.1e}; work {f['continuation']}")
    v = f['vary']
    print(f"  design --vary {f['x']['name']} at {v['max_speed_mps']:.3g} m/s, linear: "
          f"{v['wall_s'] * 1000:.1f} ms ({v['evaluations']} designs); brute-force "
          f"{v['brute_wall_s']:.2f} s; ratio {v['ratio']:.0f}; same answer "
          f"{np.allclose(v['safe_linear'], v['brute_safe_linear'], rtol=1e-6)}")
    print(f"  machine: {f['machine']['cpu']}, {f['machine']['cores']} cores, load "
          f"{f['load_before']}")


def _off_edges(xs, safe, intervals, tol) -> int:
    """Count the brute-force verdicts that disagree with the answer's intervals.

    Only those farther than ``tol`` from every edge of the intervals count.
    """
    inside = np.zeros(xs.size, dtype=bool)
    for a, b in intervals:
        inside |= (xs >= a - 1e-12) & (xs <= b + 1e-12)
    edges = [e for iv in intervals for e in iv]
    far = np.array([not edges or min(abs(x - e) for e in edges) > tol for x in xs])
    return int(np.sum((np.asarray(safe) != inside) & far))


def benchmark_vary(design, name: str, lo: float, hi: float, V: float, engine,
                   resolution: float) -> dict:
    """Time ``design --vary`` (all criteria) against the brute-force grid.

    The grid: every value of the variable at the resolution simulated (hit), shot
    (persistence: find_cycle at V) and put through stability.critical_speed (linear), on
    the same engine (cache off).
    """
    warm_up()
    t0 = time.perf_counter()
    res = vary(design, name, lo, hi, V, engine, resolution)
    wall = time.perf_counter() - t0
    phases = dict(engine.wall)
    xs = np.linspace(lo, hi, int(round(1.0 / resolution)) + 1)
    t0 = time.perf_counter()
    lin = _brute(design, [{name: float(x)} for x in xs])
    t_lin = time.perf_counter() - t0
    t0 = time.perf_counter()
    vcs = _crit(design, name, xs)
    runs = engine.run([hit_task(design.caster(**{name: float(x)}), V, _none(vc))
                       for x, vc in zip(xs, vcs)], phase='brute hit')
    t_hit = time.perf_counter() - t0
    t0 = time.perf_counter()
    pers = persistence_verdicts([(design.caster(**{name: float(x)}), V) for x in xs], engine)
    t_per = time.perf_counter() - t0
    tol = resolution * (hi - lo)
    brute = t_hit + t_lin + t_per
    return {'answer': res.as_json(), 'wall_s': wall, 'phase_wall_s': phases,
            'brute_values': int(xs.size),
            'brute_hit_wall_s': t_hit, 'brute_linear_wall_s': t_lin,
            'brute_persistence_wall_s': t_per, 'brute_wall_s': brute, 'ratio': brute / wall,
            'brute_disagreements_off_edges': {
                'hit': _off_edges(xs, [r.get('shimmy') is False for r in runs],
                                  res.safe_hit, tol),
                'persistent': _off_edges(xs, [r is False for r in pers],
                                         res.safe_persistent, tol)},
            'brute_linear_safe_points': int(np.sum(np.isnan(lin) | (lin > V))),
            'workers': engine.executor.workers, 'executor': engine.executor.name,
            'machine': machine()}


def print_vary_benchmark(f: dict) -> None:
    """Print the figures of :func:`benchmark_vary`."""
    a = f['answer']
    print(f"design --vary {a['parameter']} up to {a['max_speed_mps']:g} m/s, all criteria: "
          f"{f['wall_s']:.2f} s on {workers_text(f['workers'], f['executor'])} "
          f"({a['work']})")
    print('  its phases: ' + ', '.join(f'{k} {v:.2f} s' for k, v in f['phase_wall_s'].items()))
    print(f"  brute-force grid ({f['brute_values']} values): hit {f['brute_hit_wall_s']:.2f} s"
          f" + persistence {f['brute_persistence_wall_s']:.2f} s + linear "
          f"{f['brute_linear_wall_s']:.2f} s = {f['brute_wall_s']:.2f} s; ratio "
          f"{f['ratio']:.1f}; brute verdicts off the answer (beyond one resolution of an "
          f"edge): {f['brute_disagreements_off_edges']}")
    print(f"  machine: {f['machine']['cpu']}, {f['machine']['cores']} cores, load "
          f"{f['machine']['load_average_1min']}")
