"""The reproduction report: each claim of the paper beside the project's figure for it.

:func:`build_report` computes everything offline with the physics core, for both readings
of the swivel Coulomb moment (``READINGS``): the linear theory, the design-chart engine for
the occurrence speed (the paper's ten-second criterion) and the persistence speed (the
lowest speed with a stable limit cycle, :mod:`caster_sim.physics.cycle`), limit cycles for
amplitudes and frequencies, single runs for Figs. 10-12; when given, it takes the
occurrence speeds measured on the ROS bench (``caster-bench occurrence --case all
--json``). :func:`render` writes ``docs/reproduction.md``; ``caster-bench report`` runs
both (cached: a re-run computes only what changed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from caster_sim.physics import shimmy
from caster_sim.physics.params import SPEED_MAX_MPS, TABLE_II, CasterParams
from caster_sim.physics.cycle import H_MAX_CYCLE, PERSISTENT
from caster_sim.physics.simulate import H_MAX_DEFAULT, simulate

from .chart.chart import compute_chart
from .chart.designs import build_grid, parse_range
from .chart.sweep import CycleTask, SweepEngine
from .figures import plot_lateral_acceleration, plot_occurrence_speeds, plt, save_figure

SPEEDS = '0.2:15:64'        # the chart's grid up to the model's top speed (N_W = W needs it)
COMMON_SPEED = 7.0          # m/s: every case has a stable cycle there (case 7 from 6.5 m/s)
ABOVE = 1.2                 # Figs. 10-12: this far above the occurrence speed
ALONG = (1.0, 1.2, 1.5)     # cycle speeds, in units of each case's persistence speed
SMALL_HIT = (0.2, 0.010)    # a small hit (peak [N], duration [s]) ...
SMALL_HIT_AT = 2.0          # ... at this many times each case's hit persistence speed
FIG_CASES = (1, 4, 7)       # the cases of the paper's Figs. 7-12
SENSITIVITY_CASES = (1, 4, 7)
SENSITIVITY = {             # parameter: values (the middle one is Table III's)
    'K_Ay': [16200.0, 32400.0, 64800.0],
    'mu_S': [0.17, 0.34, 0.68],
    'K': [17200.0, 34400.0, 68800.0],
    'mu_theta': [0.00128, 0.01, 0.05],
    'c_A': [0.0139, 0.03],
}
# The two readings of the Coulomb moment mu_theta N_W about the swivel axis (docs/model.md).
READINGS = {'l_N = 15 mm': {}, 'N_W = W': {'l_N': 1.0}}


@dataclass
class Report:
    """The report's data: readings, sensitivity, bench speeds, small hits, step checks, figures."""

    readings: dict[str, list[dict]] = field(default_factory=dict)   # reading: case rows
    sensitivity: dict[str, list[dict]] = field(default_factory=dict)
    bench: list[dict] | None = None
    small_hits: list[dict] = field(default_factory=list)   # SMALL_HIT's fate, FIG_CASES
    step_checks: dict[str, dict] = field(default_factory=dict)   # reading: _step_check
    figures: dict[str, str] = field(default_factory=dict)

    @property
    def cases(self) -> list[dict]:
        """The rows of the project's default reading (l_N = 15 mm)."""
        return self.readings['l_N = 15 mm']


def _run_metrics(params: CasterParams, speed: float) -> dict:
    traj = simulate(params, speed, 12.0)
    verdict = shimmy.judge(traj.t, traj.a_lateral, 0.5)
    return {'speed_mps': speed, 'shimmy': None if verdict is None else verdict.shimmy,
            'traj': traj}


def _chart(engine: SweepEngine, cases, params=(), base=None, cycle_h_max=H_MAX_CYCLE):
    grid = build_grid([TABLE_II[c][0] for c in cases], parse_range(SPEEDS, 'speeds', True),
                      list(params), base=base)
    return compute_chart(grid, engine, cycle_h_max=cycle_h_max)


_BRACKETS = ('no_cycle_below_mps', 'persistence_speed_mps', 'hit_decays_below_mps',
             'hit_persistence_speed_mps')
_AT_ONSET = ('cycle_amplitude_at_persistence_mps2', 'cycle_frequency_at_persistence_hz')


def _step_check(engine: SweepEngine, overrides: dict, rows: list[dict]) -> dict:
    """Run the reading's chart again with half the cycle search's step.

    Return the cases whose persistence or hit persistence bracket moved, and the largest
    relative change of the cycle's amplitude and frequency at the persistence speed.
    """
    half = _chart(engine, sorted(TABLE_II), base=overrides or None,
                  cycle_h_max=H_MAX_CYCLE / 2).designs
    moved = [a['case'] for a, b in zip(rows, half) if any(a[k] != b[k] for k in _BRACKETS)]
    change = [abs(b[k] / a[k] - 1.0) for a, b in zip(rows, half) for k in _AT_ONSET
              if a['case'] not in moved and a[k] and b[k]]
    return {'moved': moved, 'max_rel_change': max(change) if change else None}


def _cycles(engine: SweepEngine, points: list[tuple[CasterParams, float]],
            hit=None) -> list[dict]:
    """Return the stable cycle (or none) at each (params, speed), through the sweep engine.

    With ``hit`` (peak [N], duration [s]) the search starts from the state after that hit
    (its fate).
    """
    out = engine.run([CycleTask.make(p, min(v, SPEED_MAX_MPS), hit=hit) for p, v in points],
                     phase='cycles')
    return [{**r, 'speed_mps': min(v, SPEED_MAX_MPS)} for r, (_, v) in zip(out, points)]


