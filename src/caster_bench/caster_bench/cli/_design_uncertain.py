"""``caster-bench design`` with uncertain variables: the answers at confidence P (words, JSON)."""

from __future__ import annotations

from ._common import print_json

_LABELS = (('linear', 'linear stability'), ('hit', "paper's criterion (20 N hit, 10 s)"),
           ('persistent', 'persistence (no stable limit cycle)'))


def _engine(args):
    from .design import _engine as engine
    return engine(args)


def safe_speed_uncertain(args, design, plots=None) -> int:
    """``design --safe-speed`` with --uncertain / --uncertain-from (docs/commands.md).

    ``plots``: the checked OutputFolder of --plot (None: no plot).
    """
    from caster_bench.chart.uncertain_design import safe_speeds
    from caster_bench.chart.uncertain_linear import SPREAD

    from ._uncertain import budget, load_uncertainty
    from .design import safe_speed_answer
    unc = load_uncertainty(args, design)
    b = budget(args)
    persistence = not args.no_persistence
    engine = None if args.linear_only else _engine(args)
    executor = engine.executor if engine is not None else None
    if executor is None and unc.single is None and b.n_linear >= SPREAD:
        from .chart import _executor
        executor = _executor(args)       # the linear Monte Carlo's blocks alone
    try:
        if args.benchmark:
            from caster_bench.perf.uncertain_baseline import (benchmark_safe_speed,
                                                              print_safe_speed_benchmark)
            figures = benchmark_safe_speed(unc, b, engine, persistence)
            print_json(figures) if args.json else print_safe_speed_benchmark(figures)
            return 0
        answers, drawn = safe_speeds(unc, b, engine, args.linear_only, persistence,
                                     executor)
        nominal = safe_speed_answer(args, unc.nominal, engine)
    finally:
        if engine is not None:
            engine.close()
        elif executor is not None:
            executor.close()
    speeds = drawn.pop('linear_speeds')
    out = uncertain_json(unc, answers, drawn)
    out['nominal'] = nominal
    if plots is not None:
        from caster_bench.chart.uncertain_plots import plot_safe_speed
        out['plot'] = str(plot_safe_speed(unc, answers, nominal, speeds, plots))
    if args.json:
        print_json(out)
        return 0
    print(f'safe speed with probability >= {unc.confidence:g} ({unc.text()}):')
    for key, label in _LABELS:
        if key in answers:
            print(f'  {label:<38} {_speed_text(answers[key])}')
    print('nominal (every uncertain variable at its centre): ' + ', '.join(
        f'{label.split(" (")[0]} {_fmt(nominal.get(f"safe_speed_{key}_mps"))}'
        for key, label in _LABELS if f'safe_speed_{key}_mps' in nominal))
    for n in out['notes']:
        print(f'note: {n}')
    if 'plot' in out:
        print(f"plot: {out['plot']}")
    return 0


def uncertain_json(unc, answers: dict, drawn: dict) -> dict:
    """Return the JSON of the answers at confidence P: one speed per criterion, method, samples."""
    out = {'confidence': unc.confidence}
    for key, _ in _LABELS:
        if key in answers:
            out[f'safe_speed_{key}_mps'] = answers[key].speed
    out['method'] = {k: a.method for k, a in answers.items()}
    out['samples'] = {k: a.samples for k, a in answers.items()}
    out['seed'] = drawn['seed']
    out['sampling_interval_level'] = 0.95
    out['sampling_interval_mps'] = {k: None if a.interval is None else list(a.interval)
                                    for k, a in answers.items()}
    out['criteria'] = {k: a.as_json() for k, a in answers.items()}
    out['uncertain'] = unc.as_json()
    out['draw'] = drawn
    out['notes'] = list(unc.notes) + [n for a in answers.values() for n in a.notes]
    return out


def _fmt(v) -> str:
    return '-' if v is None else f'{v:.4g} m/s'


