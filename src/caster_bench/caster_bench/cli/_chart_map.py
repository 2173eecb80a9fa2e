"""`caster-bench chart --x NAME=LO:HI --y NAME=LO:HI`: the two-parameter map.

The axes are any design variables of :mod:`caster_sim.physics.design` (``speed`` may be one
of them); the design is a case, a parameter file and --set as for ``caster-bench design``.
"""

from __future__ import annotations

from caster_sim.physics.params import SPEED_SPEC, ParameterError, ParamSpec, check_speed

from ._common import number, print_json

_POINTS = ParamSpec('1', 'grid points per axis', 2, 2000)
#: The options only the map uses, and the chart's own that the map does not use.
MAP_ONLY = ('x', 'y', 'points', 'speed', 'samples', 'case', 'params', 'set', 'mass_table',
            'confidence', 'mc_samples', 'mc_sim_samples', 'seed')
CHART_ONLY = ('eccentric_lengths', 'param', 'speeds', 'resolution', 'duration', 'threshold',
              'no_persistence', 'benchmark_dask', 'damper_gain', 'damper_yaw_gain',
              'damper_limit', 'damper_bandwidth', 'damper_delay')
_SAMPLES = ParamSpec('1', 'sample columns of the nonlinear boundaries', 0, 200)


def add_arguments(p) -> None:
    """Add the map's options to `caster-bench chart` (the design as for `design`)."""
    from .design import add_design_arguments
    p.add_argument('--x', default=None, metavar='NAME=LO:HI',
                   help='map mode: the x axis, a design variable (see caster-bench design)')
    p.add_argument('--y', default=None, metavar='NAME=LO:HI',
                   help="map mode: the y axis, a design variable or 'speed' [m/s]")
    p.add_argument('--points', type=number('points', _POINTS, whole=True), default=None,
                   help='map mode: grid points per axis (200; 41 for a probability map over two '
                        'design variables)')
    p.add_argument('--speed', type=number('speed', SPEED_SPEC), default=None, metavar='V',
                   help='map mode without a speed axis: the speed of the boundaries [m/s]')
    p.add_argument('--samples', type=number('samples', _SAMPLES, whole=True), default=7,
                   help='map mode: columns where the nonlinear boundaries are bisected (7; 0 '
                        'for the linear map only)')
    add_design_arguments(p)
    from ._chart_uncertain import MAP_SAMPLES
    from ._uncertain import add_uncertain_arguments
    add_uncertain_arguments(p, linear_default=MAP_SAMPLES)


def run_map(args) -> int:
    """Run the map mode of ``caster-bench chart``; return the exit status."""
    from caster_bench.chart.map2d import MAP_FILES, Axis, compute_map, write_map
    from caster_bench.chart.sweep import SweepEngine

    from ..outputs import OutputFolder
    from ._common import given, refuse_unused
    from .chart import _executor, make_cache
    from .design import load_design, parse_span
    from ._uncertain import uncertain_given
    uncertain = uncertain_given(args)
    if not (args.x and args.y):
        if uncertain:
            raise ParameterError('chart with uncertain variables draws a probability map: '
                                 'give --x NAME=LO:HI and --y NAME=LO:HI (--x e=0.02:0.05 '
                                 '--y speed=0.2:10 is the eccentric length x speed chart)')
        raise ParameterError('a map needs both --x NAME=LO:HI and --y NAME=LO:HI')
    # the probability map uses the chart's --resolution and --no-persistence (its columns)
    refuse_unused(args, [k for k in CHART_ONLY if not (
        uncertain and k in ('resolution', 'no_persistence'))],
        'by the map (--x, --y): give the design with --case, --params, --set')
    n = int(_POINTS.check('points', 200 if args.points is None else args.points))
    samples = int(_SAMPLES.check('samples', args.samples))
    design = load_design(args)
    xv, xlo, xhi = parse_span(args.x, '--x', allow_speed=True)
    yv, ylo, yhi = parse_span(args.y, '--y', allow_speed=True)
    if xv.name == yv.name:
        raise ParameterError(f'--x and --y are both {xv.name}: give two different variables')
    if xv.name == 'speed':
        (xv, xlo, xhi), (yv, ylo, yhi) = (yv, ylo, yhi), (xv, xlo, xhi)
    for v in (xlo, xhi):
        for w in ((ylo, yhi) if yv.name != 'speed' else (None,)):
            design.caster(**{xv.name: v, **({yv.name: w} if w is not None else {})})
    speed = None if args.speed is None else check_speed(args.speed, 'speed')
    x, y = Axis(xv.name, xv.spec.unit, xlo, xhi, n), Axis(yv.name, yv.spec.unit, ylo, yhi, n)
    if yv.name == 'speed' and speed is not None:
        raise ParameterError('--speed is not used when an axis is the speed; leave it out')
    nonlinear = samples > 0 and (speed is not None or yv.name == 'speed')
    if given(args, 'samples') and samples and not nonlinear:
        raise ParameterError('--samples needs --speed V (or the speed on an axis): without '
                             'it the map is the linear one only')
    if not nonlinear:
        refuse_unused(args, ('workers', 'scheduler', 'no_cache', 'cache_dir'),
                      'by a linear map (no simulation runs: give --speed V or the speed on '
                      'an axis, and --samples above 0)')
    if uncertain:
        from ._chart_uncertain import run_uncertain_map
        return run_uncertain_map(args, design, x, y, speed, samples if nonlinear else 0)
    if args.benchmark:
        refuse_unused(args, ('out', 'no_plot', 'samples', 'speed'),
                      'by --benchmark (it times the linear map, writes nothing)')
        from caster_bench.perf.map_baseline import benchmark_map, print_map_benchmark
        figures = benchmark_map(design, x, y)
        print_json(figures) if args.json else print_map_benchmark(figures)
        return 0
    OutputFolder(args.out, '--out', 'chart').check(MAP_FILES[:1] if args.no_plot else MAP_FILES)
    engine = SweepEngine(_executor(args), cache=make_cache(args)) if nonlinear else None
    try:
        res = compute_map(design, x, y, engine, speed, samples)
    finally:
        if engine is not None:
            engine.close()
    files = write_map(res, args.out, plot=not args.no_plot)
    if args.json:
        print_json({'x': x.as_json(), 'y': y.as_json(), 'speed_mps': speed,
                    'summary': res.summary(), 'hit_boundary': res.hit,
                    'persistence_boundary': res.persistent, 'bistable': res.bistable,
                    'notes': res.notes, 'stats': res.stats, 'files': files})
        return 0
    for line in describe(res):
        print(line)
    for k, v in files.items():
        print(f'  {k}: {v}')
    for note in res.notes:
        print(f'  note: {note}')
    return 0