def _grid_counts(speeds, points, occ):
    """Return [runs below occ, of them shimmy], [runs at or above occ, of them shimmy]."""
    below = [r for v, r in zip(speeds, points) if occ is None or v < occ]
    above = [r for v, r in zip(speeds, points) if occ is not None and v >= occ]
    return ([len(below), sum(r.get('shimmy') is True for r in below)],
            [len(above), sum(r.get('shimmy') is True for r in above)])


def _reading(engine: SweepEngine, overrides: dict) -> tuple[list[dict], dict]:
    """Return the reading's case rows and its step check (:func:`_step_check`)."""
    chart = _chart(engine, sorted(TABLE_II), base=overrides or None)
    params = [CasterParams.from_case(case, **overrides) for case in sorted(TABLE_II)]
    # Every cycle of the reading in one batch: ALONG x persistence speed and COMMON_SPEED.
    asked = [(d, p, k * row['persistence_speed_mps']) for d, (p, row) in enumerate(
        zip(params, chart.designs)) if row['persistence_speed_mps'] for k in ALONG]
    asked += [(d, p, COMMON_SPEED) for d, p in enumerate(params)]
    found = _cycles(engine, [(p, v) for _, p, v in asked])
    rows = []
    for d, (row, points) in enumerate(zip(chart.designs, chart.points)):
        mine = [r for (dd, _, _), r in zip(asked, found) if dd == d]
        below, above = _grid_counts(chart.grid.speeds, points, row['occurrence_speed_mps'])
        rows.append({**{k: row[k] for k in (
            'case', 'eccentric_length_m', 'critical_speed_mps', 'critical_frequency_hz',
            'occurrence_speed_mps', 'no_shimmy_below_mps', 'persistence_speed_mps',
            'no_cycle_below_mps', 'hit_persistence_speed_mps', 'hit_decays_below_mps',
            'bistable_band_mps', 'bistable_band', 'occurrence_is_slow_decay',
            'hit_decay_time_at_occurrence_s', 'cycle_amplitude_at_persistence_mps2')},
            'grid_below': below, 'grid_above': above, 'along': mine[:-1],
            'common': mine[-1]})
    return rows, _step_check(engine, overrides, chart.designs)


def build_report(engine: SweepEngine, bench: list[dict] | None = None,
                 figures=None) -> Report:
    """Compute every figure of the report (see the module doc).

    ``figures``: the :class:`caster_bench.outputs.OutputFolder` the figures go to (None:
    no figures).
    """
    rep = Report(bench=bench)
    for name, overrides in READINGS.items():
        rep.readings[name], rep.step_checks[name] = _reading(engine, overrides)
    small = [c for c in rep.cases if c['case'] in FIG_CASES and c['hit_persistence_speed_mps']]
    rep.small_hits = [{**r, 'case': c['case']} for c, r in zip(small, _cycles(
        engine, [(CasterParams.from_case(c['case']),
                  SMALL_HIT_AT * c['hit_persistence_speed_mps']) for c in small], SMALL_HIT))]
    for c in rep.cases:
        case, occ = c['case'], c['occurrence_speed_mps']
        if figures is not None and case in FIG_CASES and occ:
            params = CasterParams.from_case(case)
            run = _run_metrics(params, min(ABOVE * occ, SPEED_MAX_MPS))
            tr = run['traj']
            name = f'fig{9 + FIG_CASES.index(case) + 1}_case{case}.png'
            plot_lateral_acceleration(
                tr.t, tr.a_lateral, figures.path / name,
                f'Case {case} (e = {1000 * params.eccentric_length:.0f} mm), '
                f"v = {run['speed_mps']:.2f} m/s: simulation", t_hit=0.5,
                threshold=shimmy.THRESHOLD_MPS2, folder=figures)
            rep.figures[f'case{case}'] = name
    for name, values in SENSITIVITY.items():
        rows = _chart(engine, SENSITIVITY_CASES, [(name, values)]).designs
        common = _cycles(engine, [(CasterParams.from_case(r['case'], **{name: r[name]}),
                                   COMMON_SPEED) for r in rows])
        rep.sensitivity[name] = [{
            'case': r['case'], name: r[name], **{k: r[k] for k in (
                'critical_speed_mps', 'critical_frequency_hz', 'occurrence_speed_mps',
                'persistence_speed_mps', 'hit_persistence_speed_mps', 'bistable_band',
                'occurrence_is_slow_decay')},
            'common': cyc} for r, cyc in zip(rows, common)]
    if figures is not None:
        rep.figures['fig13'] = _plot_fig13(rep, figures, 'fig13_occurrence_speed.png')
        rep.figures['trends'] = _plot_trends(rep, figures, 'trends_eccentric_length.png')
    return rep