def _speed_text(a) -> str:
    lo, hi = a.interval if a.interval is not None else (None, None)
    digits = 4       # enough to tell the ends of a narrow interval apart
    while (lo is not None and hi is not None and digits < 8
           and f'{lo:.{digits}g}' == f'{hi:.{digits}g}' and lo != hi):
        digits += 1
    if a.speed is None:
        head = ('above the speed range (15 m/s)' if a.beyond == 'above' else
                'below the lowest speed (0.05 m/s)')
    else:
        head = f'{a.speed:.{digits}g} m/s'
    if a.samples is None:
        return f'{head}  (exact)'
    top = 'above the range' if hi is None else f'{hi:.{digits}g} m/s'
    span = ('-' if lo is None else f'{lo:.{digits}g}') + ' to ' + top
    res = a.work.get('resolution_mps')
    each = '' if res is None else f'; each sample searched to {res:g} m/s'
    return f'{head}  ({a.samples} samples; 95 % sampling interval {span}{each})'


def vary_uncertain(args, design, var, lo: float, hi: float, plots=None) -> int:
    """``design --vary`` with --uncertain / --uncertain-from (docs/commands.md).

    ``plots``: the checked OutputFolder of --plot (None: no plot).
    """
    from caster_bench.chart.inverse import vary
    from caster_bench.chart.uncertain_vary import vary_uncertain as ranges_of

    from ._uncertain import budget, load_uncertainty
    from .design import VARY_SAMPLES
    if args.benchmark:
        from caster_sim.physics.params import ParameterError
        raise ParameterError('--benchmark with uncertain variables goes with --safe-speed')
    unc = load_uncertainty(args, design)
    args.mc_linear_default = VARY_SAMPLES
    b = budget(args, args.resolution)
    V, persistence = args.max_speed, not args.no_persistence
    engine = None if args.linear_only else _engine(args)
    try:
        res = ranges_of(unc, var.name, lo, hi, V, b, engine, args.resolution,
                        args.linear_only, persistence)
        nominal = vary(unc.nominal, var.name, lo, hi, V, engine, args.resolution,
                       args.linear_only, persistence).as_json()
    finally:
        if engine is not None:
            engine.close()
    answers = res['answers']
    out = {'parameter': var.name, 'unit': var.spec.unit, 'range': [lo, hi],
           'max_speed_mps': V, 'confidence': unc.confidence}
    for key, _ in _LABELS:
        out[f'safe_{key}'] = answers[key].safe if key in answers else None
    out['method'] = {k: a.method for k, a in answers.items()}
    out['samples'] = {k: a.samples for k, a in answers.items()}
    out['seed'] = res['seed']
    out['sampling'] = {k: {'surely_safe': a.surely_safe, 'possibly_safe': a.possibly_safe}
                       for k, a in answers.items() if a.samples is not None}
    out['criteria'] = {k: a.as_json() for k, a in answers.items()}
    out['uncertain'] = unc.as_json()
    out['nominal'] = nominal
    out['notes'] = list(unc.notes) + [n for a in answers.values() for n in a.notes]
    if plots is not None:
        from caster_bench.chart.uncertain_plots import plot_vary
        out['plot'] = str(plot_vary(var.name, var.spec.unit, (lo, hi), V, unc, answers,
                                    nominal, plots))
    if args.json:
        print_json(out)
        return 0
    print(f'design: {var.name} from {lo:g} to {hi:g} {var.spec.unit}, safe up to {V:g} m/s '
          f'with probability >= {unc.confidence:g} ({unc.text()})')
    for key, label in _LABELS:
        a = answers.get(key)
        if a is None:
            print(f'  {label:<38} not computed')
            continue
        how = 'exact' if a.samples is None else f'{a.samples} samples'
        print(f'  {label:<38} {_ranges(a.safe)}  ({how})')
        if a.samples is not None:
            print(f'  {"":<38} sampling: surely safe {_ranges(a.surely_safe)}, possibly '
                  f'safe {_ranges(a.possibly_safe)}')
    print('nominal (every uncertain variable at its centre): ' + ', '.join(
        f'{label.split(" (")[0]} {_ranges(nominal.get(f"safe_{key}"))}'
        for key, label in _LABELS))
    for n in out['notes']:
        print(f'note: {n}')
    if 'plot' in out:
        print(f"plot: {out['plot']}")
    return 0


def _ranges(iv) -> str:
    if iv is None:
        return 'not computed'
    return 'nowhere' if not iv else ', '.join(f'[{a:.6g}, {b:.6g}]' for a, b in iv)
