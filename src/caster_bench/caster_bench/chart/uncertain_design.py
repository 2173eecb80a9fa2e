"""``design --safe-speed`` under uncertainty: the speed up to which a design is safe.

Safe with probability at least P (the confidence), by each criterion of
:mod:`caster_bench.chart.inverse`: linear (exact for one uncertain variable, Monte Carlo
otherwise: :mod:`caster_bench.chart.uncertain_linear`), the paper's criterion and
persistence (Monte Carlo of the chart's searches, each stopped where the order statistics
no longer need it: :mod:`caster_bench.chart.uncertain_search`). The samples are drawn
once (seeded); the simulated criteria take the first ``n_sim`` of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from caster_sim.physics.params import ParameterError

from .order_stats import SafeSpeed, from_ranks, ranks
from .uncertain_linear import exact_safe_speed, monte_carlo_safe_speed, sample_critical_speeds
from .uncertain_search import (HIT, PERSISTENT_C, SampleSearch, grid_speeds, select,
                               undecided_count)
from .uncertainty import Samples, Uncertainty


@dataclass(frozen=True)
class Budget:
    """How the answer is sampled: samples of the linear and of the simulated criteria, seed."""

    n_linear: int
    n_sim: int
    seed: int
    resolution: float = 0.01      # m/s, of each sample's occurrence and persistence search


def check_samples(n: int, confidence: float, option: str) -> None:
    """Refuse too few samples for the sampling interval at this confidence (one line)."""
    try:
        ranks(n, confidence)
    except ValueError as exc:
        raise ParameterError(f'{option} {n}: {exc}') from None


def draw(unc: Uncertainty, budget: Budget, linear_only: bool) -> Samples | None:
    """Check the sample counts and draw the samples both kinds of criteria take (or None).

    The linear Monte Carlo takes the first ``n_linear`` (none when one variable makes it
    exact), the simulated criteria the first ``n_sim``.
    """
    P = unc.confidence
    exact = unc.single is not None
    if not exact:
        check_samples(budget.n_linear, P, '--mc-samples')
    if not linear_only:
        check_samples(budget.n_sim, P, '--mc-sim-samples')
    n = max(0 if exact else budget.n_linear, 0 if linear_only else budget.n_sim)
    return unc.sample(n, budget.seed) if n else None


def simulated_safe_speeds(unc: Uncertainty, samples: Samples, crit: np.ndarray,
                          engine, resolution: float, persistence: bool = True
                          ) -> dict[str, SafeSpeed]:
    """Return the paper's criterion (and persistence) at confidence P from the samples."""
    r = ranks(samples.n, unc.confidence)
    speeds = grid_speeds()
    searches = [SampleSearch(unc.design.caster(**samples.at(i)),
                             None if not np.isfinite(crit[i]) else float(crit[i]), speeds,
                             resolution) for i in range(samples.n)]
    criteria = [HIT] + ([PERSISTENT_C] if persistence else [])
    before = {k: (v.points, v.integrated_s) for k, v in engine.stats.items()}
    stat = select(searches, criteria, r, engine)
    work = {'rounds': stat['rounds'], 'resolution_mps': resolution,
            'points': {k: v.points - before.get(k, (0, 0))[0] for k, v in engine.stats.items()},
            'simulated_s': round(sum(v.integrated_s - before.get(k, (0, 0.0))[1]
                                     for k, v in engine.stats.items()), 1),
            'samples_walked_to_shimmy': sum(1 for s in searches if not s.walking)}
    method = (f'Monte Carlo: {samples.n} samples (seed {samples.seed}), each design searched '
              'as design --safe-speed does, only as far as the order statistics need')
    out = {}
    for c, label in ((HIT, "paper's criterion"), (PERSISTENT_C, 'persistence')):
        if c in criteria:
            out[c] = from_ranks(label, stat[c], r, unc.confidence, method, work)
    if persistence:
        n_und = undecided_count(searches)
        if n_und:
            out[PERSISTENT_C].notes.append(
                f'persistence undecided (taken as unsafe) at a speed of {n_und} of the '
                f'{samples.n} sampled designs')
    return out


def safe_speeds(unc: Uncertainty, budget: Budget, engine=None, linear_only: bool = False,
                persistence: bool = True, executor=None) -> tuple[dict[str, SafeSpeed], dict]:
    """Every criterion's safe speed at the confidence of ``unc``, and the samples' summary.

    The summary's ``linear_speeds`` holds the Hopf speeds of the linear Monte Carlo (None
    when exact).

    ``engine`` (a SweepEngine) runs the simulations; ``executor`` takes the linear Monte
    Carlo blocks of very many samples.
    """
    P = unc.confidence
    exact = unc.single is not None
    samples = draw(unc, budget, linear_only)
    out: dict[str, SafeSpeed] = {}
    vc = None
    if exact:
        out['linear'] = exact_safe_speed(unc, P)
    else:
        out['linear'], vc = monte_carlo_safe_speed(unc, samples.head(budget.n_linear), P,
                                                   executor)
    summary = {'seed': budget.seed if samples is not None else None,
               'drawn': 0 if samples is None else samples.n,
               'rejected_fraction': None if samples is None else samples.rejected_fraction}
    # the linear Monte Carlo's Hopf speeds, for a plot (not JSON)
    summary['linear_speeds'] = vc
    if linear_only:
        return out, summary
    sims = samples.head(budget.n_sim)
    crit = vc[:budget.n_sim] if vc is not None and vc.size >= budget.n_sim else \
        sample_critical_speeds(unc, sims)
    out.update(simulated_safe_speeds(unc, sims, crit, engine, budget.resolution, persistence))
    return out, summary