def _at(values: dict, units: dict) -> str:
    return ', '.join(f'{k}={v:.4g}{units.get(k, "")}' for k, v in values.items())


def describe(res) -> list[str]:
    """Return the map's answer in words (:meth:`MapResult.summary`), one line each."""
    s, x, y = res.summary(), res.x, res.y
    units = {x.name: f' {x.unit}', y.name: f' {y.unit}'}
    axes = (f'{x.name} {x.lo:g} to {x.hi:g} {x.unit}' + (
        f' x speed {y.lo:g} to {y.hi:g} m/s' if res.speed_axis else
        f' x {y.name} {y.lo:g} to {y.hi:g} {y.unit}'))
    out = [f'map {axes}: {s["designs"]} designs']
    if 'critical_speed_min_mps' in s:
        out.append(f'  linear critical speed from {s["critical_speed_min_mps"]:.3f} m/s ('
                   f'{_at(s["at_min"], units)}) to {s["critical_speed_max_mps"]:.3f} m/s ('
                   f'{_at(s["at_max"], units)})')
    if s['no_critical_speed']:
        out.append(f'  {s["no_critical_speed"]} of {s["designs"]} designs '
                   f'({100 * s["no_critical_speed"] / s["designs"]:.1f} %) have no critical '
                   'speed up to 15 m/s: straight running stays stable at every speed')
    if 'stable_at_speed' in s:
        n = s['stable_at_speed']
        out.append(f'  at {res.level:g} m/s: {n} of {s["designs"]} designs '
                   f'({100 * n / s["designs"]:.1f} %) run straight stably (linear), the '
                   'others are linearly unstable: they shimmy')
        for name, points in (("paper's criterion (20 N hit, 10 s)", res.hit),
                             ('persistence (a stable limit cycle)', res.persistent)):
            if points:
                out.append(f'  {name} boundary at {res.level:g} m/s: '
                           + '; '.join(f'{y.name}={b:.4g} at {x.name}={a:.4g}'
                                       for a, b in points))
    for c in s.get('columns', []):
        def v(key):
            return 'none up to 15' if c[key] is None else f'{c[key]:.3f}'
        out.append(f'  {x.name}={c[x.name]:.4g} {x.unit}: critical speed '
                   f'{v("critical_speed_mps")} m/s, occurrence speed '
                   f'{v("occurrence_speed_mps")} m/s, lowest stable limit cycle '
                   f'{v("persistence_speed_mps")} m/s')
    st = res.stats
    if 'scanned' in st:
        out.append(f'  (linear map: {st["scanned"]} designs scanned over the speed, '
                   f'{st["continued"]} continued from a neighbour)')
    return out