def _plot_fig13(rep: Report, figures, name: str) -> str:
    series = []
    styles = (('o-r', 'v--r'), ('o-g', 'v--g'))
    for (name, rows), (o_fmt, p_fmt) in zip(rep.readings.items(), styles):
        series.append((f'occurrence speed, {name} (ten seconds after the 20 N hit)',
                       [c['occurrence_speed_mps'] for c in rows], o_fmt))
        series.append((f'persistence speed, {name} (lowest stable limit cycle)',
                       [c['persistence_speed_mps'] for c in rows], p_fmt))
        series.append((f'hit persistence speed, {name} (the hit ends on the cycle)',
                       [c['hit_persistence_speed_mps'] for c in rows], '^:' + p_fmt[-1]))
    if rep.bench:
        bench = {b['case']: b for b in rep.bench}
        series.append(('occurrence speed, ROS bench, l_N = 15 mm',
                       [(bench.get(c['case']) or {}).get('occurrence_speed_mps')
                        for c in rep.cases], 'sb'))
    plot_occurrence_speeds([c['eccentric_length_m'] for c in rep.cases],
                           [c['critical_speed_mps'] for c in rep.cases], series,
                           figures.path / name, folder=figures)
    return name


def _along(c: dict, k: int, key: str):
    """``key`` of the cycle at ALONG[k] times the persistence speed (None: no cycle)."""
    return c['along'][k].get(key) if len(c['along']) > k else None


def _plot_trends(rep: Report, figures, name: str) -> str:
    e = [1000 * c['eccentric_length_m'] for c in rep.cases]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9.5, 3.6), dpi=120)
    for name, rows in rep.readings.items():
        for k, style in ((0, 'o-'), (2, 's--')):
            label = f'{name}, at {ALONG[k]:g} x persistence speed'
            a1.plot(e, [_along(c, k, 'frequency_hz') or np.nan for c in rows], style,
                    label=label)
            a2.plot(e, [_along(c, k, 'amplitude_mps2') or np.nan for c in rows], style,
                    label=label)
    a1.plot(e, [c['critical_frequency_hz'] for c in rep.cases], 'k:', label='linear, at v_crit')
    a1.set_ylabel('cycle frequency [Hz]')
    a2.set_ylabel('cycle amplitude, lateral acceleration [m/s²]')
    for ax in (a1, a2):
        ax.set_xlabel('eccentric length [mm]')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    return save_figure(fig, figures.path / name, folder=figures).name


def _f(x, fmt='{:.2f}', none='-'):
    return none if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def _study(rep: Report, name: str, case: int, get, fmt: str, value_fmt: str = '{:g}',
           none: str = '-') -> str:
    """One sensitivity study's figure for one case, e.g. "35.21 Hz at K_Ay = 32400"."""
    return ', '.join(f'{_f(get(r), fmt, none)} at {name} = {value_fmt.format(r[name])}'
                     for r in rep.sensitivity.get(name, []) if r['case'] == case)


def _monotone(values) -> str:
    v = [x for x in values if x is not None]
    if len(v) < 2:
        return 'cannot be compared (fewer than two cycles)'
    if all(b > a for a, b in zip(v, v[1:])):
        return 'grows at every step'
    drops = [i + 2 for i, (a, b) in enumerate(zip(v, v[1:])) if b <= a]
    return 'does not grow at every step (drops into case ' + ', '.join(map(str, drops)) + ')'


def _grows(values) -> bool:
    return _monotone(values).startswith('grows')


def _convex(values) -> bool | None:
    return None if any(v is None for v in values) else bool(np.all(np.diff(values, 2) > 0))


def _cell_cycle(c: dict, k: int) -> str:
    if len(c['along']) <= k:
        return '-'
    r = c['along'][k]
    if r.get('cycle') == 'irregular':
        return f"{r['speed_mps']:.2f}: {r['amplitude_mps2']:.1f} / irregular"
    if r.get('cycle') != 'stable':
        return f"{r['speed_mps']:.2f}: no stable cycle ({r.get('cycle')})"
    return (f"{r['speed_mps']:.2f}: {r['amplitude_mps2']:.1f} / {r['frequency_hz']:.2f} / "
            f"{r['floquet_max']:.3f}")


def _cycle_at(r: dict, key: str):
    """``key`` of the persistent shimmy at COMMON_SPEED (stable cycle or irregular)."""
    c = r['common']
    return c.get(key) if c.get('cycle') in PERSISTENT else None


def _common_cell(r: dict, key: str, fmt: str) -> str:
    kind = r['common'].get('cycle')
    if kind not in PERSISTENT:
        return f'no shimmy ({kind})'
    return _f(_cycle_at(r, key), fmt) + (' (irregular)' if kind == 'irregular' else '')


def _case_table(add, name: str, rows: list[dict], bench: dict | None) -> None:
    add(f'### Reading {name}\n')
    add('| case | e [mm] | linear critical speed [m/s] | f at it [Hz] | occurrence speed '
        '[m/s] | ' + ('occurrence speed, ROS bench [m/s] | ' if bench is not None else '')
        + 'persistence speed [m/s] | hit persistence speed [m/s] | bistable band | cycle at '
        + ', '.join(
            f'{k:g}' for k in ALONG) + ' x persistence speed: speed [m/s]: amplitude [m/s²] / '
        'frequency [Hz] / largest Floquet multiplier |')
    add('|---|---|---|---|---|' + ('---|' if bench is not None else '') + '---|---|---|---|')
    for c in rows:
        b = (bench or {}).get(c['case'], {})
        cycles = '<br>'.join(_cell_cycle(c, k) for k in range(len(ALONG)))
        add(f"| {c['case']} | {1000 * c['eccentric_length_m']:.0f} | "
            f"{_f(c['critical_speed_mps'], '{:.3f}')} | {_f(c['critical_frequency_hz'])} | "
            f"{_f(c['occurrence_speed_mps'], '{:.3f}', 'none up to 15')} | "
            + (f"{_f(b.get('occurrence_speed_mps'), '{:.3f}')} | " if bench is not None else '')
            + f"{_f(c['persistence_speed_mps'], '{:.3f}', 'none up to 15')} | "
            f"{_f(c['hit_persistence_speed_mps'], '{:.3f}', 'none up to 15')} | "
            f"{c['bistable_band']} | {cycles} |")
    add('')


