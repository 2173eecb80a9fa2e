"""`caster-bench damper`: what a swivel damper buys (the paper's closing proposal).

For each velocity-feedback gain of a swivel damper (optionally PD on the yaw, through an
actuator with a torque limit, a first-order lag and a pure delay): the occurrence speed,
the linear critical speed of the closed loop (actuator and delay included) and the peak
torque and mechanical power the actuator has to deliver. --delay-study gives the critical
speed against the loop delay, 0 to 20 ms, for one gain; --benchmark times the closed-loop
offline physics against the open loop.
"""

from __future__ import annotations

import math
import sys
import time

from caster_sim.physics.actuator import check_value
from caster_sim.physics.params import ParameterError, ParamSpec

from ._common import (PLOT_SUFFIXES, WORKERS, actuator_value, argument_type, case_arg, number,
                      output_file, print_json, refuse_unused)
from .run import real_time_factor

# Where the occurrence speed comes from: the ROS bench with swivel_damper_node in the
# simulator's loop, or the offline closed-loop physics (OCCURRENCE_SOURCES).
SOURCE_BENCH, SOURCE_OFFLINE = 'bench', 'offline'
DEFAULT_GAINS = [0.0, 0.005, 0.01]   # N m s/rad
SPEEDS = (0.05, 15.0, 40)        # geometric grid of the occurrence search [m/s]
_RESOLUTION = ParamSpec('m/s', 'resolution of the occurrence speed', 0.001, 1.0)
_BENCH_S = ParamSpec('s', 'simulated time per benchmark run', 1.0, 600.0)
ROUNDS = 7                       # rounds of the benchmark; the median wall time is shown


def gain_list(text: str) -> list[float]:
    """'0,0.01,0.05' -> the velocity-feedback gains [N m s/rad], at least one."""
    items = [g.strip() for g in text.split(',')]
    if not any(items):
        raise ParameterError(f'gains={text!r} names no gain; give G1,G2,... in N m s/rad')
    if not all(items):
        raise ParameterError(f'gains={text!r}: an empty entry in the list')
    gains = [check_value('gain', g) for g in items]
    if len(set(gains)) != len(gains):
        raise ParameterError(f'gains={text!r}: a gain is given twice')
    return gains


def add_damper_arguments(p, prefix: str = '') -> None:
    """--{prefix}yaw-gain, --{prefix}limit, --{prefix}bandwidth, --{prefix}delay."""
    p.add_argument(f'--{prefix}yaw-gain', type=actuator_value('yaw_gain'), default=0.0,
                   metavar='K', help='PD on the yaw angle: proportional gain [N m/rad] (0)')
    p.add_argument(f'--{prefix}limit', type=actuator_value('torque_limit_nm'),
                   default=math.inf, metavar='NM', help='actuator torque limit [N m] (inf)')
    p.add_argument(f'--{prefix}bandwidth', type=actuator_value('bandwidth_hz'),
                   default=math.inf, metavar='HZ',
                   help='first-order bandwidth of the actuator [Hz] (inf: no lag)')
    p.add_argument(f'--{prefix}delay', type=actuator_value('delay_s'), default=0.0,
                   metavar='S', help='pure loop delay [s], 0 to 0.1 (0)')


def damper_of(args, gain: float, prefix: str = ''):
    """(DamperGains, Actuator) from the options of :func:`add_damper_arguments`."""
    from caster_sim.physics.actuator import Actuator, DamperGains
    a = vars(args)
    key = prefix.replace('-', '_')
    return (DamperGains(gain=gain, yaw_gain=a[f'{key}yaw_gain']),
            Actuator(torque_limit_nm=a[f'{key}limit'], bandwidth_hz=a[f'{key}bandwidth'],
                     delay_s=a[f'{key}delay']))


