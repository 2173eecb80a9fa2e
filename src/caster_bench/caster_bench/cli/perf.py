"""`caster-bench perf`: speed and accuracy of the physics core against scipy, side by side.

For each Table II case at `--speed-factor` times its linear critical speed (a shimmying
run), one 12 s run with the default pendulum hit and 1 kHz output is timed on one core:

- ``rtf``: simulated seconds per wall second, median over the cases;
- ``speedup_vs_solve_ivp``: wall time of ``solve_ivp(method='Radau', rtol=1e-6)`` on the
  same equations and scenario over ours, median over the baseline cases;
- ``max_rel_error``: largest relative error of the amplitude and the frequency of the
  lateral acceleration over the last second against a tight ``solve_ivp`` solution;
- ``strong_friction``: the same run of case 4 with the strongest swivel friction of the
  range (N_W = W, mu_theta = 0.05), its rtf, and its error against the tight
  ``solve_ivp`` solution: the verdict, and the largest difference of the lateral
  acceleration over the second after the hit relative to its peak.

Both scipy solutions integrate the model one smooth branch at a time (rolling or sliding,
the swivel slipping or sticking), each ending on a terminal event
(:mod:`caster_sim.physics.scipy_solver`).
"""

from __future__ import annotations

import statistics

import numba
import numpy as np
import scipy

from caster_sim.physics import shimmy
from caster_sim.physics.params import SPEED_MAX_MPS, CasterParams, ParamSpec
from caster_sim.physics.scipy_solver import solve_with_scipy
from caster_sim.physics.simulate import H_MAX_DEFAULT, simulate
from caster_sim.physics.stability import critical_speed

from ..perf.machine import machine
from ..perf.timing import best_of
from ._common import argument_type, case_list, number, print_json

DURATION_S = 12.0
REFERENCE = {'method': 'Radau', 'rtol': 1e-10, 'max_step': 1e-3}
BASELINE = {'method': 'Radau', 'rtol': 1e-6}
# 0.1 x the lowest critical speed (case 1, 0.69 m/s) stays above the model's 0.05 m/s; the
# speed is capped at its 15 m/s.
_SPEED_FACTOR = ParamSpec('1', 'multiple of the critical speed', 0.1, 20.0)
_REPEATS = ParamSpec('1', 'timed repeats', 1, 1000)
STRONG_FRICTION = {'case': 4, 'l_N': 1.0, 'mu_theta': 0.05}


def register(sub) -> None:
    """Add ``caster-bench perf`` to the sub-command parsers."""
    p = sub.add_parser('perf', help='benchmark the physics core against scipy solve_ivp',
                       description=__doc__.split('\n\n')[0])
    p.add_argument('--cases', default='1,2,3,4,5,6,7', type=argument_type(case_list),
                   help='cases timed for rtf')
    p.add_argument('--baseline-cases', default='1,4,7', type=argument_type(case_list),
                   help='cases also run with solve_ivp (slow: about 10 s each for the '
                        'baseline and 20 s to 3 min for the tight reference)')
    p.add_argument('--speed-factor', type=number('speed_factor', _SPEED_FACTOR), default=1.5,
                   help="speed as a multiple of each case's critical speed (1.5); the speed "
                        "is capped at the model's 15 m/s")
    p.add_argument('--repeats', type=number('repeats', _REPEATS, whole=True), default=5,
                   help='timed repeats per case (5)')
    p.add_argument('--json', action='store_true', help='print the figures as JSON')
    p.set_defaults(func=run)


def _metrics(traj) -> tuple[float, float]:
    last = traj.t > traj.t[-1] - 1.0
    a = traj.a_lateral[last]
    return shimmy.amplitude(a), shimmy.dominant_frequency(traj.t[last], a)