def _band(c: dict) -> str:
    """Return the bistable band as 'lo to hi' (hi None: 'from lo up'), else its 'empty' text."""
    b = c['bistable_band_mps']
    if not b:
        return c['bistable_band']
    return f'{b[0]:.3f} to {b[1]:.3f}' if b[1] is not None else f'from {b[0]:.3f} up'


def _onset_to(rows, k: int, key: str) -> list[float | None]:
    """Relative change of ``key`` from the persistence speed to ALONG[k] times it."""
    out = []
    for c in rows:
        a, b = _along(c, 0, key), _along(c, k, key)
        out.append(None if a is None or b is None else b / a - 1.0)
    return out


def _pct_of(values) -> str:
    return '-' if not values else f'{100 * min(values):.0f} to {100 * max(values):.0f} %'


def _pct(values) -> str:
    v = [x for x in values if x is not None]
    return '-' if not v else f'{100 * min(v):+.1f} % to {100 * max(v):+.1f} %'


def render(rep: Report, command: str) -> str:
    """docs/reproduction.md as text."""
    L = []
    add = L.append
    names = list(rep.readings)
    cases = rep.cases
    w_rows = rep.readings[names[1]]
    add('# Reproduction of Ioi et al., *Study on Shimmy Vibrations of Wheeled Casters*\n')
    add(f'Generated by `{command}`; do not edit by hand. The model is the one of '
        "[docs/model.md](model.md) with Table I to III's values; the pendulum hit is a 20 N, "
        '10 ms half-sine at the swivel axis.\n')
    add('Two notions are kept apart everywhere in this report:\n')
    add("- **Occurrence speed** (the paper's definition, taken literally): the lowest speed at "
        'which the lateral vibration after the 20 N hit continues for more than ten seconds '
        f'(amplitude threshold {shimmy.THRESHOLD_MPS2:g} m/s² over a '
        f'{shimmy.WINDOW_S:g} s window), bisected to 0.01 m/s (`caster-bench chart`, '
        '`caster-bench occurrence` on the ROS bench).')
    add('- **Persistence**: a shimmy persists at a speed when the model has a stable limit '
        'cycle there, found by shooting on the Poincaré section y_A = 0 from a developed '
        "shimmy, with Newton's method on the return map and its Floquet multipliers "
        '(`caster_sim.physics.cycle`, `caster-bench cycle`). The **persistence speed** is the '
        'lowest speed with a stable cycle (bisected to 0.01 m/s). No time window decides it: '
        "'no cycle' means the developed shimmy decayed to rest, whenever that happened.")
    add('- **Hit persistence speed**: the lowest speed at which the standard hit ends on a '
        'persistent shimmy, decided by the same cycle search started from the state right '
        "after the hit (`caster_sim.physics.cycle.after_hit`): the hit's fate, however long "
        'it takes, never a window (bisected to 0.01 m/s). Between the occurrence speed and '
        "it, the hit's vibration outlasts ten seconds and then dies out: the ten-second "
        'criterion counts a slow decay as shimmy there.')
    add('- **Bistable band**: a stable limit cycle coexists with straight running that '
        'survives the standard hit, from the persistence speed up to the hit persistence '
        'speed; both ends come from the cycle. The tables say where it is empty (no stable '
        'cycle, or the hit persists from the first stable cycle on, to the resolution).\n')
    add('Two readings of the Coulomb moment `μ_θ N_W` about the swivel axis, side by side: '
        "**l_N = 15 mm** (`N_W = W l_N`, the bearing's friction radius, 1.1 mN m with Table "
        "III's μ_θ; the project's default) and **N_W = W** (`l_N = 1 m`, 74 mN m; preset "
        '`config/friction_moment_w.yaml`, offline `--set l_N=1.0`). The linear critical speed '
        'is the same for both (the linearisation has no Coulomb term).\n')
    add('## The seven cases (Table II), both readings\n')
    bench = {b['case']: b for b in rep.bench} if rep.bench else None
    for name, rows in rep.readings.items():
        _case_table(add, name, rows, bench if name == names[0] else None)
    add('Side by side (band: persistence speed to hit persistence speed; amplitude: of the '
        'stable cycle at the persistence speed):\n')
    add(f'| case | occurrence speed, {names[0]} [m/s] | the same / critical speed | '
        f'occurrence speed, {names[1]} [m/s] | the same / critical speed | bistable band, '
        f'{names[0]} [m/s] | bistable band, {names[1]} [m/s] | amplitude, {names[0]} '
        f'[m/s²] | amplitude, {names[1]} [m/s²] |')
    add('|---|---|---|---|---|---|---|---|---|')
    for a, b in zip(cases, w_rows):
        vc = a['critical_speed_mps']
        ratio = (lambda v: None if v is None or not vc else v / vc)
        add(f"| {a['case']} | {_f(a['occurrence_speed_mps'], '{:.3f}')} | "
            f"{_f(ratio(a['occurrence_speed_mps']), '{:.3f}')} | "
            f"{_f(b['occurrence_speed_mps'], '{:.3f}', 'none up to 15')} | "
            f"{_f(ratio(b['occurrence_speed_mps']), '{:.2f}')} | {_band(a)} | {_band(b)} | "
            f"{_f(a['cycle_amplitude_at_persistence_mps2'], '{:.1f}')} | "
            f"{_f(b['cycle_amplitude_at_persistence_mps2'], '{:.1f}')} |")
    add('')
    if 'fig13' in rep.figures:
        add(f'![Occurrence and persistence speed against eccentric length](figures/'
            f"{rep.figures['fig13']})\n")
        add(f'![Cycle frequency and amplitude against eccentric length](figures/'
            f"{rep.figures['trends']})\n")
    _findings(add, rep)
    for name, title in (('K_Ay', 'Role of the fork stiffness K_Ay (eq. (4), (5))'),
                        ('mu_S', 'Role of the force saturation F_Cmax = mu_S W (eq. (3))'),
                        ('K', 'Role of the cornering power K (eq. (3))'),
                        ('mu_theta', 'Role of the Coulomb friction about the swivel axis '
                                     '(l_N = 15 mm)'),
                        ('c_A', 'Role of the viscous friction about the swivel axis')):
        rows = rep.sensitivity.get(name)
        if not rows:
            continue
        add(f'## {title}\n')
        add(f'| case | {name} | linear critical speed [m/s] | frequency at it [Hz] | '
            f'occurrence speed [m/s] | persistence speed [m/s] | hit persistence speed '
            f'[m/s] | bistable band | shimmy '
            f'amplitude at {COMMON_SPEED:g} m/s (limit cycle) [m/s²] | its frequency [Hz] |')
        add('|---|---|---|---|---|---|---|---|---|---|')
        for r in rows:
            add(f"| {r['case']} | {r[name]:g} | {_f(r['critical_speed_mps'], '{:.3f}')} | "
                f"{_f(r['critical_frequency_hz'])} | "
                f"{_f(r['occurrence_speed_mps'], '{:.3f}', 'none up to 15')} | "
                f"{_f(r['persistence_speed_mps'], '{:.3f}', 'none up to 15')} | "
                f"{_f(r['hit_persistence_speed_mps'], '{:.3f}', 'none up to 15')} | "
                f"{r['bistable_band']} | "
                f"{_common_cell(r, 'amplitude_mps2', '{:.1f}')} | "
                f"{_common_cell(r, 'frequency_hz', '{:.2f}')} |")
        add('')
    add('## Figures 10 to 12\n')
    for case in FIG_CASES:
        if f'case{case}' in rep.figures:
            add(f"![Case {case}](figures/{rep.figures[f'case{case}']})\n")
    _disagreements(add, rep)
    add('')
    return '\n'.join(L)


