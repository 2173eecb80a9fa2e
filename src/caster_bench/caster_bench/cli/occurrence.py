"""`caster-bench occurrence`: the paper's occurrence-speed experiment on the ROS bench."""

from __future__ import annotations

import sys

from caster_sim.physics.params import SPEED_SPEC, ParameterError

from ._common import (actuator_value, add_case, argument_type, cases_arg, number, output_dir,
                      print_json, to_float)


def register(sub) -> None:
    """Add ``caster-bench occurrence`` to the sub-command parsers."""
    from caster_bench.experiment.occurrence_speed import _RES, DEFAULT_SPEEDS, RESOLUTION_MPS
    from .run import real_time_factor
    p = sub.add_parser('occurrence', help='occurrence speed of shimmy, measured on the ROS bench',
                       description='Start the bench (nodes on DDS), step the treadmill through '
                       'speeds, hit the caster at each once the roller has settled, and refine '
                       'the lowest speed with shimmy by bisection. One bag per case.')
    add_case(p, allow_all=True, default=1)
    p.add_argument('--speeds', default=DEFAULT_SPEEDS, type=argument_type(_speeds),
                   metavar='V1,V2,...',
                   help='increasing roller speeds to step through [m/s] (default 0.25 to 8 '
                        f'in steps of 0.25: {len(DEFAULT_SPEEDS)} speeds)')
    p.add_argument('--resolution', type=number('resolution', _RES), default=RESOLUTION_MPS,
                   help=f'resolution of the refined occurrence speed [m/s], '
                        f'{_RES.range_text()} ({RESOLUTION_MPS})')
    p.add_argument('--real-time-factor', type=real_time_factor, default=3.0,
                   help='pace of the simulation (default 3: ten simulated seconds in 3.3 s)')
    p.add_argument('--out', default='out/occurrence', type=output_dir,
                   help='directory of bags, data and plots (occurrence.json, .csv and the '
                        'plots of an earlier run there are replaced; bags get new names)')
    p.add_argument('--no-record', action='store_true', help='do not record bags')
    p.add_argument('--damper', type=actuator_value('gain'), default=None, metavar='G',
                   help='the swivel damper on the bench (swivel_damper_node, gain G [N m s/rad], '
                        '0 to 100): the occurrence speed of the closed loop')
    p.add_argument('--yaw-gain', type=actuator_value('yaw_gain'), default=None, metavar='K',
                   help="with --damper: the damper's gain on the yaw angle [N m/rad] (0)")
    p.add_argument('--loop-delay', type=actuator_value('loop_delay_s'), default=None,
                   metavar='S', help="with --damper: the simulator's declared loop delay "
                   '[s], 0 to 0.05 (0.001: one Imu sample)')
    p.add_argument('--json', action='store_true',
                   help='print one JSON object per case (case, eccentric_length_m, '
                        'occurrence_speed_mps, critical_speed_mps, bag, damper)')
    p.set_defaults(func=run)


def _speeds(text: str) -> list[float]:
    from caster_bench.experiment.occurrence_speed import check_speeds
    limit = f'range {SPEED_SPEC.range_text()}'
    items = [x.strip() for x in text.split(',')]
    if len(items) > 1 and not all(items):
        raise ParameterError(f'speeds={text!r}: an empty entry in the list')
    return check_speeds([to_float('speed', x, limit) for x in items if x])


def run(args) -> int:
    """Run ``caster-bench occurrence``; return the exit status."""
    from caster_bench.experiment.occurrence_speed import check_outputs, run_case, write_outputs

    from caster_sim.physics.params import value_text
    cases = cases_arg(args.case)
    speeds, resolution, out = args.speeds, args.resolution, args.out
    for name in ('yaw_gain', 'loop_delay'):
        value = getattr(args, name)
        if value is not None and args.damper is None:
            raise ParameterError(f"--{name.replace('_', '-')} {value_text(value)} belongs to "
                                 "the damper's loop: give --damper G too")
    damper = None if args.damper is None else {
        'gain': args.damper, 'yaw_gain': args.yaw_gain or 0.0}
    loop = None if args.loop_delay is None else {'loop_delay_s': args.loop_delay}
    check_outputs(out)                  # a user's file there is refused before the bench runs
    log = (lambda s: print(s, file=sys.stderr, flush=True)) if args.json else print
    results = []
    for case in cases:
        r = run_case(case, speeds, resolution, out, args.real_time_factor,
                     record=not args.no_record, log=log, damper=damper, loop=loop)
        occ = r.occurrence_speed_mps
        log(f'case {case}: occurrence speed '
            + (f'{occ:.3f} m/s (no shimmy at {r.no_shimmy_below_mps:.3f} m/s)'
               if occ is not None and r.no_shimmy_below_mps is not None else
               f'{occ:.3f} m/s (the lowest speed tried)' if occ is not None else
               f'none up to {speeds[-1]:g} m/s')
            + ('; linear critical speed' + (' of the closed loop' if damper else '')
               + (f' {r.critical_speed_mps:.3f} m/s' if r.critical_speed_mps is not None
                  else ': none up to 15 m/s'))
            + (f'; bag {r.bag}' if r.bag else ''))
        results.append(r)
    files = write_outputs(results, out)
    if args.json:
        print_json([r.as_dict() for r in results])
    else:
        for k, v in files.items():
            print(f'  {k}: {v}')
    return 0
