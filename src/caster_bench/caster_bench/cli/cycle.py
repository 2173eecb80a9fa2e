"""`caster-bench cycle`: whether a stable limit cycle (persistent shimmy) exists at one speed."""

from __future__ import annotations

from caster_sim.physics.cycle import (DEPARTED, IRREGULAR, NEAR_RAD, STABLE, START_SLIP_RAD,
                                      find_cycle)
from caster_sim.physics.params import SPEED_SPEC

from ._common import add_case, add_set, number, params_for, parse_set, print_json


def register(sub) -> None:
    """Add ``caster-bench cycle`` to the sub-command parsers."""
    p = sub.add_parser('cycle', help='persistence: the stable limit cycle at one speed',
                       description='Shoot from a developed shimmy on the Poincare section '
                       'y_A = 0 (caster_sim.physics.cycle): a stable limit cycle (shimmy '
                       'that persists, with its amplitude, frequency and largest Floquet '
                       'multiplier), none (the shimmy decays to straight running), irregular '
                       '(a bounded shimmy that neither decays nor settles: persists), '
                       f'departed (the orbit leaves |theta| <= {NEAR_RAD:g} rad, the '
                       'neighbourhood of straight running: no shimmy persists about it) or '
                       f"undecided. The start's slip angle is at most {START_SLIP_RAD:g} "
                       "rad. This is persistence, not the paper's occurrence speed "
                       '(`caster-bench simulate`: the ten-second criterion after a hit).')
    add_case(p, required=True)
    p.add_argument('--speed', type=number('speed', SPEED_SPEC), required=True,
                   help=f'roller speed [m/s], {SPEED_SPEC.range_text()}')
    add_set(p)
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``caster-bench cycle``; return the exit status."""
    speed = args.speed
    c = find_cycle(params_for(args.case, parse_set(args.set)), speed)
    stable = c.kind == STABLE
    result = {'case': args.case, 'speed_mps': speed, 'cycle': c.kind,
              'amplitude_mps2': c.amplitude_mps2, 'frequency_hz': c.frequency_hz,
              'floquet_max': c.floquet_max if stable else None,
              'decay_time_s': c.decay_time_s, 'theta_max_rad': c.theta_max_rad}
    if args.json:
        print_json(result)
    elif stable:
        print(f'case {args.case}, v = {speed:g} m/s: stable limit cycle (shimmy persists): '
              f'amplitude {c.amplitude_mps2:.3f} m/s^2, frequency {c.frequency_hz:.3f} Hz, '
              f'largest Floquet multiplier {c.floquet_max:.4f}')
    elif c.kind == 'none':
        print(f'case {args.case}, v = {speed:g} m/s: no limit cycle: a developed shimmy '
              f'decays to straight running (envelope below 0.01 m/s^2 at '
              f't = {c.decay_time_s:.2f} s)')
    elif c.kind == DEPARTED:
        print(f'case {args.case}, v = {speed:g} m/s: departed: the caster swung out of the '
              f'neighbourhood of straight running (|theta| up to {c.theta_max_rad:.2f} rad, '
              f'beyond {NEAR_RAD:g} rad): no shimmy about straight running persists')
    elif c.kind == IRREGULAR:
        f = '-' if c.frequency_hz is None else f'{c.frequency_hz:.2f} Hz'
        print(f'case {args.case}, v = {speed:g} m/s: shimmy persists but is not periodic '
              f'(after {c.simulated_s:.0f} s neither decayed nor settled): amplitude '
              f'{c.amplitude_mps2:.3f} m/s^2, mean frequency {f} over the last second')
    else:
        print(f'case {args.case}, v = {speed:g} m/s: undecided: neither a stable cycle nor '
              f'a decay within {c.simulated_s:.0f} s of simulated time')
    return 0