def register(sub) -> None:
    """Add ``caster-bench damper`` to the sub-command parsers."""
    p = sub.add_parser('damper', help='swivel damper: occurrence and critical speed per gain',
                       description=__doc__.split('\n\n')[1].replace('\n', ' '))
    p.add_argument('--case', type=argument_type(case_arg), default=1,
                   help='Table II case, 1 to 7 (1)')
    p.add_argument('--gains', type=argument_type(gain_list), default=None,
                   metavar='G1,G2,...',
                   help='velocity-feedback gains [N m s/rad], 0 to 100 (0,0.005,0.01; '
                        '--delay-study and --benchmark: 0.01)')
    add_damper_arguments(p)
    p.add_argument('--resolution', type=number('resolution', _RESOLUTION), default=0.01,
                   help='the occurrence speed is bisected to this [m/s] (0.01)')
    p.add_argument('--offline', action='store_true',
                   help='the occurrence speed from the offline closed-loop physics (the same '
                        'ten-second criterion, 40 speeds from 0.05 to 15 m/s bisected) instead '
                        'of the bench')
    p.add_argument('--real-time-factor', type=real_time_factor, default=3.0,
                   help='pace of the bench (3)')
    p.add_argument('--workers', type=number('workers', WORKERS, whole=True), default=1,
                   help='--offline: local worker processes of the occurrence search (1)')
    p.add_argument('--quiet', action='store_true', help='no progress on stderr')
    p.add_argument('--delay-study', action='store_true',
                   help='instead: the critical speed against the loop delay, 0 to 20 ms, for '
                        'the first gain of --gains')
    p.add_argument('--plot', type=output_file(suffixes=PLOT_SUFFIXES), default=None,
                   metavar='FILE', help='--delay-study: plot to this new file (.png/.pdf/'
                                        '.svg; an existing file is never overwritten)')
    p.add_argument('--benchmark', '--bench', dest='bench', type=number('benchmark', _BENCH_S),
                   default=None, nargs='?',
                   const=12.0, metavar='SECONDS',
                   help='instead: real-time factor of the closed-loop offline physics against '
                        'the open loop, side by side (12 s runs)')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(func=run)


def _check_options(args) -> None:
    """Refuse an option the chosen study does not use (it would be ignored)."""
    if args.plot is not None and not args.delay_study:
        raise ParameterError('--plot is the plot of --delay-study; give both or neither')
    modes = [m for m, on in (('--delay-study', args.delay_study),
                             ('--benchmark', args.bench is not None),
                             ('--offline', args.offline)) if on]
    if len(modes) > 1:
        raise ParameterError(f'{" and ".join(modes)}: give one ({modes[0]} does not use '
                             f'{modes[1]})')
    if args.delay_study or args.bench is not None:
        mode = '--delay-study' if args.delay_study else '--benchmark'
        refuse_unused(args, ('resolution', 'workers', 'real_time_factor', 'quiet'),
                      f'by {mode} (only by the occurrence search)')
        if args.gains is not None and len(args.gains) > 1:
            raise ParameterError(f'{mode} takes one gain, --gains gives {len(args.gains)}')
    elif args.offline:
        refuse_unused(args, ('real_time_factor',), 'by --offline (only on the bench)')
    else:
        refuse_unused(args, ('workers',), 'on the bench (only by --offline)')


