"""`caster-bench calibrate`: fit the caster model to a recorded shimmy.

The record is a bench bag (lateral acceleration of /caster/imu) or a CSV with the columns
time_s,accel_y_mps2 from a real accelerometer at the swivel axis (`caster-bench simulate
--csv` writes one). The model starts from Table III (and Table II for --case, --set
overrides), runs at --speed with the bench's default hit, and the --fit parameters are
fitted so that the frequency, amplitude and waveform of its limit cycle match the last
--window seconds of the record. Prints the fitted values with 95 % intervals and the
mismatch before and after; --write-params writes them as a /**: parameter file.
"""

from __future__ import annotations

import argparse
import os

from caster_sim.physics.params import SPECS, SPEED_SPEC, ParameterError, ParamSpec

from ._common import (add_case, add_set, argument_type, distinct_outputs, input_file, number,
                      output_file, params_for, parse_set, print_json)

_WINDOW = ParamSpec('s', 'fitted window at the end of the record', 0.5, 600.0)


def register(sub) -> None:
    """Add ``caster-bench calibrate`` to the sub-command parsers."""
    p = sub.add_parser('calibrate', help='fit the caster model to a recorded shimmy',
                       description=__doc__.split('\n\n', 1)[1],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('record', metavar='BAG_OR_CSV', help='bench bag or CSV time_s,accel_y_mps2')
    add_case(p, required=True)
    p.add_argument('--speed', type=number('speed', SPEED_SPEC), required=True,
                   help='roller speed of the record [m/s]')
    p.add_argument('--fit', required=True, metavar='K_Ay,mu_S[,K,c_A]',
                   type=argument_type(fit_names),
                   help='comma-separated parameters to fit (any physical parameter)')
    p.add_argument('--params', metavar='FILE.yaml', type=input_file,
                   help="start values from a /**: parameter file (e.g. identify's c_A and "
                   'mu_theta); --set wins over it')
    add_set(p)
    p.add_argument('--topic', default='/caster/imu', metavar='T',
                   help='Imu topic of a bag (default /caster/imu)')
    p.add_argument('--window', type=number('window', _WINDOW), default=4.0, metavar='S',
                   help='seconds at the end of the record that are fitted (default 4)')
    p.add_argument('--write-params', metavar='FILE.yaml', type=output_file(),
                   help='write the fitted values as a /**: parameter file (never over an '
                   'existing file)')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(func=run)


def fit_names(text: str) -> list[str]:
    """'K_Ay,mu_S' -> the parameters to fit: known physical parameters, each once."""
    names = [n.strip() for n in text.split(',')]
    if not any(names) or not all(names):
        raise ParameterError(f'--fit {text!r}: give the parameters to fit as NAME1,NAME2 '
                             f'(known: {", ".join(SPECS)})')
    unknown = [n for n in names if n not in SPECS]
    if unknown:
        raise ParameterError(f'--fit {text!r}: unknown parameter {unknown[0]!r}; known: '
                             f'{", ".join(SPECS)}')
    if len(set(names)) != len(names):
        raise ParameterError(f'--fit {text!r}: a parameter is named twice')
    return names


def _params_file(path) -> dict[str, float]:
    """Read the physical parameters of a /**: parameter file, each checked."""
    if path is None:
        return {}
    from caster_sim.physics.design import read_params_file
    values = read_params_file(path)
    return {k: SPECS[k].check(k, v) for k, v in values.items() if k in SPECS}


def run(args) -> int:
    """Run ``caster-bench calibrate``; return the exit status."""
    from ..identify.calibrate import calibrate, target
    from ..identify.records import load_lateral, write_params

    speed, window, names = args.speed, args.window, args.fit      # checked while parsing
    distinct_outputs(write_params=args.write_params, record=args.record)
    start = params_for(args.case, {**_params_file(args.params), **parse_set(args.set)})
    notes: list[str] = []
    t, a = load_lateral(args.record, args.topic, notes)
    tgt = target(t, a, args.record, window)
    cal = calibrate(tgt, start, speed, names)
    cal.warnings[:0] = notes
    out = {'fitted': cal.fitted, 'ci95': cal.ci95, 'covariance': cal.covariance,
           'mismatch_before': cal.mismatch_before,
           'mismatch_after': cal.mismatch_after, 'warnings': cal.warnings,
           'start': cal.start, 'case': args.case,
           'speed_mps': speed, 'window_s': window, 'model_runs': cal.evaluations,
           'record': os.path.abspath(args.record)}
    if args.write_params:
        write_params(str(args.write_params), cal.fitted,
                     f'{", ".join(names)} calibrated to {out["record"]}\n'
                     f'by caster-bench calibrate (case {args.case}, {speed:g} m/s)')
        out['params_file'] = os.path.abspath(args.write_params)
    if args.json:
        print_json(out)
        return 0
    print(f'calibrated to {out["record"]} (case {args.case}, {speed:g} m/s, last '
          f'{window:g} s, {cal.evaluations} model runs)')
    for n, v in cal.fitted.items():
        lo, hi = cal.ci95[n]
        print(f'  {n} = {v:.6g}  95 % [{lo:.6g}, {hi:.6g}]  (start {cal.start[n]:.6g})')
    for label, m in (('before', cal.mismatch_before), ('after', cal.mismatch_after)):
        if m.get('frequency_rel') is None:
            print(f'  mismatch {label}: {m["note"]}')
        else:
            print(f'  mismatch {label}: frequency {100 * m["frequency_rel"]:+.3f} %, amplitude '
                  f'{100 * m["amplitude_rel"]:+.3f} %, waveform rms {m["waveform_rms"]:.4f}')
    for w in cal.warnings:
        print(f'  warning: {w}')
    if 'params_file' in out:
        print(f'  parameter file: {out["params_file"]}')
    return 0