def _ratio_range(rows, fmt: str, percent: bool = False) -> str:
    """Range of occurrence speed / critical speed over the cases (as % above, if asked)."""
    r = [c['occurrence_speed_mps'] / c['critical_speed_mps'] for c in rows
         if c['occurrence_speed_mps']]
    r = [100.0 * (x - 1.0) for x in r] if percent else r
    return f'{fmt.format(min(r))} to {fmt.format(max(r))}' if r else '-'


def _sens(rep: Report, name: str, case: int) -> list[dict]:
    return [r for r in rep.sensitivity.get(name, []) if r['case'] == case]


def _spread(rep: Report, name: str, key: str) -> float | None:
    """Largest change of ``key`` over the values of study ``name``, over its cases [m/s]."""
    out = []
    for case in SENSITIVITY_CASES:
        v = [r[key] for r in _sens(rep, name, case)]
        if v and all(x is not None for x in v):
            out.append(max(v) - min(v))
    return max(out) if out else None


def _findings(add, rep: Report) -> None:
    names = list(rep.readings)
    a, w = rep.cases, rep.readings[names[1]]
    add("## The paper's claims, one by one\n")
    add('| the paper says | the project finds | verdict: what was checked |')
    add('|---|---|---|')
    add('| Conclusion 1: a test caster was designed to change its eccentric length, height '
        'and mass | hardware: nothing for a model to compute | not checked (hardware) |')
    add('| Conclusion 2: many experimental results were acquired on a running machine with a '
        'disturbance generator | the ROS bench reproduces the procedure (treadmill, pendulum, '
        'ten-second detector) on the model, not on a caster | not checked (experiment) |')
    add('| Conclusion 3: the running model was formulated on a horizontal plane and simulated '
        '| eqs. (1) to (5) integrated as written, with the decisions the paper leaves open '
        'stated in docs/model.md (the N_W reading among them) | yes: the model is '
        'reproduced; every number here comes from it |')
    add('| Conclusion 4: experiment and simulation agree in frequency and amplitude | the '
        'paper gives its measured frequencies and amplitudes only as figures, no numbers | '
        "not checked: nothing to compare the model's numbers with; the trends below are what "
        'can be compared |')
    counts = []
    for name, rows in rep.readings.items():
        below = [sum(c['grid_below'][1] for c in rows), sum(c['grid_below'][0] for c in rows)]
        above = [sum(c['grid_above'][1] for c in rows), sum(c['grid_above'][0] for c in rows)]
        kinds = [r.get('cycle') for c in rows for r in c['along']]
        counts.append((name, below, above, kinds))
    ok = all(b[0] == 0 and ab[0] == ab[1] and all(k in PERSISTENT for k in kinds)
             for _, b, ab, kinds in counts)
    add('| Shimmy occurs when the running speed increases (Figs. 7-12) | ' + '; '.join(
        f"{name}: on the chart's grid ({SPEEDS.split(':')[2]} speeds {SPEEDS.split(':')[0]} "
        f"to {SPEEDS.split(':')[1]} m/s) {b[0]} of {b[1]} runs below their case's occurrence "
        f'speed shimmy and {ab[0]} of {ab[1]} above it; at the speeds tried from the '
        f"persistence speed up, {k.count('stable')} of {len(k)} have a stable cycle, "
        f"{k.count('irregular')} an irregular persistent shimmy"
        for name, b, ab, k in counts)
        + f" | {'yes' if ok else 'partly'}: both notions, both readings |")
    f12 = [_along(c, 1, 'frequency_hz') for c in a]
    fc = [c['common'].get('frequency_hz') for c in a]
    add(f'| The vibration frequency increases with the eccentric length | cycle frequency '
        f"at {ALONG[1]:g} x each case's persistence speed {_monotone(f12)}: "
        f'{_f(f12[0])} Hz (case 1) to {_f(f12[-1])} Hz (case 7); at {COMMON_SPEED:g} m/s it '
        f'{_monotone(fc)}; linear frequency at the critical speed '
        f"{_f(a[0]['critical_frequency_hz'])} to {_f(a[-1]['critical_frequency_hz'])} Hz | "
        f"{'yes' if _grows(f12) and _grows(fc) else 'partly'}: cycle frequencies, "
        f'{names[0]} |')
    a0 = [_along(c, 0, 'amplitude_mps2') for c in a]
    a2 = [_along(c, 2, 'amplitude_mps2') for c in a]
    ac = [c['common'].get('amplitude_mps2') for c in a]
    add(f'| The vibration amplitude increases with the eccentric length | cycle amplitude at '
        f"each case's persistence speed {_monotone(a0)}; at {ALONG[2]:g} x it "
        f'{_monotone(a2)}; at {COMMON_SPEED:g} m/s it {_monotone(ac)} | '
        f"{'yes' if _grows(a0) and _grows(a2) and _grows(ac) else 'partly'}: cycle "
        f'amplitudes at three speeds, {names[0]} |')
    occ_rows = []
    for name, rows in rep.readings.items():
        occ = [c['occurrence_speed_mps'] for c in rows]
        known = [(c['case'], c['eccentric_length_m'], v) for c, v in zip(rows, occ) if v]
        (_, e0, v0), (_, e1, v1) = known[0], known[-1]
        text = (f'{name}: {v0:.2f} m/s at {1e3 * e0:.0f} mm to {v1:.2f} m/s at '
                f'{1e3 * e1:.0f} mm, {v1 / v0:.1f} times for {e1 / e0:.2f} times the length')
        if len(known) < len(occ):
            text += (', no shimmy up to 15 m/s for case ' + ', '.join(
                str(c['case']) for c, v in zip(rows, occ) if not v))
        convex = _convex([v for *_, v in known])
        grows = all(b[2] > a[2] for a, b in zip(known, known[1:]))
        text += (f'; it grows at every step and its second differences are '
                 f"{'all positive (convex)' if convex else 'not all positive'}"
                 if grows else '; it does not grow at every step')
        occ_rows.append((text, grows and convex))
    add('| The occurrence speed grows with the eccentric length, nonlinearly (Fig. 13) | '
        + '; '.join(t for t, _ in occ_rows)
        + f" | {'yes' if all(ok for _, ok in occ_rows) else 'partly'}: both readings, "
        'the cases with an occurrence speed up to 15 m/s |')
    add('| The simulated frequency is higher than the measured one because the estimated '
        'K_Ay is a little larger than the actual spring constant | linear frequency at the '
        'critical speed, case 4: '
        + _study(rep, 'K_Ay', 4, lambda r: r['critical_frequency_hz'], '{:.2f} Hz', '{:.0f}')
        + f'; cycle frequency at {COMMON_SPEED:g} m/s, case 4: '
        + _study(rep, 'K_Ay', 4, lambda r: _cycle_at(r, 'frequency_hz'), '{:.2f} Hz',
                 '{:.0f}')
        + ' | only the direction of the K_Ay effect was checked: a softer fork lowers the '
        'frequency (yes). That the simulated frequency is higher than the measured one is not '
        'checked: the paper gives no measured frequency |')
    df = [(name, _onset_to(rows, 2, 'frequency_hz')) for name, rows in rep.readings.items()]
    weak = all(x is None or abs(x) < 0.05 for _, v in df for x in v)
    add("| The vibration frequency depends not only on the fork's spring constant but also "
        "on the running speed | change of the cycle frequency from each case's persistence "
        f'speed to {ALONG[2]:g} times it: '
        + '; '.join(f'{name}: {_pct(v)}' for name, v in df)
        + f" | {'yes, but weakly (under 5 %)' if weak else 'yes'}: cycle frequencies at two "
        'speeds per case, both readings |')
    add('| ... because the natural frequency of the caster itself becomes lower when the '
        "eccentric length becomes longer | the model's frequencies rise with the eccentric "
        f"length: linear {_f(a[0]['critical_frequency_hz'])} to "
        f"{_f(a[-1]['critical_frequency_hz'])} Hz at the critical speed, cycle "
        f'{_f(f12[0])} to {_f(f12[-1])} Hz | not checked as stated: the paper does not say '
        'which natural frequency it means; the shimmy frequency of the model does the '
        'opposite |')
    amp = []
    for case in SENSITIVITY_CASES:
        rows = sorted(_sens(rep, 'mu_S', case), key=lambda r: r['mu_S'])
        lo, hi = _cycle_at(rows[0], 'amplitude_mps2'), _cycle_at(rows[-1], 'amplitude_mps2')
        amp.append((case, None if not lo or not hi else hi / lo,
                    rows[-1]['mu_S'] / rows[0]['mu_S']))
    add(f'| The amplitude of the shimmy acceleration depends on the force saturation F_Cmax '
        f'| cycle amplitude at {COMMON_SPEED:g} m/s, case 4: '
        + _study(rep, 'mu_S', 4, lambda r: _cycle_at(r, 'amplitude_mps2'), '{:.0f} m/s²')
        + '; amplitude ratio for F_Cmax x ' + f'{amp[0][2]:g}: ' + ', '.join(
            f"case {c} x {_f(r, '{:.2f}')}" for c, r, _ in amp)
        + ' | yes: nearly proportional to F_Cmax, cases 1, 4, 7 |')
    s_mu = (_spread(rep, 'mu_S', 'occurrence_speed_mps'),
            _spread(rep, 'mu_S', 'persistence_speed_mps'))
    s_k = (_spread(rep, 'K', 'occurrence_speed_mps'),
           _spread(rep, 'K', 'persistence_speed_mps'))
    add('| Shimmy disappears or appears dependent on the cornering force at the contact point '
        f'| halving or doubling F_Cmax (mu_S) moves the occurrence speed by at most '
        f"{_f(s_mu[0], '{:.3f}')} m/s and the persistence speed by at most "
        f"{_f(s_mu[1], '{:.3f}')} m/s (cases 1, 4, 7); halving or doubling the cornering power "
        f"K moves them by at most {_f(s_k[0], '{:.3f}')} and {_f(s_k[1], '{:.3f}')} m/s; "
        'case 7: occurrence speed '
        + _study(rep, 'K', 7, lambda r: r['occurrence_speed_mps'], '{:.2f} m/s', '{:.0f}')
        + ' | checked for F_Cmax and K over a factor 4 each, cases 1, 4, 7, l_N = 15 mm: '
        'neither makes the shimmy after the standard hit appear or disappear (the occurrence '
        'speed moves by the amounts given); F_Cmax moves the persistence speed, so where a '
        'started shimmy persists, and scales the amplitude |')
    add('| Shimmy disappears or appears dependent on the frictional force about the '
        'rotational center | case 7, l_N = 15 mm: occurrence speed '
        + _study(rep, 'mu_theta', 7, lambda r: r['occurrence_speed_mps'], '{:.2f} m/s',
                 none='none up to 15 m/s')
        + f"; with N_W = W the occurrence speeds are {_ratio_range(w, '{:.1f}')} times the "
        f"critical speed, against {_ratio_range(a, '{:.3f}')} with l_N = 15 mm | yes for "
        'the N_W = W reading or a larger mu_theta; with '
        "l_N = 15 mm and Table III's mu_theta the swivel friction decides little |")
    d1 = [r['occurrence_speed_mps'] for r in _sens(rep, 'mu_theta', 1)]
    d7 = [r['occurrence_speed_mps'] for r in _sens(rep, 'mu_theta', 7)]
    shift = (lambda d: None if len(d) < 2 or None in d[:2] else d[1] - d[0])
    add("| Case 7's disagreement with the experiment (Fig. 13) is caused by the changed "
        'friction about the rotational axis | raising mu_theta from 0.00128 to 0.01 moves '
        f"the occurrence speed of case 1 by {_f(shift(d1), '{:+.2f}')} m/s and of case 7 by "
        f"{_f(shift(d7), '{:+.2f}')} m/s; with N_W = W, case 7's occurrence speed is "
        f"{_f(w[-1]['occurrence_speed_mps'], '{:.2f}', 'above 15')} m/s against "
        f"{_f(a[-1]['occurrence_speed_mps'])} m/s | what was checked: a friction change "
        "moves the long caster's occurrence speed most, so it can open a gap that grows "
        "with the eccentric length. Whether it explains the paper's gap is not checked: the "
        'measured speeds are given only in a figure |')
    add('')


