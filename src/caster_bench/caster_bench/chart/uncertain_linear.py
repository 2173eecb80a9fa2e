"""The linear criterion under uncertainty: up to which speed a design is stable with probability P.

A design is linearly safe up to V when its Hopf speed is above V (or it has none up to
15 m/s). With uncertain variables the safe speed S = v_crit(X) is a random variable and
the answer is the largest V with P(S > V) >= P (the lower 1 - P quantile of S).

- **One uncertain variable: exact.** The probability of being unsafe at V is the
  probability of the set of values whose Hopf speed is at most V: that set is found in
  probability space (u = F(x) of the truncated distribution, so that its length is its
  probability) by :func:`caster_bench.chart.inverse.find_intervals` (a grid of
  U_POINTS values and bisection of every change to 1e-12), :func:`unsafe_probability`.
  Where v_crit is monotone in the variable over the support (checked on the grid, not
  assumed) the answer is v_crit at the variable's quantile, confirmed by that probability
  on either side of it; otherwise the probability is bisected in speed.
- **Several: Monte Carlo.** n samples (seeded), the Hopf speed of each by continuation
  of the crossing from the nominal design (:func:`caster_sim.physics.hopf.continue_speeds`,
  which scans where Newton's method or its guard fails, as the design map does), the
  estimate and its sampling interval from the order statistics
  (:mod:`caster_bench.chart.order_stats`). From SPREAD samples on they go to the workers
  (or the Dask cluster) in blocks of SPREAD_BLOCK; fewer take less than a second here.
"""

from __future__ import annotations

import math
import numpy as np

from caster_sim.physics import hopf
from caster_sim.physics.params import SPEED_MAX_MPS, SPEED_MIN_MPS

from .inverse import find_intervals
from .order_stats import SafeSpeed, from_order_statistics
from .uncertainty import Samples, Truncated, Uncertainty

U_POINTS = 2001       # probability grid of one uncertain variable
U_TOL = 1e-12         # bisection of the unsafe set in probability
V_REL = 1e-9          # the quantile confirmed this far either side; bisection in speed to it
BLOCK = 10_000        # samples per vectorised block of the Monte Carlo (fits the caches)
SPREAD = 500_000      # from this many samples on, blocks of SPREAD_BLOCK go to the workers
SPREAD_BLOCK = 100_000


def _stable(design, name: str, single: Truncated, V: float):
    def judge(u):
        return hopf.stable_up_to(design.arrays(**{name: single.ppf(u)}), V)
    return judge


def unsafe_probability(design, single: Truncated, V: float) -> float:
    """P(v_crit <= V) for one uncertain variable: the probability of its unsafe set (exact)."""
    iv = find_intervals(0.0, 1.0, U_POINTS, U_TOL, _stable(design, single.name, single, V))
    return float(min(1.0, max(0.0, 1.0 - sum(b - a for a, b in iv.safe))))


def _monotone(v: np.ndarray) -> int:
    """+1 (nondecreasing), -1 (nonincreasing) or 0; inf (no crossing) is the largest value."""
    with np.errstate(invalid='ignore'):      # inf - inf: nan, said equal next (no warning)
        d = np.diff(np.where(np.isfinite(v), v, np.inf))
    d = np.where(np.isnan(d), 0.0, d)        # inf - inf: equal
    if np.all(d >= 0):
        return 1
    if np.all(d <= 0):
        return -1
    return 0


def exact_safe_speed(unc: Uncertainty, confidence: float) -> SafeSpeed:
    """Return the linear answer for one uncertain variable (module doc): exact, no sampling.

    The candidate is v_crit at the variable's 1 - P (rising) or P (falling) quantile,
    the direction that of v_crit between the two; it is the answer when the probability
    of the unsafe set is at most 1 - P just below it and at least 1 - P just above it
    (V_REL either side). Otherwise that probability is bisected in speed.
    """
    single, design = unc.single, unc.design
    alpha = 1.0 - confidence
    name = single.name
    u = np.linspace(0.0, 1.0, U_POINTS)
    v = hopf.critical_speeds(design.arrays(**{name: single.ppf(u)}))
    v = np.where(np.isnan(v), np.inf, v)
    direction = _monotone(v)
    work = {'grid_values': U_POINTS,
            'monotone_over_support': {1: 'rising', -1: 'falling', 0: 'no'}[direction]}
    ends = hopf.critical_speeds(design.arrays(**{name: single.ppf([alpha, 1.0 - alpha])}))
    ends = np.where(np.isnan(ends), np.inf, ends)
    rising = direction > 0 or (direction == 0 and not ends[1] < ends[0])
    q = alpha if rising else 1.0 - alpha
    x_q = float(single.ppf(q))
    vq = float(hopf.critical_speeds(design.arrays(**{name: x_q})))
    if math.isnan(vq):
        ok = unsafe_probability(design, single, SPEED_MAX_MPS) <= alpha + 1e-9
    else:
        ok = (unsafe_probability(design, single, vq * (1 - V_REL)) <= alpha + 1e-9
              and unsafe_probability(design, single, vq * (1 + V_REL)) >= alpha - 1e-9)
    if not ok:
        return _bisect_speed(unc, confidence, work)
    way = ('it rises with it over the support' if direction > 0 else
           'it falls with it over the support' if direction < 0 else
           'it is not monotone over the whole support')
    out = SafeSpeed('linear', None if math.isnan(vq) else vq,
                    f'exact: the critical speed at the {100 * q:.4g} % quantile of {name} '
                    f'({name} = {x_q:.6g}; {way}), confirmed by the probability of the unsafe '
                    'set', work=work)
    out.work['quantile_value'] = x_q
    if out.speed is None:
        out.beyond = 'above'
        out.notes.append(f'linear: no Hopf crossing up to {SPEED_MAX_MPS:g} m/s with '
                         f'probability >= {confidence:g}')
    return out


