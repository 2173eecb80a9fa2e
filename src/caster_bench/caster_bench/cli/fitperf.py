"""`caster-bench fitperf`: how long identification and calibration take on this machine.

Times, on 12 s records made by the models (no ROS): `identify`'s two methods on a free
swing of the swivel rig (0.05 m/s^2 of accelerometer noise), and `calibrate --fit
K_Ay,mu_S` from Table III on a case 1 shimmy at 2 m/s written to and read from a CSV
(K_Ay and mu_S off by -18 % and +15 %). Side by side, the baseline: one run of the model
each fit is made of (a 12 s swing, a 12 s shimmy), so the figures read as "model runs per
fit" as well as seconds. Targets: identify under 2 s, calibrate under 30 s.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time

import numpy as np

from caster_sim.physics.params import ParamSpec

from ._common import number, print_json

_REPEATS = ParamSpec('1', 'timed repeats', 1, 100)

RECORD_S = 12.0
TARGETS_S = {'identify': 2.0, 'calibrate': 30.0}


def register(sub) -> None:
    """Add ``caster-bench fitperf`` to the sub-command parsers."""
    p = sub.add_parser('fitperf', help='benchmark identify and calibrate (12 s records)',
                       description=__doc__.split('\n\n', 1)[1])
    p.add_argument('--repeats', type=number('repeats', _REPEATS, whole=True), default=3,
                   help='timed repeats (3); the median')
    p.add_argument('--json', action='store_true', help='print the figures as JSON')
    p.set_defaults(func=run)


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def run(args) -> int:
    """Run ``caster-bench fitperf``; return the exit status."""
    from caster_sim.physics.params import CasterParams
    from caster_sim.physics.simulate import simulate
    from caster_sim.physics.swivel_rig import RigParams, simulate_rig

    from ..identify.calibrate import calibrate, target
    from ..identify.records import Swing, read_csv, write_csv
    from ..identify.swivel import identify

    rig = RigParams(c_A=0.0095, mu_theta=0.0021)
    tr = simulate_rig(rig, RECORD_S, t_release=1.0)
    acc = tr.accel + 0.05 * np.random.default_rng(0).standard_normal(tr.accel.shape)
    swing = Swing(tr.t, acc, np.zeros_like(acc), None, 'fitperf')
    start = CasterParams.from_case(1)
    true = start.replace(K_Ay=32400.0 * 0.82, mu_S=0.34 * 1.15)
    shimmy = simulate(true, 2.0, RECORD_S)
    with tempfile.TemporaryDirectory() as tmp:
        csv = os.path.join(tmp, 'shimmy.csv')
        write_csv(csv, shimmy.t, shimmy.a_lateral)
        identify(swing, RigParams())                  # load the compiled code once
        results = {}

        def fit_identify():
            results['identify'] = identify(swing, RigParams())[0]

        def fit_calibrate():
            t, a = read_csv(csv)
            results['calibrate'] = calibrate(target(t, a, csv), start, 2.0, ['K_Ay', 'mu_S'])
        out = {'identify_s': _median_time(fit_identify, args.repeats),
               'calibrate_s': _median_time(fit_calibrate, args.repeats),
               'baseline_swing_run_s': _median_time(
                   lambda: simulate_rig(rig, RECORD_S, t_release=1.0), 5 * args.repeats),
               'baseline_shimmy_run_s': _median_time(
                   lambda: simulate(true, 2.0, RECORD_S), 5 * args.repeats)}
    out['identify_runs_equivalent'] = out['identify_s'] / out['baseline_swing_run_s']
    out['calibrate_runs_equivalent'] = out['calibrate_s'] / out['baseline_shimmy_run_s']
    out['calibrate_model_runs'] = results['calibrate'].evaluations
    out['targets_s'] = TARGETS_S
    out['targets_met'] = (out['identify_s'] < TARGETS_S['identify']
                          and out['calibrate_s'] < TARGETS_S['calibrate'])
    out['identify_rel_error'] = {
        'c_A': results['identify'].c_A / rig.c_A - 1.0,
        'mu_theta': results['identify'].mu_theta / rig.mu_theta - 1.0}
    out['calibrate_rel_error'] = {n: results['calibrate'].fitted[n] / getattr(true, n) - 1.0
                                  for n in ('K_Ay', 'mu_S')}
    out['load_average'] = os.getloadavg()[0]
    out['repeats'] = args.repeats
    if args.json:
        print_json(out)
        return 0
    print(f'identify  (12 s swing):  {out["identify_s"]:.3f} s = '
          f'{out["identify_runs_equivalent"]:.0f} runs of the rig model '
          f'({out["baseline_swing_run_s"] * 1e3:.2f} ms each); target < 2 s')
    print(f'calibrate (12 s shimmy): {out["calibrate_s"]:.3f} s = '
          f'{out["calibrate_runs_equivalent"]:.0f} runs of the caster model '
          f'({out["baseline_shimmy_run_s"] * 1e3:.1f} ms each, {out["calibrate_model_runs"]} '
          'used); target < 30 s')
    print(f'targets met: {out["targets_met"]} (load average {out["load_average"]:.1f}, '
          f'median of {args.repeats})')
    return 0
