"""`caster-bench simulate`: one offline run of the physics core with a pendulum hit."""

from __future__ import annotations

from caster_sim.physics.inputs import PULSE_SPECS
from caster_sim.physics.params import SPEED_SPEC, ParameterError, ParamSpec

from ._common import (PLOT_SUFFIXES, add_case, add_set, distinct_outputs, finite_or_none,
                      number, output_file, params_for, parse_set, print_json)

_DURATION = ParamSpec('s', 'simulated time', 0.0, 3600.0, low_open=True)
_THRESHOLD = ParamSpec('m/s^2', 'amplitude threshold', 0.0, 1.0e4, low_open=True)


def register(sub) -> None:
    """Add ``caster-bench simulate`` to the sub-command parsers."""
    p = sub.add_parser('simulate', help='one offline run with the default pendulum hit',
                       description='Simulate the caster on the treadmill (no ROS), hit it '
                       "with the pendulum and apply the paper's ten-second criterion.")
    add_case(p, required=True)
    p.add_argument('--speed', type=number('speed', SPEED_SPEC), required=True,
                   help=f'roller speed [m/s], {SPEED_SPEC.range_text()}')
    p.add_argument('--duration', type=number('duration', _DURATION), default=12.0,
                   help='simulated time [s] (12)')
    p.add_argument('--peak', type=number('peak', PULSE_SPECS['peak']), default=20.0,
                   help='pendulum peak force [N] (20)')
    p.add_argument('--pulse-duration', type=number('pulse_duration', PULSE_SPECS['duration']),
                   default=0.010, help='half-sine pulse length [s] (0.010)')
    p.add_argument('--hit-time', type=number('hit_time', PULSE_SPECS['t_start']), default=0.5,
                   help='time of the hit [s] (0.5)')
    p.add_argument('--threshold', type=number('threshold', _THRESHOLD), default=None,
                   help='amplitude below which the vibration is over [m/s^2] (default: the '
                        "detector's, 1.0)")
    add_set(p)
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.add_argument('--plot', metavar='FILE.png', type=output_file(suffixes=PLOT_SUFFIXES),
                   help='write lateral acceleration vs time (a new file: an existing one is '
                        'never overwritten)')
    p.add_argument('--csv', metavar='FILE', type=output_file(),
                   help='write time_s,accel_y_mps2 of every sample (the accelerometer at the '
                        'swivel axis; a new file: an existing one is never overwritten)')
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``caster-bench simulate``; return the exit status."""
    from caster_sim.physics import shimmy
    from caster_sim.physics.inputs import HalfSinePulse
    from caster_sim.physics.simulate import simulate

    speed, duration = args.speed, args.duration
    distinct_outputs(plot=args.plot, csv=args.csv)
    threshold = shimmy.THRESHOLD_MPS2 if args.threshold is None else args.threshold
    if not args.hit_time < duration:
        raise ParameterError(f'hit_time={args.hit_time:g} s is not inside the run: it must be '
                             f'below duration={duration:g} s')
    params = params_for(args.case, parse_set(args.set))
    pulse = HalfSinePulse(t_start=args.hit_time, peak=args.peak, duration=args.pulse_duration)
    traj = simulate(params, speed, duration, pulses=[pulse])
    a = traj.a_lateral
    last = traj.t > traj.t[-1] - 1.0
    verdict = shimmy.judge(traj.t, a, pulse.t_start, threshold=threshold)
    result = {
        'case': args.case,
        'speed_mps': speed,
        'shimmy': None if verdict is None else verdict.shimmy,
        'amplitude_mps2': shimmy.amplitude(a[last]),
        'frequency_hz': finite_or_none(shimmy.dominant_frequency(traj.t[last], a[last])),
        # the verdict on the run's clock, as every command gives it, and after the hit
        't_hit_s': pulse.t_start,
        'verdict_time_s': None if verdict is None else verdict.t_verdict,
        'verdict_after_hit_s': None if verdict is None else round(
            verdict.t_verdict - pulse.t_start, 9),
    }
    if args.plot:
        state = {None: 'no verdict (run too short)', True: 'shimmy', False: 'decayed'}
        from ..figures import plot_lateral_acceleration
        plot_lateral_acceleration(traj.t, a, args.plot,
                                  f'Case {args.case}, v = {speed:g} m/s (simulation)',
                                  t_hit=pulse.t_start, threshold=threshold,
                                  note=state[result['shimmy']],
                                  t_verdict=result['verdict_time_s'])
    if args.csv:
        from ..identify.records import write_csv
        write_csv(str(args.csv), traj.t, a)
        result['csv'] = str(args.csv.resolve())
    if args.json:
        print_json(result)
    else:
        after = ('' if verdict is None else f"t = {result['verdict_time_s']:.3f} s, "
                 f"{result['verdict_after_hit_s']:.3f} s after the hit at "
                 f't = {pulse.t_start:g} s')
        verdict_text = {None: 'no verdict: the run ends before ten seconds after the hit',
                        True: f'SHIMMY (vibration continued ten seconds after the hit: {after})',
                        False: f'no shimmy (decayed at {after})'}[result['shimmy']]
        print(f'case {args.case}, v = {speed:g} m/s: {verdict_text}')
        f = result['frequency_hz']
        print(f"  amplitude over the last second: {result['amplitude_mps2']:.3f} m/s^2, "
              f"frequency: {'-' if f is None else f'{f:.2f} Hz'}")
        if args.plot:
            print(f'  plot: {args.plot}')
        if args.csv:
            print(f'  csv: {args.csv}')
    return 0