def run(args) -> int:
    """Run ``caster-bench damper``; return the exit status."""
    from caster_sim.physics.params import CasterParams
    params = CasterParams.from_case(args.case)
    _check_options(args)
    if args.gains is None:
        args.gains = DEFAULT_GAINS if args.bench is None and not args.delay_study else [0.01]
    if args.bench is not None:
        return _run_bench(args, params)
    if args.delay_study:
        return _run_delay_study(args, params)
    source = SOURCE_OFFLINE if args.offline else SOURCE_BENCH
    log = (lambda s: print(s, file=sys.stderr)) if not args.quiet else (lambda s: None)
    rows = []
    for g in args.gains:
        log(f'gain {g:g} N m s/rad: occurrence speed from the '
            + ('offline closed-loop physics' if args.offline else 'bench'))
        rows.append(damper_row(args.case, *damper_of(args, g), resolution=args.resolution,
                               workers=args.workers, source=source,
                               real_time_factor=args.real_time_factor, log=log))
    if args.json:
        print_json(rows)
        return 0
    print(f'case {args.case}, actuator: limit {args.limit:g} N m, bandwidth '
          f'{args.bandwidth:g} Hz, delay {1e3 * args.delay:g} ms; yaw gain '
          f'{args.yaw_gain:g} N m/rad')
    print(f"{'gain':>8} {'v_occ':>8} {'v_crit':>8} {'f_crit':>7} {'T_peak':>9} "
          f"{'P_peak':>8} {'P_mean':>8}  at")
    for r in rows:
        print(f"{r['gain']:>8g} {_fmt(r['occurrence_speed_mps'])} "
              f"{_fmt(r['critical_speed_mps'])} {_fmt(r['critical_frequency_hz'], 7, '.2f')} "
              f"{_fmt(r['peak_torque_nm'], 9, '.5f')} {_fmt(r['peak_power_w'], 8, '.4f')} "
              f"{_fmt(r['mean_power_w'], 8, '.4f')}  {_fmt(r['torque_at_speed_mps'], 0)}"
              + (' (shimmies offline)' if r['torque_run_shimmies'] else ''))
    where = ('the OFFLINE closed-loop physics (continuous controller)' if args.offline else
             'the bench: swivel_damper_node in the loop of sim_node at 1 kHz control, each '
             "period waiting for its command (no loop delay), the detector's verdict")
    print('gain [N m s/rad]; speeds [m/s]; v_occ: lowest speed at which the vibration after '
          f'the 20 N hit continues > 10 s, measured on {where}; v_crit: linear critical speed '
          'of the closed loop (continuous controller); T_peak [N m], P_peak and P_mean [W] '
          '(|T theta_dot|): the offline 12 s run with the hit at the highest speed found not '
          'to shimmy ("at"), what the actuator delivers')
    return 0


def _fmt(x, width=8, spec='.3f'):
    return f"{'-' if x is None else format(x, spec):>{width}}"


def _finite(x):
    return None if x is None or not math.isfinite(x) else float(x)


def occurrence_offline(case: int, gains, actuator, resolution: float = 0.01,
                       workers: int = 1, **_) -> tuple[float | None, float | None]:
    """(occurrence speed, highest speed found not to shimmy) [m/s] of the closed loop.

    The chart's search (:func:`caster_bench.chart.chart.compute_chart`): the ten-second
    criterion after the pendulum's 20 N hit on a geometric grid of 40 speeds from 0.05 to
    15 m/s, bisected to ``resolution``, every run with the damper in the loop.
    """
    from caster_bench.chart.chart import compute_chart
    from caster_bench.chart.designs import build_grid
    from caster_bench.chart.sweep import ProcessExecutor, SerialExecutor, SweepEngine
    from caster_sim.physics.params import CasterParams
    import numpy as np
    params = CasterParams.from_case(case)
    speeds = [float(v) for v in np.geomspace(*SPEEDS)]
    grid = build_grid([params.eccentric_length], speeds)
    if grid.designs[0].params != params:
        raise ParameterError('the design grid does not reproduce the case (internal)')
    executor = SerialExecutor() if workers == 1 else ProcessExecutor(workers)
    engine = SweepEngine(executor)
    try:
        row = compute_chart(grid, engine, resolution=resolution, persistence=False,
                            gains=gains, actuator=actuator).designs[0]
    finally:
        engine.close()
    return row['occurrence_speed_mps'], row['no_shimmy_below_mps']


def occurrence_bench(case: int, gains, actuator, resolution: float = 0.01,
                     real_time_factor: float = 3.0, log=print, **_):
    """(occurrence speed, highest speed found not to shimmy) [m/s] measured on the bench.

    The experiment of `caster-bench occurrence --damper` (the roller stepped up, the
    pendulum's hit, the detector's verdict, bisection) with the actuator given and no loop
    delay of the simulator's own (``loop_delay_s`` 0: each 1 ms control period waits for the
    command of its own start), so that the loop is the offline one's with the actuator's
    delay, plus the half period of the zero-order hold; no bag.
    """
    from caster_bench.experiment.occurrence_speed import DEFAULT_SPEEDS, run_case
    import tempfile
    from pathlib import Path
    damper = {'gain': gains.gain, 'yaw_gain': gains.yaw_gain,
              'torque_limit_nm': actuator.torque_limit_nm}
    loop = {'loop_delay_s': 0.0, 'torque_limit_nm': actuator.torque_limit_nm,
            'bandwidth_hz': actuator.bandwidth_hz, 'delay_s': actuator.delay_s}
    with tempfile.TemporaryDirectory(prefix='caster-damper-') as logs:
        r = run_case(case, DEFAULT_SPEEDS, resolution, Path(logs), real_time_factor,
                     record=False, log=log, damper=damper, loop=loop)
    return r.occurrence_speed_mps, r.no_shimmy_below_mps