def _bisect_speed(unc: Uncertainty, confidence: float, work: dict) -> SafeSpeed:
    """Return the largest V with P(v_crit <= V) <= 1 - P, by bisection in speed (exact)."""
    single, design, alpha = unc.single, unc.design, 1.0 - confidence
    method = (f'exact: the probability of the unsafe set of {single.name} bisected in speed '
              '(the critical speed is not monotone in it)')
    if unsafe_probability(design, single, SPEED_MAX_MPS) <= alpha:
        out = SafeSpeed('linear', None, method, beyond='above', work=work)
        out.notes.append(f'linear: no Hopf crossing up to {SPEED_MAX_MPS:g} m/s with '
                         f'probability >= {confidence:g}')
        return out
    if unsafe_probability(design, single, SPEED_MIN_MPS) > alpha:
        out = SafeSpeed('linear', None, method, beyond='below', work=work)
        out.notes.append(f'linear: unstable already at {SPEED_MIN_MPS:g} m/s with probability '
                         f'> {1 - confidence:g}')
        return out
    lo, hi = SPEED_MIN_MPS, SPEED_MAX_MPS
    steps = 0
    while hi / lo - 1.0 > V_REL:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if unsafe_probability(design, single, mid) <= alpha else (lo, mid)
        steps += 1
    work['speed_bisections'] = steps
    return SafeSpeed('linear', lo, method, work=work)


def _part(p: dict, start: int, size: int) -> dict:
    """Return designs start to start + size of ``p`` (scalars are every design's)."""
    return {k: a if np.ndim(a) == 0 else a[start:start + size] for k, a in p.items()}


def _block(args) -> np.ndarray:
    """Hopf speeds of one block of sampled designs (a worker's job): continuation from a guess."""
    p, guess, n = args
    return np.concatenate([hopf.continue_speeds(_part(p, s, BLOCK), guess)[0]
                           for s in range(0, n, BLOCK)]) if n else np.zeros(0)


def sample_critical_speeds(unc: Uncertainty, samples: Samples, executor=None) -> np.ndarray:
    """Return the Hopf speed [m/s] of every sample (nan: none up to 15 m/s), by continuation."""
    guess = float(hopf.critical_speeds(unc.nominal.arrays()))
    # the sampled variables as arrays, the fixed ones as scalars (no copy per sample)
    p = {k: a if np.ndim(a) == 0 else np.ascontiguousarray(a)
         for k, a in unc.design.arrays(**samples.values).items()}
    n = samples.n
    if executor is None or n < SPREAD:
        return _block((p, guess, n))
    starts = range(0, n, SPREAD_BLOCK)
    blocks = [(_part(p, s, SPREAD_BLOCK), guess, min(SPREAD_BLOCK, n - s)) for s in starts]
    out = [None] * len(blocks)
    for i, v in executor.run(_block, blocks):
        out[i] = v
    return np.concatenate(out)


def monte_carlo_safe_speed(unc: Uncertainty, samples: Samples, confidence: float,
                           executor=None) -> tuple[SafeSpeed, np.ndarray]:
    """Return the linear answer from samples (module doc); also every sample's Hopf speed."""
    vc = sample_critical_speeds(unc, samples, executor)
    s = np.where(np.isnan(vc), np.inf, vc)
    out = from_order_statistics(
        'linear', s, confidence,
        f'Monte Carlo: {samples.n} samples (seed {samples.seed}), the Hopf speed of each by '
        'continuation from the nominal design (a scan where it fails)')
    return out, vc


def speeds_along(unc: Uncertainty, name: str, xs: np.ndarray, values: dict) -> np.ndarray:
    """Return the Hopf speeds (k, n) of n sampled designs at each of k values of ``name``.

    Sample by sample along x: each column continued from the one before (the first from
    the nominal design's crossing). ``values`` maps variables to arrays of n (or scalars).
    """
    n = max(np.size(v) for v in values.values())
    cols = []
    guess = np.full(n, float(hopf.critical_speeds(unc.nominal.arrays(**{name: float(xs[0])}))))
    for x in xs:
        p = unc.design.arrays(**{name: float(x)}, **values)
        guess = hopf.continue_speeds(
            {k: np.broadcast_to(np.asarray(a, dtype=float), (n,)) for k, a in p.items()},
            guess)[0]
        cols.append(guess)
    return np.stack(cols)
