"""`caster-bench design`: inverse questions for any caster, by three criteria side by side.

`--max-speed V --vary NAME=LO:HI`: the values of NAME (everything else fixed) where the
caster does not shimmy up to V, by linear stability, by the paper's criterion (20 N hit, ten
seconds) and by persistence (no stable limit cycle). `--safe-speed`: the highest safe speed
by each criterion and the parameter changes that raise the linear one most (sensitivities).
A design is a Table II case (--case), a sim_node parameter file (--params), plus --set.
With uncertain variables (--uncertain, --uncertain-from) each answer holds with at least
the probability --confidence (docs/commands.md, "Design under uncertainty").
"""

from __future__ import annotations

import math
from pathlib import Path

from caster_sim.physics.params import SPEED_SPEC, ParameterError, ParamSpec, value_text

from ..outputs import OutputFolder
from ._common import (WORKERS, add_case, argument_type, given, input_file, number,
                      output_dir, print_json, refuse_unused)

_RESOLUTION = ParamSpec('1', 'resolution as a fraction of the range', 1e-4, 0.2)
DEFAULT_SENSITIVITY = ('e', 'H', 'm_C', 'I_C', 'r_a', 'eccentric_length', 'W', 'K_Ay', 'c_A',
                       'mu_R', 'K')
_DEFAULT_SET = ','.join(DEFAULT_SENSITIVITY)
SAFE_SPEED_SAMPLES = 100_000    # linear Monte Carlo of --safe-speed (--vary: VARY_SAMPLES)
VARY_SAMPLES = 4_000


def register(sub) -> None:
    """Add ``caster-bench design`` to the sub-command parsers."""
    from caster_sim.physics.design import VARIABLES

    from .chart import add_cache_arguments
    p = sub.add_parser('design', help='inverse design questions: safe ranges and safe speed',
                       description=__doc__.split('\n\n')[1].replace('\n', ' '))
    q = p.add_mutually_exclusive_group(required=True)
    q.add_argument('--vary', metavar='NAME=LO:HI',
                   help=f'the design variable to vary; names: {", ".join(VARIABLES)}')
    q.add_argument('--safe-speed', action='store_true',
                   help='the highest safe speed by each criterion and its sensitivities')
    p.add_argument('--max-speed', type=number('max-speed', SPEED_SPEC), default=None,
                   metavar='V',
                   help='with --vary: the speed [m/s] the caster must be safe up to')
    add_design_arguments(p)
    p.add_argument('--sensitivity', default=_DEFAULT_SET, metavar='N1,N2',
                   type=argument_type(sensitivity_names),
                   help='with --safe-speed: the variables to rank (default %(default)s)')
    p.add_argument('--resolution', type=number('resolution', _RESOLUTION), default=0.01,
                   help='safe-range edges of the nonlinear criteria to this fraction of the '
                        'range (0.01)')
    p.add_argument('--linear-only', action='store_true',
                   help='the linear criterion only (no simulation)')
    p.add_argument('--no-persistence', action='store_true',
                   help="the linear and the paper's criterion only (no limit-cycle search)")
    p.add_argument('--workers', type=number('workers', WORKERS, whole=True), default=None,
                   help='local worker processes for the simulations (default one per core)')
    p.add_argument('--scheduler', default=None, metavar='ADDRESS',
                   help='run the simulations on this Dask cluster')
    add_cache_arguments(p)
    p.add_argument('--benchmark', '--bench', dest='benchmark', action='store_true',
                   help='with --vary: time the answer (cache off) against the brute-force '
                        'grid; with --safe-speed and uncertain variables: against the plain '
                        'Monte Carlo loop')
    p.add_argument('--json', action='store_true', help='print the answer as JSON')
    p.add_argument('--plot', default=None, metavar='DIR', type=output_dir,
                   help='write a plot into DIR (design_vary.png, design_sensitivity.png, or '
                        'with uncertain variables design_vary_uncertain.png, '
                        'design_safe_speed_uncertain.png; its own earlier plot there is '
                        'replaced, no other file)')
    from ._uncertain import add_uncertain_arguments
    add_uncertain_arguments(p, linear_default=SAFE_SPEED_SAMPLES,
                            default_text=f'{SAFE_SPEED_SAMPLES:,} with --safe-speed, '
                                         f'{VARY_SAMPLES:,} with --vary')
    p.set_defaults(func=run)


