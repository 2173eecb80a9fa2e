"""``caster-bench chart --x ... --y ... --uncertain ...``: the map of the probability of shimmy."""

from __future__ import annotations

from ._common import print_json

MAP_SAMPLES = 1_000       # samples of the linear probability map
UNCERTAIN_POINTS = 41     # grid points per axis of a probability map over two variables


def run_uncertain_map(args, design, x, y, speed, columns: int) -> int:
    """Compute, write and report the probability map of ``design`` (chart.uncertain_map)."""
    from caster_bench.chart.map2d import Axis
    from caster_bench.chart.sweep import SweepEngine
    from caster_bench.chart.uncertain_design import check_samples
    from caster_bench.chart.uncertain_map import FILES, probability_map, write_probability_map

    from caster_sim.physics.params import ParameterError

    from ..outputs import OutputFolder
    from .chart import _executor, make_cache
    from ._uncertain import budget, load_uncertainty
    if args.benchmark:
        raise ParameterError('--benchmark with uncertain variables goes with design '
                             '--safe-speed')
    if not columns:
        from ._common import refuse_unused
        refuse_unused(args, ('resolution', 'no_persistence', 'mc_sim_samples'),
                      'by a linear probability map (no simulation runs: give --speed V or '
                      'the speed on an axis, and --samples above 0)')
    OutputFolder(args.out, '--out', 'chart').check(FILES[:1] if args.no_plot else FILES)
    unc = load_uncertainty(args, design)
    if args.points is None and y.name != 'speed':
        x, y = (Axis(a.name, a.unit, a.lo, a.hi, UNCERTAIN_POINTS) for a in (x, y))
    b = budget(args, args.resolution)
    check_samples(b.n_linear, unc.confidence, '--mc-samples')
    nonlinear = columns > 0 and (speed is not None or y.name == 'speed')
    if nonlinear:
        check_samples(b.n_sim, unc.confidence, '--mc-sim-samples')
    engine = SweepEngine(_executor(args), cache=make_cache(args)) if nonlinear else None
    try:
        res = probability_map(unc, x, y, b, engine, speed, columns if nonlinear else 0,
                              args.resolution, not args.no_persistence)
    finally:
        if engine is not None:
            engine.close()
    files = write_probability_map(res, args.out, plot=not args.no_plot)
    summary = {'x': x.as_json(), 'y': y.as_json(), 'speed_mps': speed,
               'confidence': unc.confidence, 'samples': res.samples, 'method': res.method,
               'seed': res.seed, 'linear_safe_speed_mps': res.safe_speed, 'hit': res.hit,
               'persistent': res.persistent, 'notes': res.notes, 'files': files}
    if args.json:
        print_json(summary)
        return 0
    _report(res, files)
    return 0


def _report(res, files: dict) -> None:
    """Print the map's answer in words: where it is safe with probability P, the files."""
    P, x = res.confidence, res.x
    print(f'probability of shimmy over {x.name} x {res.y.name} ({x.n} x {res.y.n} points), '
          f'{", ".join(n for g in res.uncertain for n in g["names"])} uncertain: '
          f'{res.method}')
    if res.safe_speed is not None:
        n = len(res.safe_speed)
        rows = [res.safe_speed[i] for i in sorted({round(k * (n - 1) / 6) for k in range(7)})]
        print(f'  linear, safe with probability >= {P:g} up to: ' + ', '.join(
            f'{r[1]:.4g} m/s at {x.name}={r[0]:.4g}' if r[1] is not None else
            f'above 15 m/s at {x.name}={r[0]:.4g}' for r in rows))
    for label, rows in (("paper's criterion", res.hit), ('persistence', res.persistent)):
        if rows:
            what, unit = (('safe speed', ' m/s') if res.speed_axis else
                          (f'edge of the safe {res.y.name}', f' {res.y.unit}'))
            print(f'  {label}, {what} at {P:g} ({res.sim_samples} samples): ' + ', '.join(
                f'{r[1]:.4g}{unit} at {x.name}={r[0]:.4g}' if r[1] is not None else
                f'above 15 m/s at {x.name}={r[0]:.4g}' for r in rows))
    print('  ' + ', '.join(f'{k}: {v}' for k, v in files.items()))
    for note in res.notes:
        print(f'  note: {note}')
