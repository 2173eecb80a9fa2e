"""A quantile from samples and its sampling interval, from the order statistics.

The safe speed at confidence P is the largest speed V with P(S >= V) >= P, S a design's
safe speed: the lower (1 - P)-quantile of S. From n independent samples it is estimated by
the m-th smallest, m = n - ceil(P n) + 1 (then at least P n of the samples are safe up to
it, and fewer are beyond it). Its sampling interval needs no assumption on the
distribution: the number of samples below the true quantile is binomial(n, 1 - P), so the
l-th and u-th smallest samples, l and u its LEVEL/2 and 1 - LEVEL/2 quantiles (u one
more), bracket the true quantile with probability at least LEVEL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from caster_sim.physics.params import SPEED_MAX_MPS, SPEED_MIN_MPS

LEVEL = 0.95     # of the sampling interval (not the confidence P of the answer)


@dataclass(frozen=True)
class Ranks:
    """The 1-based ranks of the estimate (m) and of the interval's ends (l, u)."""

    l: int   # noqa: E741 (the order statistic's customary name)
    m: int
    u: int
    n: int

    def as_json(self) -> dict:
        """Return the ranks as JSON."""
        return {'lower': self.l, 'estimate': self.m, 'upper': self.u, 'of': self.n}


def min_samples(confidence: float, level: float = LEVEL) -> int:
    """Return the fewest samples that give the sampling interval both its ends."""
    alpha = min(1.0 - confidence, confidence)
    return int(math.floor(math.log((1.0 - level) / 2.0) / math.log(1.0 - alpha))) + 1


def ranks(n: int, confidence: float, level: float = LEVEL) -> Ranks:
    """Return the ranks of the estimate and its interval for n samples (ValueError: too few)."""
    alpha = 1.0 - confidence
    m = n - int(math.ceil(round(confidence * n, 9))) + 1
    g = (1.0 - level) / 2.0
    low = int(stats.binom.ppf(g, n, alpha))
    up = int(stats.binom.ppf(1.0 - g, n, alpha)) + 1
    if low < 1 or up > n:
        raise ValueError(f'{n} samples are too few for a {100 * level:g} % sampling interval '
                         f'at confidence {confidence:g}: at least {min_samples(confidence)}')
    return Ranks(max(low, 1), min(max(m, 1), n), min(up, n), n)


def order_statistics(values: np.ndarray, r: Ranks) -> tuple[float, float, float]:
    """Return the l-th, m-th and u-th smallest of ``values`` (1-based ranks)."""
    s = np.partition(np.asarray(values, dtype=float), sorted({r.l - 1, r.m - 1, r.u - 1}))
    return float(s[r.l - 1]), float(s[r.m - 1]), float(s[r.u - 1])


@dataclass
class SafeSpeed:
    """The safe speed of one criterion at a confidence: the answer and how it was got.

    ``speed`` None with ``beyond`` 'above': safe over the whole speed range (0.05 to
    15 m/s) with that probability; 'below': not even at the lowest speed.
    """

    criterion: str
    speed: float | None
    method: str
    samples: int | None = None
    interval: tuple[float | None, float | None] | None = None
    ranks: Ranks | None = None
    beyond: str | None = None
    notes: list[str] = field(default_factory=list)
    work: dict = field(default_factory=dict)

    def as_json(self) -> dict:
        """Return the answer as JSON (the sampling interval as ``[lo, hi]``, None if exact)."""
        return {'speed_mps': self.speed, 'method': self.method, 'samples': self.samples,
                'sampling_interval_mps': None if self.interval is None else list(self.interval),
                'sampling_interval_level': None if self.interval is None else 0.95,
                'ranks': None if self.ranks is None else self.ranks.as_json(),
                'beyond_range': self.beyond, 'notes': self.notes, 'work': self.work}


def finite_speed(v: float) -> float | None:
    """Return a safe speed [m/s] as JSON: None for the infinite (safe over the whole range)."""
    return float(v) if math.isfinite(v) else None


def from_order_statistics(criterion: str, values: np.ndarray, confidence: float,
                          method: str, work: dict | None = None) -> SafeSpeed:
    """Return the answer of a criterion from its samples' safe speeds (inf: safe everywhere)."""
    r = ranks(values.size, confidence)
    return from_ranks(criterion, order_statistics(values, r), r, confidence, method, work)


def from_ranks(criterion: str, stat: tuple[float, float, float], r: Ranks, confidence: float,
               method: str, work: dict | None = None) -> SafeSpeed:
    """Return the answer of a criterion from its (l-th, m-th, u-th) smallest safe speeds."""
    lo, est, hi = stat
    out = SafeSpeed(criterion, finite_speed(est), method, r.n,
                    (finite_speed(lo), finite_speed(hi)), r, work=dict(work or {}))
    if not math.isfinite(est):
        out.beyond = 'above'
        out.notes.append(f'{criterion}: safe over the whole speed range (up to '
                         f'{SPEED_MAX_MPS:g} m/s) with probability >= {confidence:g}')
    elif est <= 0.0:
        out.speed, out.beyond = None, 'below'
        out.notes.append(f'{criterion}: not safe even at the lowest speed '
                         f'({SPEED_MIN_MPS:g} m/s) with probability >= {confidence:g}')
    return out