def add_design_arguments(p) -> None:
    """--case / --params, --set, --mass-table: the design (see :func:`load_design`)."""
    add_case(p, default=None)
    p.add_argument('--params', default=None, metavar='FILE', type=input_file,
                   help='a sim_node parameter file (/**: ros__parameters:, as config/*.yaml)')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='set a design variable (SI units): a CasterParams name, e or H')
    p.add_argument('--mass-table', default=None, metavar='CSV', type=input_file,
                   help='your own mass properties for e: columns eccentric_length, r_a, I_C '
                        '(default: the fit of Table II)')


def sensitivity_names(text: str) -> str:
    """Check --sensitivity N1,N2: design variables, at least one, each once (argparse type)."""
    from caster_sim.physics.design import variable
    names = [n.strip() for n in text.split(',')]
    if not all(names):
        raise ParameterError(f'--sensitivity {text!r}: give the variables to rank as N1,N2 '
                             '(an empty name in the list)')
    for n in names:
        variable(n)
    if len(set(names)) != len(names):
        raise ParameterError(f'--sensitivity {text!r}: a variable is named twice')
    return text


def parse_span(text: str, what: str, allow_speed: bool = False):
    """'NAME=LO:HI' -> (Variable, lo, hi), both ends checked against the variable's range."""
    from caster_sim.physics.design import variable
    name, sep, span = text.partition('=')
    lo_s, sep2, hi_s = span.partition(':')
    if not sep or not sep2:
        raise ParameterError(f'{what} {text!r} must be NAME=LO:HI')
    var = variable(name.strip(), allow_speed=allow_speed)
    lo, hi = var.check(lo_s), var.check(hi_s)
    if not hi > lo:
        raise ParameterError(f'{what} {text!r}: HI={value_text(hi)} must be above '
                             f'LO={value_text(lo)}')
    return var, lo, hi


def load_design(args):
    """Load the design of --case / --params, --set and --mass-table."""
    from caster_sim.physics.design import Design, TEST_CASTER, load_mass_table, \
        load_params_file, variable
    from caster_sim.physics.params import CasterParams
    from ._common import case_arg
    if args.case is not None and args.params is not None:
        raise ParameterError('--case and --params: give one design, not both')
    if args.params:
        params = load_params_file(args.params)
    else:
        try:
            params = CasterParams.from_case(1 if args.case is None else case_arg(args.case))
        except Exception as exc:   # argparse.ArgumentTypeError from case_arg
            raise ParameterError(str(exc)) from None
    mass = load_mass_table(args.mass_table) if args.mass_table else TEST_CASTER
    values = {}
    for item in args.set:
        name, sep, value = item.partition('=')
        name = name.strip()
        if not sep:
            raise ParameterError(f'--set {item!r} must be NAME=VALUE')
        x = variable(name).check(value)
        if name in values:
            raise ParameterError(f'--set {name} given twice ({value_text(values[name])} and '
                                 f'{value_text(x)}); give it once')
        values[name] = x
    design = Design(params, mass=mass)
    return design.with_values(**values) if values else design


def _engine(args):
    from caster_bench.chart.sweep import SweepEngine
    from .chart import _executor, make_cache
    executor = _executor(args)      # a bad --scheduler is refused before the cache is made
    return SweepEngine(executor, cache=make_cache(args, use=not args.benchmark))


