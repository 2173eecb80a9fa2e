"""`caster-bench stability`: the linear critical (Hopf) speed and frequency per case."""

from __future__ import annotations

from ._common import add_case, add_set, cases_arg, params_for, parse_set, print_json


def register(sub) -> None:
    """Add ``caster-bench stability`` to the sub-command parsers."""
    p = sub.add_parser('stability', help='linear critical speed and frequency of each case',
                       description='Linearise straight running (docs/model.md) and give, '
                       'per Table II case, the speed where it loses stability and the '
                       'frequency there.')
    add_case(p, allow_all=True)
    add_set(p)
    p.add_argument('--json', action='store_true', help='print a JSON list')
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``caster-bench stability``; return the exit status."""
    from caster_sim.physics.stability import critical_speed

    overrides = parse_set(args.set)
    rows = []
    for case in cases_arg(args.case):
        params = params_for(case, overrides)
        hopf = critical_speed(params)
        rows.append({'case': case, 'eccentric_length_m': params.eccentric_length,
                     'critical_speed_mps': None if hopf is None else hopf.speed,
                     'frequency_hz': None if hopf is None else hopf.frequency_hz})
    if args.json:
        print_json(rows)
    else:
        print(f"{'case':>4} {'e [m]':>7} {'v_crit [m/s]':>13} {'f [Hz]':>8}")
        for r in rows:
            v = 'stable' if r['critical_speed_mps'] is None else f"{r['critical_speed_mps']:.4f}"
            f = '-' if r['frequency_hz'] is None else f"{r['frequency_hz']:.2f}"
            print(f"{r['case']:>4} {r['eccentric_length_m']:>7.3f} {v:>13} {f:>8}")
    return 0