# Where the occurrence speed comes from: a callable (case, gains, actuator, resolution,
# workers=, real_time_factor=, log=) -> (occurrence speed, highest speed without shimmy).
OCCURRENCE_SOURCES = {SOURCE_BENCH: occurrence_bench, SOURCE_OFFLINE: occurrence_offline}


def damper_row(case: int, gains, actuator, resolution: float = 0.01, workers: int = 1,
               source: str = SOURCE_OFFLINE, **kw) -> dict:
    """One gain's line of `caster-bench damper` as a JSON-ready dict (module doc)."""
    from caster_sim.physics import shimmy
    from caster_sim.physics.closed_loop import loop_critical_speed
    from caster_sim.physics.inputs import HalfSinePulse
    from caster_sim.physics.params import CasterParams
    from caster_sim.physics.simulate import simulate
    import numpy as np
    params = CasterParams.from_case(case)
    occ, below = OCCURRENCE_SOURCES[source](case, gains, actuator, resolution,
                                            workers=workers, **kw)
    hopf = loop_critical_speed(params, gains, actuator)
    # what the actuator delivers where the damper still holds: the hit's run at the highest
    # speed found without shimmy (the top of the range if it never shimmies)
    at = below if occ is not None else SPEEDS[1]
    peak = p_peak = p_mean = shimmies = None
    if at is not None:
        traj = simulate(params, at, gains=gains, actuator=actuator)
        power = np.abs(traj.torque * traj.theta_dot)
        peak, p_peak, p_mean = (float(np.max(np.abs(traj.torque))), float(power.max()),
                                float(power.mean()))
        verdict = shimmy.judge(traj.t, traj.a_lateral, HalfSinePulse().t_start)
        shimmies = None if verdict is None else bool(verdict.shimmy)
    return {'gain': gains.gain, 'yaw_gain': gains.yaw_gain, 'delay_s': actuator.delay_s,
            'torque_limit_nm': _finite(actuator.torque_limit_nm),
            'bandwidth_hz': _finite(actuator.bandwidth_hz),
            'occurrence_speed_mps': occ, 'occurrence_source': source,
            'critical_speed_mps': None if hopf is None else float(hopf.speed),
            'critical_frequency_hz': None if hopf is None else float(hopf.frequency_hz),
            'peak_torque_nm': peak, 'peak_power_w': p_peak, 'mean_power_w': p_mean,
            'torque_at_speed_mps': at, 'torque_run_shimmies': shimmies}


def _run_delay_study(args, params) -> int:
    from caster_sim.physics.closed_loop import delay_study
    from caster_sim.physics.stability import critical_speed
    gains, actuator = damper_of(args, args.gains[0])
    study = delay_study(params, gains, actuator)
    open_loop = critical_speed(params)
    rows = [{'delay_s': d.delay_s,
             'critical_speed_mps': None if d.hopf is None else float(d.hopf.speed),
             'critical_frequency_hz': None if d.hopf is None else float(d.hopf.frequency_hz)}
            for d in study]
    out = {'case': args.case, 'gain': gains.gain, 'yaw_gain': gains.yaw_gain,
           'torque_limit_nm': _finite(actuator.torque_limit_nm),
           'bandwidth_hz': _finite(actuator.bandwidth_hz),
           'open_loop_critical_speed_mps': None if open_loop is None else open_loop.speed,
           'points': rows}
    if args.plot is not None:
        out['plot'] = str(_plot_delay_study(out, args.plot))
    if args.json:
        print_json(out)
        return 0
    print(f'case {args.case}, gain {gains.gain:g} N m s/rad, yaw gain {gains.yaw_gain:g} '
          f'N m/rad, bandwidth {actuator.bandwidth_hz:g} Hz; open loop: critical speed '
          f"{_fmt(out['open_loop_critical_speed_mps'], 0)} m/s")
    print(f"{'delay [ms]':>10} {'v_crit [m/s]':>13} {'f [Hz]':>7}")
    for r in rows:
        print(f"{1e3 * r['delay_s']:>10.1f} {_fmt(r['critical_speed_mps'], 13)} "
              f"{_fmt(r['critical_frequency_hz'], 7, '.2f')}")
    if args.plot is not None:
        print(f"  plot: {out['plot']}")
    return 0