def _check_options(args, uncertain: bool) -> None:
    """Refuse an option the question asked does not use (it would be ignored)."""
    if args.safe_speed:
        if args.max_speed is not None:
            raise ParameterError('--max-speed goes with --vary, not with --safe-speed')
        refuse_unused(args, ('resolution',), 'by --safe-speed (only by --vary)')
    else:
        refuse_unused(args, ('sensitivity',), 'by --vary (only by --safe-speed)')
    if args.benchmark:
        refuse_unused(args, ('plot',), 'by --benchmark (it times the answer, draws nothing)')
        if not args.safe_speed:
            refuse_unused(args, ('no_persistence',), 'by --vary --benchmark (it times all '
                          'three criteria)')
    if args.linear_only:
        # the uncertain --safe-speed benchmark times the linear Monte Carlo too
        timed = args.safe_speed and uncertain
        refuse_unused(args, ('workers', 'scheduler', 'no_cache', 'cache_dir', 'no_persistence')
                      + (() if timed else ('benchmark',)),
                      'with --linear-only (no simulation runs)')
        if not args.safe_speed:
            refuse_unused(args, ('resolution',), 'with --linear-only (no simulation runs)')
    if given(args, 'workers') and given(args, 'scheduler'):
        raise ParameterError('--workers and --scheduler: give one (the cluster has its own '
                             'workers)')


def _plots(args, name: str) -> OutputFolder | None:
    if args.plot is None:
        return None
    folder = OutputFolder(args.plot, '--plot', 'design')
    folder.check([name])              # before the work, not after it
    return folder


def run(args) -> int:
    """Run ``caster-bench design``; return the exit status."""
    from ._uncertain import uncertain_given
    resolution = args.resolution                 # checked while parsing
    uncertain = uncertain_given(args)
    _check_options(args, uncertain)
    design = load_design(args)
    if args.safe_speed:
        return _safe_speed(args, design, uncertain)
    if args.max_speed is None:
        raise ParameterError('--vary needs --max-speed V [m/s]')
    V = args.max_speed
    var, lo, hi = parse_span(args.vary, '--vary')
    for x in (lo, hi):
        design.caster(**{var.name: x})   # both ends must make a valid caster
    if uncertain:
        from ._design_uncertain import vary_uncertain
        return vary_uncertain(args, design, var, lo, hi,
                              _plots(args, 'design_vary_uncertain.png'))
    plots = None if args.benchmark else _plots(args, 'design_vary.png')
    from caster_bench.chart.inverse import vary
    engine = None if args.linear_only else _engine(args)
    if args.benchmark and engine is not None:
        from caster_bench.perf.map_baseline import benchmark_vary, print_vary_benchmark
        try:
            figures = benchmark_vary(design, var.name, lo, hi, V, engine, resolution)
        finally:
            engine.close()
        print_json(figures) if args.json else print_vary_benchmark(figures)
        return 0
    try:
        res = vary(design, var.name, lo, hi, V, engine, resolution, args.linear_only,
                   not args.no_persistence)
    finally:
        if engine is not None:
            engine.close()
    out = res.as_json()
    if plots is not None:
        out['plot'] = str(_plot_vary(design, res, plots))
    if args.json:
        print_json(out)
        return 0
    u = res.unit
    print(f'design: {var.name} from {lo:g} to {hi:g} {u}, safe up to {V:g} m/s')
    rows = [('linear stability', res.safe_linear),
            ("paper's criterion (20 N hit, 10 s)", res.safe_hit),
            ('persistence (no stable limit cycle)', res.safe_persistent)]
    for label, iv in rows:
        text = ('not computed' if iv is None else
                'nowhere' if not iv else ', '.join(f'[{a:.6g}, {b:.6g}]' for a, b in iv))
        print(f'  {label:<38} {text}')
    for k, x in (('lo', lo), ('hi', hi)):
        lim = res.limits[k]
        print(f'  speed limit at {var.name}={x:g}: ' + ', '.join(
            f'{c} {_fmt(lim.get(c))}' for c in ('linear', 'hit', 'persistent')))
    for n in res.notes:
        print(f'  note: {n}')
    if 'plot' in out:
        print(f'  plot: {out["plot"]}')
    return 0


