"""`caster-bench chart --x NAME=LO:HI --y NAME=LO:HI`: the two-parameter map.

The axes are any design variables of :mod:`caster_sim.physics.design` (``speed`` may be one
of them); the design is a case, a parameter file and --set as for ``caster-bench design``.
"""

from __future__ import annotations

import sys

from caster_sim.physics.params import SPEED_SPEC, ParameterError, ParamSpec, check_speed

from ._common import number, print_json

_POINTS = ParamSpec('1', 'grid points per axis', 2, 2000)
#: The options only the map uses, and the chart's own that the map does not use.
MAP_ONLY = ('x', 'y', 'points', 'speed', 'samples', 'case', 'params', 'set', 'mass_table')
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
    p.add_argument('--points', type=number('points', _POINTS, whole=True), default=200,
                   help='map mode: grid points per axis')
    p.add_argument('--speed', type=number('speed', SPEED_SPEC), default=None, metavar='V',
                   help='map mode without a speed axis: the speed of the boundaries [m/s]')
    p.add_argument('--samples', type=number('samples', _SAMPLES, whole=True), default=7,
                   help='map mode: columns where the nonlinear boundaries are bisected (7; 0 '
                        'for the linear map only)')
    add_design_arguments(p)


def run_map(args) -> int:
    """Run the map mode of ``caster-bench chart``; return the exit status."""
    from caster_bench.chart.map2d import MAP_FILES, Axis, compute_map, write_map
    from caster_bench.chart.sweep import SweepEngine

    from ..outputs import OutputFolder
    from ._common import given, refuse_unused
    from .chart import _executor, make_cache
    from .design import load_design, parse_span
    if not (args.x and args.y):
        raise ParameterError('a map needs both --x NAME=LO:HI and --y NAME=LO:HI')
    refuse_unused(args, CHART_ONLY, 'by the map (--x, --y): give the design with --case, '
                  '--params, --set')
    n = int(_POINTS.check('points', args.points))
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
    if args.benchmark:
        from caster_bench.perf.map_baseline import benchmark_map, print_map_benchmark
        figures = benchmark_map(design, x, y)
        print_json(figures) if args.json else print_map_benchmark(figures)
        return 0
    if yv.name == 'speed' and speed is not None:
        raise ParameterError('--speed is not used when an axis is the speed; leave it out')
    nonlinear = samples and (speed or yv.name == 'speed')
    if given(args, 'samples') and samples and not nonlinear:
        raise ParameterError('--samples needs --speed V (or the speed on an axis): without '
                             'it the map is the linear one only')
    OutputFolder(args.out, '--out', 'chart').check(MAP_FILES[:1] if args.no_plot else MAP_FILES)
    engine = SweepEngine(_executor(args), cache=make_cache(args)) if nonlinear else None
    try:
        res = compute_map(design, x, y, engine, speed, samples)
    finally:
        if engine is not None:
            engine.close()
    files = write_map(res, args.out, plot=not args.no_plot)
    summary = {'x': x.as_json(), 'y': y.as_json(), 'speed_mps': speed,
               'hit_boundary': res.hit, 'persistence_boundary': res.persistent,
               'bistable': res.bistable, 'notes': res.notes, 'stats': res.stats,
               'files': files}
    if args.json:
        print_json(summary)
        return 0
    print(f'map: {x.name} x {y.name}, {n} points per axis; linear map: {res.stats}',
          file=sys.stderr)
    for k, v in files.items():
        print(f'  {k}: {v}')
    for note in res.notes:
        print(f'  note: {note}')
    return 0