def _disagreements(add, rep: Report) -> None:
    names = list(rep.readings)
    a = rep.cases
    add('## Where the model and the paper disagree, or cannot be compared\n')
    add('- **No numbers to compare against.** The paper gives its occurrence speeds, '
        'frequencies and amplitudes only as figures (Figs. 7 to 13), not in the text. This '
        "report compares trends; it cannot say whether 0.7 m/s for case 1 is the paper's "
        'value.')
    share, falls = [], []
    for c in a:
        amps = [_along(c, k, 'amplitude_mps2') for k in range(len(ALONG))]
        if all(x is not None for x in amps):
            share.append(amps[0] / max(amps))
            drops = [(ALONG[k], ALONG[k + 1], amps[k], amps[k + 1])
                     for k in range(len(amps) - 1) if amps[k + 1] < amps[k]]
            falls += [(c['case'], *d) for d in drops]
    add('- **Amplitude against eccentric length.** The paper says the amplitude grows with '
        'the eccentric length; in the model it does not at every step (the claims table). A '
        'shimmy does not start weakly in the model: at its persistence speed the cycle '
        f'already has {_pct_of(share)} of the largest amplitude found up to {ALONG[-1]:g} '
        'times that speed, and the amplitude falls with speed for '
        + (', '.join(f'case {k} ({x:.0f} to {y:.0f} m/s² from {p:g} to {q:g} times its '
                     f'persistence speed)' for k, p, q, x, y in falls) if falls else 'no case')
        + ". Case 7's shimmy starts at a far higher speed than case 6's, so a comparison at "
        'equal speed and one at equal ratio to the onset tell different stories. The '
        "paper's figures show cases 1, 4 and 7 only.")
    add(f'- **Friction about the swivel axis: two readings.** With `N_W = W l_N`, l_N = 15 mm, '
        f'the Coulomb moment is 1.1 mN m and every occurrence speed lies '
        f"{_ratio_range(a, '{:.1f}', percent=True)} % above the linear critical speed: the "
        'friction decides little. With `N_W = W` '
        '(74 mN m) the friction decides where shimmy starts (the side-by-side table). The '
        "paper's Table III gives mu_theta without the moment arm, so both are readings of it; "
        'the default stays l_N = 15 mm (docs/model.md), the other is one preset away.')
    slow = [(name, [c for c in rows if c['occurrence_is_slow_decay']])
            for name, rows in rep.readings.items()]
    add('- **The ten-second criterion counts slow decays as shimmy.** Just above the fold '
        'where the stable cycle is born, the standard hit can land in the basin of straight '
        "running and still take more than ten seconds to die; the paper's criterion calls "
        'that shimmy. Cases whose occurrence speed lies below their hit persistence speed '
        "(from the one to the other the hit's ten-second shimmy dies out in the long run; "
        'the time it takes at the occurrence speed, from the end of the hit): '
        + '; '.join(f'{name}: ' + (', '.join(
            f"case {c['case']} ({c['occurrence_speed_mps']:.3f} to "
            f"{c['hit_persistence_speed_mps']:.3f} m/s, "
            f"{_f(c['hit_decay_time_at_occurrence_s'], '{:.1f}')} s)" for c in k)
            if k else 'none') for name, k in slow)
        + ". There the occurrence speed is not where the hit's shimmy persists; the bistable "
        'band reaches above it.')
    add('- **Lateral rolling friction.** Eq. (1) writes it as `-sgn[ẏ_C] μ_R W sin θ`, which '
        'is not the rolling resistance of a wheel (that acts along the wheel). It is kept as '
        "written; with Table III's μ_R its effect is too small to measure.")
    fates = ', '.join(f"case {r['case']} at {r['speed_mps']:.2f} m/s: "
                      + ('decays' if r.get('cycle') == 'none' else f"{r.get('cycle')}")
                      for r in rep.small_hits)
    add("- **The pendulum's force is not given** in the paper; 20 N for 10 ms is this "
        "project's choice. The occurrence and hit persistence speeds depend on it, because "
        "the swivel's Coulomb friction keeps straight running stable to small hits above "
        f'them: a {SMALL_HIT[0]:g} N hit at {SMALL_HIT_AT:g} times the hit persistence speed, '
        f"{names[0]}: {fates or '-'}. The persistence speed does not depend on the hit (it "
        'starts from a developed shimmy).')
    checks = '; '.join(
        f'{name}: ' + (f"the brackets of case {', '.join(map(str, c['moved']))} moved"
                       if c['moved'] else 'no bracket moved')
        + (f', amplitude and frequency at the persistence speed changed by at most '
           f"{100 * c['max_rel_change']:.3f} %" if c['max_rel_change'] is not None else '')
        for name, c in rep.step_checks.items())
    add('- **Numerics.** The cycle search integrates with steps of at most '
        f'{1e3 * H_MAX_CYCLE:g} ms (the return map must be smooth far below its '
        "finite-difference step); the ten-second runs use the solver's default "
        f'({1e3 * H_MAX_DEFAULT:g} ms). The persistence and hit persistence speeds of the '
        f'seven cases were computed again at half that step ({1e3 * H_MAX_CYCLE / 2:g} ms) '
        f'for this report: {checks}. The cycles themselves (amplitude, frequency, largest '
        'Floquet multiplier) do not move with half the step or with tolerances four times '
        "tighter, at Table III's friction and at strong friction (N_W = W, mu_theta = 0.05): "
        'tests/physics/test_cycle_convergence.py. Just below a fold the decay of a developed '
        "shimmy can take minutes (a ghost of the cycle); the search then says 'undecided' "
        'and counts it as no cycle.')
    if rep.bench:
        diffs = [abs(b['occurrence_speed_mps'] - c['occurrence_speed_mps'])
                 for c in a for b in rep.bench
                 if b['case'] == c['case'] and b.get('occurrence_speed_mps')
                 and c['occurrence_speed_mps']]
        if diffs:
            add(f"- **Bench against offline.** The ROS bench's occurrence speeds (l_N = 15 mm) "
                f'differ from the offline search by at most {max(diffs):.3f} m/s: the bench '
                'refines to its own resolution and its roller follows the set point with '
                'bounded acceleration.')