def _fmt(v):
    return '-' if v is None else f'{v:.4g} m/s'


def _safe_speed(args, design, uncertain: bool) -> int:
    if uncertain:
        from ._design_uncertain import safe_speed_uncertain
        return safe_speed_uncertain(args, design,
                                    _plots(args, 'design_safe_speed_uncertain.png'))
    if args.benchmark:
        raise ParameterError('--benchmark with --safe-speed times the answer under '
                             'uncertainty: add --uncertain or --uncertain-from')
    plots = _plots(args, 'design_sensitivity.png')
    engine = None if args.linear_only else _engine(args)
    try:
        out = safe_speed_answer(args, design, engine)
    finally:
        if engine is not None:
            engine.close()
    if plots is not None and out['sensitivities']:
        out['plot'] = str(_plot_sensitivity(out, plots))
    if args.json:
        print_json(out)
        return 0
    print_safe_speed(out, args.linear_only)
    return 0


def safe_speed_answer(args, design, engine) -> dict:
    """Today's ``--safe-speed`` answer for one design (engine None: linear only)."""
    from caster_bench.chart.inverse import persistence_limits, speed_limits
    from caster_sim.physics import hopf
    from caster_sim.physics.design import critical_speed, sensitivities
    names = [n.strip() for n in args.sensitivity.split(',')]      # checked while parsing
    if args.sensitivity == _DEFAULT_SET:
        # e follows the mass fit: only where the design is on it, and not beside its own
        # parameters when e itself was set, nor when one of them is set (e would set it
        # a second time)
        fit = {'r_a', 'I_C', 'eccentric_length'}
        drop = (fit if 'e' in design.given else set()) | (
            set() if design.on_mass_fit() and not fit & set(design.given) else {'e'})
        names = [n for n in names if n not in drop]
    params = design.caster()
    vc = critical_speed(design)
    out = {'design': params.as_dict(), 'derived': dict(design.derived),
           'safe_speed_linear_mps': vc,
           'frequency_hz': None if vc is None else float(hopf.frequencies(params.as_dict(),
                                                                          vc)),
           'notes': design.extrapolations()}
    if engine is not None:
        persistence = not args.no_persistence
        (o,), pers = speed_limits([params], engine, persistence=persistence)
        out['safe_speed_hit_mps'] = o.below
        out['occurrence_speed_mps'] = o.speed
        if persistence:
            onset, below, open_ = persistence_limits(pers[0])
            out['safe_speed_persistent_mps'] = below
            out['persistence_speed_mps'] = onset
            if open_:
                out['notes'].append('persistence undecided at speeds '
                                    + ', '.join(f'{u:.3g}' for u in open_) + ' m/s')
    if vc is None or vc <= 0.05:
        out['sensitivities'] = []
        out['notes'].append('no Hopf crossing inside 0.05 to 15 m/s: no sensitivity')
    else:
        sens = sensitivities(design, names, vc)
        out['sensitivities'] = [
            {'name': s.name, 'value': s.value, 'unit': s.unit, 'dv_crit_dx': s.dv_dx,
             'dv_crit_dx_unit': f'm/s per {s.unit}' if s.unit != '1' else 'm/s',
             'elasticity': None if not math.isfinite(s.elasticity) else s.elasticity}
            for s in sens]
        best = next((s for s in sens if math.isfinite(s.elasticity) and s.elasticity != 0),
                    None)
        if best is not None:
            out['best'] = {'name': best.name, 'direction': 'raise' if best.dv_dx > 0
                           else 'lower', 'percent_v_crit_per_percent': abs(best.elasticity)}
    return out