def _strong_friction(speed_factor: float, repeats: int) -> dict:
    """Measure the rtf of one run with the strongest swivel friction and its error vs scipy."""
    f = STRONG_FRICTION
    v = min(speed_factor * critical_speed(CasterParams.from_case(f['case'])).speed,
            SPEED_MAX_MPS)
    params = CasterParams.from_case(f['case'], l_N=f['l_N'], mu_theta=f['mu_theta'])
    wall, traj = best_of(lambda: simulate(params, v, DURATION_S), repeats)
    ref = solve_with_scipy(params, v, DURATION_S, **REFERENCE)
    hit = (ref.t > 0.5) & (ref.t <= 1.5)
    peak = float(abs(ref.a_lateral[hit]).max())
    verdicts = [shimmy.judge(tr.t, tr.a_lateral, 0.5).shimmy for tr in (traj, ref)]
    return {**f, 'speed_mps': v, 'wall_s': wall, 'rtf': DURATION_S / wall,
            'shimmy': verdicts[0], 'reference_shimmy': verdicts[1],
            'hit_response_peak_mps2': peak,
            'hit_response_rel_error': float(abs(traj.a_lateral[hit] - ref.a_lateral[hit]).max())
            / peak}


def run(args) -> int:
    """Run ``caster-bench perf``; return the exit status."""
    cases, base_cases = args.cases, args.baseline_cases
    rows = {}
    simulate(CasterParams.from_case(1), 1.0, 0.1)  # compile (or load the cache) untimed
    for case in sorted(set(cases) | set(base_cases)):
        params = CasterParams.from_case(case)
        v = min(args.speed_factor * critical_speed(params).speed, SPEED_MAX_MPS)
        wall, traj = best_of(lambda: simulate(params, v, DURATION_S), args.repeats)
        amp, freq = _metrics(traj)
        rows[case] = {'case': case, 'speed_mps': v, 'wall_s': wall, 'rtf': DURATION_S / wall,
                      'amplitude_mps2': amp, 'frequency_hz': freq}
        if case in base_cases:
            wall_b, _ = best_of(lambda: solve_with_scipy(params, v, DURATION_S, **BASELINE), 1)
            ref = solve_with_scipy(params, v, DURATION_S, **REFERENCE)
            amp_r, freq_r = _metrics(ref)
            rows[case].update({
                'solve_ivp_wall_s': wall_b, 'speedup_vs_solve_ivp': wall_b / wall,
                'reference_amplitude_mps2': amp_r, 'reference_frequency_hz': freq_r,
                'rel_error_amplitude': abs(amp / amp_r - 1.0),
                'rel_error_frequency': abs(freq / freq_r - 1.0)})
        if not args.json:
            print(f"case {case}: v = {v:.3f} m/s, rtf {rows[case]['rtf']:.0f}", flush=True)
    result = {
        'rtf': statistics.median(rows[c]['rtf'] for c in cases),
        'speedup_vs_solve_ivp': statistics.median(
            rows[c]['speedup_vs_solve_ivp'] for c in base_cases),
        'max_rel_error': max(max(rows[c]['rel_error_amplitude'], rows[c]['rel_error_frequency'])
                             for c in base_cases),
        'targets': {'rtf': '>= 2000', 'speedup_vs_solve_ivp': '>= 100',
                    'max_rel_error': '< 0.005'},
        'scenario': {'duration_s': DURATION_S, 'output_rate_hz': 1000.0,
                     'h_max_s': H_MAX_DEFAULT, 'speed_factor': args.speed_factor,
                     'pulse': 'half-sine 20 N, 10 ms, t = 0.5 s', 'baseline': BASELINE,
                     'reference': REFERENCE},
        'machine': {**machine(), 'numpy': np.__version__, 'scipy': scipy.__version__,
                    'numba': numba.__version__},
        'cases': [rows[c] for c in sorted(rows)],
        'strong_friction': _strong_friction(args.speed_factor, max(1, args.repeats)),
    }
    if args.json:
        print_json(result)
    else:
        print(f"rtf {result['rtf']:.0f} (target >= 2000), speedup vs solve_ivp "
              f"{result['speedup_vs_solve_ivp']:.0f} (>= 100), max rel. error "
              f"{100 * result['max_rel_error']:.3f} % (< 0.5 %)")
        sf = result['strong_friction']
        print(f"strong friction (case {sf['case']}, l_N {sf['l_N']:g} m, mu_theta "
              f"{sf['mu_theta']:g}, {sf['speed_mps']:.3f} m/s): rtf {sf['rtf']:.0f}, "
              f"shimmy {sf['shimmy']} (reference: {sf['reference_shimmy']}), hit "
              f"response error {100 * sf['hit_response_rel_error']:.3f} % of its peak")
    return 0