def _plot_delay_study(out: dict, path):
    from ..figures import plt, save_figure
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    d = [1e3 * r['delay_s'] for r in out['points']]
    v = [math.nan if r['critical_speed_mps'] is None else r['critical_speed_mps']
         for r in out['points']]
    ax.plot(d, v, 'o-', label=f"damper, gain {out['gain']:g} N m s/rad")
    if out['open_loop_critical_speed_mps'] is not None:
        ax.axhline(out['open_loop_critical_speed_mps'], color='k', ls='--',
                   label='no damper')
    ax.set_xlabel('loop delay [ms]')
    ax.set_ylabel('linear critical speed [m/s]')
    ax.set_title(f"case {out['case']}: critical speed against the loop delay")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return save_figure(fig, path)


def _run_bench(args, params) -> int:
    """Run open against closed loop side by side on the same physics; return the exit status.

    The open loop has c_A + g, which is what the ideal damper of gain g [N m s/rad] is; the
    actuator's lag and the loop delay change it little.
    """
    from caster_sim.physics.actuator import Actuator
    from caster_sim.physics.simulate import simulate
    duration = args.bench
    gain = args.gains[0]                # one gain, checked with the options
    if not gain > 0.0:
        raise ParameterError('--benchmark times the damper against the open loop: its gain '
                             'must be > 0 (0 is the open loop itself)')
    gains, actuator = damper_of(args, gain)
    variants = [(f'open loop, c_A + {gain:g}', params.replace(c_A=params.c_A + gain), None,
                 None),
                (f'ideal damper g={gain:g}', params, gains, Actuator()),
                ('+ lag 50 Hz', params, gains, Actuator(bandwidth_hz=50.0)),
                ('+ delay 5 ms', params, gains, Actuator(delay_s=0.005)),
                ('+ delay 5 ms, lag 50 Hz', params, gains,
                 Actuator(bandwidth_hz=50.0, delay_s=0.005))]
    if (actuator.delay_s, actuator.bandwidth_hz, actuator.torque_limit_nm) != (
            0.0, math.inf, math.inf):
        variants.append(('as given', params, gains, actuator))
    speeds = (1.0, 2.0, 4.0, 8.0)
    for _, p, g, a in variants:         # compile outside the timing
        simulate(p, 1.0, duration=0.1, gains=g, actuator=a)
    walls = [[] for _ in variants]
    for _ in range(ROUNDS):             # interleaved, so a change of the load hits all
        for i, (_, p, g, a) in enumerate(variants):
            t0 = time.perf_counter()
            for v in speeds:
                simulate(p, v, duration=duration, gains=g, actuator=a)
            walls[i].append(time.perf_counter() - t0)
    figures = []
    for (name, *_), w in zip(variants, walls):
        wall = sorted(w)[len(w) // 2]
        figures.append({'loop': name, 'simulated_s': duration * len(speeds), 'wall_s': wall,
                        'rtf': duration * len(speeds) / wall})
    base = figures[0]['rtf']
    for f in figures:
        f['open_loop_rtf_over_this'] = base / f['rtf']
    if args.json:
        print_json({'case': args.case, 'speeds_mps': list(speeds), 'runs': figures})
        return 0
    print(f'case {args.case}: {len(speeds)} runs of {duration:g} s with the hit at '
          f'{", ".join(f"{v:g}" for v in speeds)} m/s per loop; median wall time of '
          f'{ROUNDS} interleaved rounds')
    print(f"{'loop':<26} {'wall [s]':>9} {'rtf':>8} {'open / this':>12}")
    for f in figures:
        print(f"{f['loop']:<26} {f['wall_s']:>9.3f} {f['rtf']:>8.0f} "
              f"{f['open_loop_rtf_over_this']:>12.2f}")
    return 0
