"""The uncertainty options of ``design`` and ``chart``: what was measured, and how sure.

``--uncertain NAME=MEAN:STD`` (repeatable; also ``normal:``, ``lognormal:``,
``uniform:LO:HI``), ``--uncertain-from FILE`` (identify or calibrate ``--json``),
``--confidence P``, ``--mc-samples N``, ``--mc-sim-samples M``, ``--seed S``
(:mod:`caster_bench.chart.uncertain_input`, :mod:`caster_bench.chart.uncertainty`).
"""

from __future__ import annotations

from caster_sim.physics.params import ParameterError, ParamSpec

from ._common import argument_type, number

_SAMPLES = ParamSpec('1', 'Monte Carlo samples', 1, 10_000_000)
_SEED = ParamSpec('1', 'random seed', 0, 2 ** 63 - 1)
DEFAULT_CONFIDENCE = 0.95
DEFAULT_SIM_SAMPLES = 400
DEFAULT_SEED = 1


def _uncertain(text: str):
    from caster_bench.chart.uncertain_input import parse_uncertain
    return parse_uncertain(text)


def _confidence(text: str) -> float:
    from caster_bench.chart.uncertain_input import check_confidence
    return check_confidence(text)


def add_uncertain_arguments(p, linear_default: int, default_text: str | None = None) -> None:
    """Add the uncertainty options (``linear_default``: the linear criterion's samples).

    ``default_text`` says the default of --mc-samples where it depends on the question.
    """
    g = p.add_argument_group('uncertainty (measured parameters are never exact)')
    g.add_argument('--uncertain', action='append', default=[], metavar='NAME=MEAN:STD',
                   type=argument_type(_uncertain),
                   help='an uncertain design variable: normal (NAME=MEAN:STD or '
                        'NAME=normal:MEAN:STD), lognormal (NAME=lognormal:MEDIAN:SD_LOG) or '
                        'uniform (NAME=uniform:LO:HI), SI units; repeatable. A normal is '
                        'truncated to the valid designs and refused if more than 1 - P of it '
                        'lies outside')
    g.add_argument('--uncertain-from', action='append', default=[], metavar='FILE',
                   help='the JSON of caster-bench identify --json or calibrate --json: its 95 %% '
                        'intervals become the distributions, its covariance the correlations; '
                        'repeatable')
    g.add_argument('--confidence', type=argument_type(_confidence), default=None,
                   metavar='P', help=f'the probability of being safe, strictly between 0 and 1 '
                                     f'(default {DEFAULT_CONFIDENCE})')
    g.add_argument('--mc-samples', type=number('mc-samples', _SAMPLES, whole=True),
                   default=None, metavar='N',
                   help='Monte Carlo samples of the linear criterion with two or more uncertain '
                        f'variables (default {default_text or f"{linear_default:,}"}; one '
                        'variable is exact)')
    g.add_argument('--mc-sim-samples', type=number('mc-sim-samples', _SAMPLES, whole=True),
                   default=None, metavar='M',
                   help='Monte Carlo samples of the simulated criteria, the first M of the same '
                        f'draw (default {DEFAULT_SIM_SAMPLES})')
    g.add_argument('--seed', type=number('seed', _SEED, whole=True), default=None,
                   metavar='S', help=f'the random seed of the samples (default {DEFAULT_SEED})')
    p.set_defaults(mc_linear_default=linear_default)


def uncertain_given(args) -> bool:
    """Tell whether an uncertain variable was given; refuse its options without one."""
    given = bool(args.uncertain or args.uncertain_from)
    if not given:
        names = ('confidence', 'mc_samples', 'mc_sim_samples', 'seed')
        loose = [f'--{k.replace("_", "-")}' for k in names if getattr(args, k) is not None]
        if loose:
            raise ParameterError(f'{", ".join(loose)} given without an uncertain variable: '
                                 'add --uncertain NAME=MEAN:STD or --uncertain-from FILE')
    return given


def load_uncertainty(args, design):
    """Return the uncertainty of the options on ``design`` (chart.uncertainty.Uncertainty)."""
    from caster_bench.chart.uncertain_input import load_uncertain_file
    from caster_bench.chart.uncertainty import Uncertainty
    groups, notes = list(args.uncertain), []
    for path in args.uncertain_from:
        g, n = load_uncertain_file(path)
        groups.append(g)
        notes += n
    confidence = DEFAULT_CONFIDENCE if args.confidence is None else args.confidence
    unc = Uncertainty(design, groups, confidence)
    unc.notes[:0] = notes
    return unc


def budget(args, resolution: float = 0.01):
    """Return the samples and seed of the options (their defaults where not given)."""
    from caster_bench.chart.uncertain_design import Budget
    return Budget(n_linear=args.mc_samples or args.mc_linear_default,
                  n_sim=args.mc_sim_samples or DEFAULT_SIM_SAMPLES,
                  seed=DEFAULT_SEED if args.seed is None else args.seed,
                  resolution=resolution)
