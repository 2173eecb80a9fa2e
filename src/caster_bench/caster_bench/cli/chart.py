"""`caster-bench chart`: the design chart the paper asks for (eccentric length x speed).

Offline, with the physics core: every design (the eccentric lengths times every
combination of the --param values) at every speed is simulated with the pendulum's hit and
judged by the paper's ten-second criterion; per design the occurrence speed is refined by
bisection, the linear critical speed added, the persistence speed (the lowest speed with a
stable limit cycle, found by shooting) and the hit persistence speed (the lowest speed where
the hit ends on a persistent shimmy, however long it takes) searched, and the bistable band
(a stable cycle and straight running that survives the hit) given between the last two.
Writes chart.png, chart_points.csv, chart_designs.csv and chart.json. Work goes to local
processes (one per core) or to a Dask cluster (--scheduler); results are cached, so a re-run
is instant and an interrupted one resumes.
"""

from __future__ import annotations

import math
import os
import signal
import sys

from caster_sim.physics.params import TABLE_II, ParameterError, ParamSpec

from ._common import WORKERS, argument_type, finite_or_none, number, output_dir, print_json

DEFAULT_SPEEDS = '0.2:10:60'
_DURATION = ParamSpec('s', 'simulated time per run', 0.0, 3600.0, low_open=True)
_THRESHOLD = ParamSpec('m/s^2', 'amplitude threshold', 0.0, 1.0e4, low_open=True)
_SWEEP_S = ParamSpec('s', 'simulated time of the Dask sweep', 12.0, 1.0e7)


def register(sub) -> None:
    """Add ``caster-bench chart`` to the sub-command parsers."""
    from caster_bench.chart.designs import _RES, PARAM_NAMES
    p = sub.add_parser('chart', help='design chart: where the caster shimmies (e x speed)',
                       description=__doc__.split('\n\n')[1].replace('\n', ' '))
    p.add_argument('--param', action='append', default=[], metavar='NAME=v1,v2,...',
                   type=argument_type(_param),
                   help='a chart axis: values of a physical parameter (SI units) or of the '
                        f"pendulum's peak force 'peak' [N]; names: {', '.join(PARAM_NAMES)}. "
                        'One value = an override for every design. Repeat for more axes.')
    p.add_argument('--eccentric-lengths', default=None, metavar='E1,E2,...|START:STOP:N',
                   type=argument_type(_eccentric_lengths),
                   help='eccentric lengths r_a + r_p [m], 0.020 to 0.050 (default: the seven '
                        'Table II cases); between cases r_a and I_C are interpolated linearly '
                        'in Table II')
    p.add_argument('--speeds', default=DEFAULT_SPEEDS, metavar='V1,V2,...|START:STOP:N',
                   type=argument_type(_speeds),
                   help='roller speeds [m/s], increasing, 0.05 to 15; START:STOP:N = N speeds '
                        f'spaced geometrically (default {DEFAULT_SPEEDS})')
    p.add_argument('--resolution', type=number('resolution', _RES), default=0.01,
                   help='occurrence and persistence speeds are refined to this [m/s], '
                        f'{_RES.range_text()} (0.01)')
    p.add_argument('--duration', type=argument_type(_duration), default=12.0,
                   help='simulated time per run [s] (12)')
    p.add_argument('--threshold', type=number('threshold', _THRESHOLD), default=None,
                   help='amplitude below which the vibration is over [m/s^2] (default: the '
                        "detector's, 1.0)")
    p.add_argument('--no-persistence', action='store_true',
                   help='skip the limit-cycle search (persistence speed, bistable band)')
    p.add_argument('--out', default='out/chart', metavar='DIR', type=output_dir,
                   help='where the plot and the data go (out/chart; the chart files of an '
                        'earlier run there are replaced)')
    p.add_argument('--no-plot', action='store_true', help='write the data only')
    p.add_argument('--scheduler', default=None, metavar='ADDRESS',
                   help='run on this Dask cluster (e.g. tcp://host:8786) instead of local '
                        'processes')
    p.add_argument('--workers', type=number('workers', WORKERS, whole=True), default=None,
                   help=f'local worker processes (default: one per core, {os.cpu_count()}; '
                        "with --scheduler the cluster's workers are used)")
    add_cache_arguments(p)
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.add_argument('--benchmark', '--bench', dest='benchmark', action='store_true',
                   help='time the chart (cache off) against a plain simulate() loop over the '
                        'same points, in the same run')
    p.add_argument('--benchmark-dask', '--bench-dask', dest='benchmark_dask',
                   type=number('benchmark-dask', _SWEEP_S), default=None,
                   metavar='SECONDS',
                   help='time a sweep of this many simulated seconds (12 s runs of the seven '
                        'cases) on a Dask LocalCluster of --workers processes (default 2; or '
                        'on --scheduler) against a plain loop: throughput per core')
    p.add_argument('--quiet', action='store_true', help='no progress bar on stderr')
    from ._common import actuator_value
    from .damper import add_damper_arguments
    p.add_argument('--damper-gain', type=actuator_value('gain'), default=0.0, metavar='G',
                   help='chart the design with the swivel damper on: velocity-feedback gain '
                        '[N m s/rad] (0: off), with the --damper-* actuator below; the '
                        'limit-cycle search has no damper, so persistence is off with it')
    add_damper_arguments(p, prefix='damper-')
    from ._chart_map import add_arguments
    add_arguments(p)
    p.set_defaults(func=run)