def print_safe_speed(out: dict, linear_only: bool) -> None:
    """Print today's ``--safe-speed`` answer in words."""
    vc = out['safe_speed_linear_mps']
    line = f'safe speed: linear {_fmt(vc)}'
    if not linear_only:
        line += (f", paper's criterion {_fmt(out['safe_speed_hit_mps'])} (shimmy from "
                 f"{_fmt(out['occurrence_speed_mps'])})")
        if 'safe_speed_persistent_mps' in out:
            line += (f", persistence {_fmt(out['safe_speed_persistent_mps'])} (stable limit "
                     f"cycle from {_fmt(out.get('persistence_speed_mps'))})")
    print(line)
    if out['sensitivities']:
        print(f"{'variable':>18} {'value':>12} {'d v_crit / dx':>14} {'unit':<20} "
              f"{'% per %':>8}")
        for s in out['sensitivities']:
            el = '-' if s['elasticity'] is None else f"{s['elasticity']:+.3f}"
            print(f"{s['name']:>18} {s['value']:>12.6g} {s['dv_crit_dx']:>14.5g} "
                  f"{s['dv_crit_dx_unit']:<20} {el:>8}")
    if 'best' in out:
        b = out['best']
        print(f"most effective: {b['direction']} {b['name']}: v_crit changes "
              f"{b['percent_v_crit_per_percent']:.3g} % per % of {b['name']}")
    for n in out['notes']:
        print(f'note: {n}')
    if 'plot' in out:
        print(f"plot: {out['plot']}")


def _plot_vary(design, res, folder: OutputFolder) -> Path:
    import numpy as np

    from caster_sim.physics import hopf

    from ..figures import plain_log_ticks, plt, save_figure
    name = res.parameter
    lo, hi = res.range
    xs = np.linspace(lo, hi, 400)
    vc = hopf.critical_speeds(design.arrays(**{name: xs}))
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=110)
    ax.plot(xs, vc, color='tab:blue', lw=1.5, label='linear critical speed')
    ax.axhline(res.max_speed_mps, color='k', lw=1, ls='--', label='required speed')
    for k, (label, iv, y) in enumerate((('linear', res.safe_linear, 0.06),
                                        ("paper's criterion", res.safe_hit, 0.04),
                                        ('persistence', res.safe_persistent, 0.02))):
        for a, b in iv or []:
            ax.axvspan(a, b, ymin=y - 0.008, ymax=y + 0.008, color=f'C{k + 2}', alpha=0.8,
                       label=f'safe: {label}')
    handles, labels = ax.get_legend_handles_labels()
    uniq = dict(zip(labels, handles))
    ax.legend(uniq.values(), uniq.keys(), fontsize=7, loc='upper center',
              bbox_to_anchor=(0.5, -0.14), ncol=3, frameon=False)    # never on the data
    ax.set_yscale('log')
    plain_log_ticks(ax.yaxis)
    ax.set_xlabel(f'{name} [{res.unit}]')
    ax.set_ylabel('speed [m/s]')
    ax.grid(alpha=0.3, which='both')
    ax.set_title(f'safe values of {name} up to {res.max_speed_mps:g} m/s', fontsize=9)
    return save_figure(fig, folder.path / 'design_vary.png', folder=folder)


def _plot_sensitivity(out: dict, folder: OutputFolder) -> Path:
    from ..figures import plt, save_figure
    rows = [s for s in out['sensitivities'] if s['elasticity'] is not None][::-1]
    fig, ax = plt.subplots(figsize=(6.0, 0.35 * len(rows) + 1.2), dpi=110)
    ax.barh([s['name'] for s in rows], [s['elasticity'] for s in rows],
            color=['tab:green' if s['elasticity'] > 0 else 'tab:red' for s in rows])
    ax.axvline(0, color='k', lw=0.8)
    ax.set_xlabel('% change of the linear critical speed per % change of the variable')
    ax.set_title(f"sensitivities at v_crit = {out['safe_speed_linear_mps']:.3g} m/s",
                 fontsize=9)
    return save_figure(fig, folder.path / 'design_sensitivity.png', folder=folder)