def _duration(text: str) -> float:
    duration = number('duration', _DURATION)(text)
    from caster_bench.chart.chart import check_duration     # numba: only for a valid number
    return check_duration(duration)


def _param(item: str):
    from caster_bench.chart.designs import parse_param
    return parse_param(item)


def _eccentric_lengths(text: str) -> list[float]:
    from caster_bench.chart.designs import parse_range
    return parse_range(text, '--eccentric-lengths', geometric=False)


def _speeds(text: str) -> list[float]:
    from caster_bench.chart.designs import check_speeds, parse_range
    return check_speeds(parse_range(text, '--speeds', geometric=True))


def _grid(args):
    from caster_bench.chart.designs import build_grid
    axes, base = [], {}
    for name, values in args.param:
        if len(values) == 1:
            if name in base or any(n == name for n, _ in axes):
                raise ParameterError(f'--param {name} given more than once')
            base[name] = values[0]
        else:
            if name in base:
                raise ParameterError(f'--param {name} given more than once')
            axes.append((name, values))
    if args.eccentric_lengths is None:
        es = [TABLE_II[c][0] for c in sorted(TABLE_II)]
    else:
        es = args.eccentric_lengths
    return build_grid(es, args.speeds, axes, base=base)


def _executor(args):
    from caster_bench.chart.sweep import DaskExecutor, ProcessExecutor, SerialExecutor
    if args.scheduler is not None and not args.scheduler.strip():
        raise ParameterError("--scheduler '': give the Dask scheduler's address "
                             '(tcp://host:8786), or leave the option out for local processes')
    if args.scheduler:
        try:
            return DaskExecutor(args.scheduler)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ParameterError(f'--scheduler {args.scheduler!r}: cannot reach the Dask '
                                 f'scheduler there ({exc})') from None
    if args.workers == 1:
        return SerialExecutor()
    return ProcessExecutor(args.workers)


def add_cache_arguments(p) -> None:
    """--no-cache, --cache-dir: the on-disk cache of chart points (chart.cache)."""
    p.add_argument('--no-cache', action='store_true', help='compute every point again')
    p.add_argument('--cache-dir', default=None, type=output_dir,
                   help='cache directory (default $XDG_CACHE_HOME/caster-bench/chart)')


def make_cache(args, use: bool = True):
    """Return the ResultCache of --cache-dir, or None (--no-cache, or not ``use``)."""
    from caster_bench.chart.cache import ResultCache, default_cache_dir
    if args.no_cache or not use:
        return None
    return ResultCache(args.cache_dir or output_dir(str(default_cache_dir())))


def run(args) -> int:
    """Run ``caster-bench chart``; return the exit status."""
    from caster_bench.chart.chart import compute_chart, write_outputs
    from caster_bench.chart.sweep import (Progress, SweepEngine, SweepInterrupted, SweepStopped,
                                          workers_text)
    from caster_sim.physics.shimmy import THRESHOLD_MPS2

    from ._chart_map import MAP_ONLY, run_map
    from ._common import refuse_unused
    if args.x or args.y or args.uncertain or args.uncertain_from:
        return run_map(args)
    refuse_unused(args, MAP_ONLY, 'without a map (--x NAME=LO:HI --y NAME=LO:HI)')
    if args.benchmark_dask is not None:
        refuse_unused(args, ('eccentric_lengths', 'param', 'speeds', 'resolution', 'duration',
                             'threshold', 'no_persistence', 'out', 'no_plot', 'benchmark',
                             'no_cache', 'cache_dir', 'damper_gain', 'damper_yaw_gain',
                             'damper_limit', 'damper_bandwidth', 'damper_delay'),
                      'by --benchmark-dask (its own sweep of the seven cases)')
        from caster_bench.perf.dask_sweep import benchmark_dask, print_dask_benchmark
        figures = benchmark_dask(args.benchmark_dask, args.workers or 2, args.scheduler)
        print_json(figures) if args.json else print_dask_benchmark(figures)
        return 0
    loop = {}     # the damper, checked before anything is written
    if args.damper_gain > 0.0 or args.damper_yaw_gain > 0.0:
        from .damper import damper_of
        loop['gains'], loop['actuator'] = damper_of(args, args.damper_gain, prefix='damper-')
    else:
        # an actuator without a controller gains nothing: say so rather than chart without it
        defaults = (('limit', math.inf), ('bandwidth', math.inf), ('delay', 0.0))
        given = [f'--damper-{name}' for name, off in defaults
                 if getattr(args, f'damper_{name}') != off]
        if given:
            raise ParameterError(f'{", ".join(given)} given without a damper: '
                                 '--damper-gain or --damper-yaw-gain must be > 0')
    duration, resolution = args.duration, args.resolution
    threshold = THRESHOLD_MPS2 if args.threshold is None else args.threshold
    grid = _grid(args)
    from caster_bench.chart.chart import CHART_FILES, output_folder
    output_folder(args.out).check(CHART_FILES[:3] if args.no_plot else CHART_FILES)
    executor = _executor(args)      # a bad --scheduler is refused before the cache is made
    cache = make_cache(args, use=not args.benchmark)
    progress = Progress(enabled=not args.quiet)
    engine = SweepEngine(executor, cache=cache, progress=progress)
    kw = dict(duration=duration, threshold=threshold, resolution=resolution,
              persistence=not args.no_persistence, **loop)
    if not args.quiet:
        print(f'chart: {len(grid.designs)} designs x {len(grid.speeds)} speeds = '
              f'{grid.n_points} points on {workers_text(executor.workers, executor.name)}'
              + (f', cache {cache.directory} ({len(cache)} points stored)' if cache else ''),
              file=sys.stderr)
    try:
        if args.benchmark:
            from caster_bench.perf.chart_baseline import run_benchmark
            result, figures = run_benchmark(grid, engine, **kw)
        else:
            result = compute_chart(grid, engine, **kw)
            figures = None
    except SweepInterrupted as exc:
        print(f'caster-bench chart: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:   # Ctrl-C or SIGTERM, in a sweep or between two
        engine.executor.close(kill=True)
        kept = (f'the points computed so far are in the cache ({cache.directory}): run the '
                'same command again to resume' if cache else 'no cache (--no-cache): nothing '
                'kept')
        text = str(exc) if isinstance(exc, SweepStopped) else f'interrupted; {kept}'
        print(f'caster-bench chart: {text}', file=sys.stderr)
        return _interrupted(exc)
    finally:
        engine.close()
    files = write_outputs(result, args.out, plot=not args.no_plot)
    if args.json:
        if figures is not None:
            print_json({**figures, 'files': files})
        else:
            print_json({'designs': _clean(result.designs),
                        'hit_size_bistability': _clean(result.hit_bands),
                        'stats': result.stats, 'files': files,
                        'note': result.inputs['note']})
        return 0
    if figures is not None:
        _print_benchmark(figures)
    _print_table(result)
    damper = result.inputs.get('damper')
    if damper:
        print('swivel damper on in every run: ' + ', '.join(
            f'{k} {v:g}' for k, v in damper.items()) + ' (SI units); v_crit is the closed '
            "loop's")
    for k, v in files.items():
        print(f'  {k}: {v}')
    return 0


def _interrupted(exc: KeyboardInterrupt) -> int:
    """Return the exit status of a stop by Ctrl-C (130) or SIGTERM (143, main.Terminated)."""
    return 128 + getattr(exc, 'signum', signal.SIGINT)


def _clean(x):
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    return finite_or_none(x)


def _fmt(v, spec='.3f'):
    return '-' if v is None else format(v, spec)


def _print_table(result) -> None:
    names = [n for n, _ in result.grid.axes]
    head = f"{'e [mm]':>7} " + ''.join(f'{n:>10} ' for n in names)
    print(head + f"{'v_crit':>8} {'v_occ':>8} {'v_persist':>9} {'v_hit':>8}  bistable band")
    for r in result.designs:
        vals = ''.join(f"{r.get(n, float('nan')):>10g} " for n in names)
        occ = r['occurrence_speed_mps']
        occ_s = 'none' if occ is None else (('<=' if r['occurrence_below_grid'] else '')
                                            + f'{occ:.3f}')
        print(f"{1000 * r['eccentric_length_m']:>7.2f} {vals}{_fmt(r['critical_speed_mps']):>8} "
              f"{occ_s:>8} {_fmt(r['persistence_speed_mps']):>9} "
              f"{_fmt(r.get('hit_persistence_speed_mps')):>8}  {r['bistable_band']}")
    hit = 'hit (peak force in N)' if 'peak' in names else \
        f'{result.grid.designs[0].peak:g} N hit'
    print(f'speeds in m/s; v_occ: lowest speed at which the vibration after the {hit} '
          'continues > 10 s (resolution '
          f"{result.inputs['resolution_mps']:g} m/s); v_persist: lowest speed with a stable "
          'limit cycle (caster_sim.physics.cycle), where a shimmy persists; v_hit: lowest '
          'speed where the hit ends on a persistent shimmy, however long it takes')
    for b in result.hit_bands:
        band = b['band']
        if band:
            to = '-' if band['to_mps'] is None else f"{band['to_mps']:.3f}"
            print(f"hit size, e = {1000 * b['eccentric_length_m']:g} mm: from "
                  f"{band['from_mps']:.3f} to {to} m/s a {band['small_peak_n']:g} N hit decays "
                  f"but a {band['large_peak_n']:g} N hit shimmies")


def _print_benchmark(f: dict) -> None:
    from caster_bench.chart.sweep import workers_text
    print(f"bench: {f['points']} points ({f['grid_points']} on the grid) x {f['run_s']:g} s = "
          f"{f['simulated_s']:g} simulated s ({f['integrated_s']:.0f} s integrated)")
    print(f"  chart {f['wall_s']:.2f} s on {workers_text(f['workers'], f['executor'])}; "
          f"plain simulate() loop {f['baseline_wall_s']:.2f} s; ratio {f['speedup']:.2f}; "
          f"verdicts agree: {f['verdicts_agree']}")
