"""``design --vary`` under uncertainty: the values of a variable safe with probability P.

For each value x of the design variable (the others uncertain as given), the probability
that the design is safe up to V; the answer is where it is at least P, found as every
``design --vary`` answer is (:func:`caster_bench.chart.inverse.find_intervals`: a grid,
then bisection of each change).

- **linear, one uncertain variable: exact.** The probability at x is the probability of
  the uncertain variable's safe set at x, in probability space (:func:`row_safe_mass`: the
  Hopf speeds of the (x, u) grid by continuation, every change bisected by the stability
  scan up to V).
- **linear, several: Monte Carlo** with common samples at every x (the probability is a
  step function of x; its steps are bisected): the Hopf speed of every (x, sample) by
  continuation along x.
- **paper's criterion, persistence: Monte Carlo** of the single-design verdict at V (the
  20 N hit decays within ten seconds; no stable limit cycle at V) for the first M
  samples at each x, stopped as soon as the verdict on P is sure either way (the answer is
  that of all M samples).

The sampling error of a Monte Carlo answer is stated as two sets on the grid of x: where
even the lower end of the 95 % Clopper-Pearson interval of the probability reaches P
(surely safe) and where its upper end does (possibly safe).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from caster_sim.physics import hopf
from caster_sim.physics.params import ParameterError

from .inverse import _coarse, find_intervals, hit_task, persistence_verdicts
from .uncertain_linear import U_TOL, speeds_along
from .uncertainty import Samples, Uncertainty, valid_designs

LINEAR_GRID = 201       # values of x of the linear criteria (then bisection)
X_TOL = 1e-9            # of the range: the linear edges
CHECK_GRID = 21         # values of x where every sample's design is checked valid
VARY_U_POINTS = 401     # probability grid of one uncertain variable at each x


def row_safe_mass(u: np.ndarray, safe: np.ndarray, judge, tol: float = U_TOL) -> np.ndarray:
    """Return the probability (length in u) of the safe set of each row of a grid of verdicts.

    ``safe`` (k, n) holds the verdicts at the probabilities ``u`` (n,); every change
    along a row is bisected with ``judge(rows, u) -> bool`` to ``tol``, all at once.
    """
    k = safe.shape[0]
    r, j = np.nonzero(safe[:, :-1] != safe[:, 1:])
    a, b = u[j].copy(), u[j + 1].copy()
    sa = safe[r, j].copy()
    while a.size and np.any(b - a > tol):
        mid = 0.5 * (a + b)
        s = np.asarray(judge(r, mid), dtype=bool)
        a, b = np.where(s == sa, mid, a), np.where(s == sa, b, mid)
    edges = np.where(sa, a, b)
    mass = np.zeros(k)
    start = np.where(safe[:, 0], u[0], np.nan)
    for row, e, was_safe in zip(r, edges, sa):
        if was_safe:
            mass[row] += e - start[row]
            start[row] = np.nan
        else:
            start[row] = e
    return mass + np.where(np.isnan(start), 0.0, u[-1] - start)


@dataclass
class Probability:
    """The probability of being safe at values of x.

    ``p`` the estimate from ``n`` samples at each x (None: exact), ``safe`` the verdict
    p >= P where it is decided otherwise (a stopped Monte Carlo).
    """

    p: np.ndarray
    n: np.ndarray | int | None
    safe: np.ndarray | None = None

    def verdict(self, P: float) -> np.ndarray:
        """Return where the probability is at least P."""
        return self.safe if self.safe is not None else self.p >= P - 1e-12

    def bounds(self, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Return the Clopper-Pearson interval of the probability (exact: the value)."""
        if self.n is None:
            return self.p, self.p
        n = np.broadcast_to(np.asarray(self.n, dtype=float), self.p.shape)
        k = np.rint(self.p * n)
        g = (1.0 - level) / 2.0
        with np.errstate(invalid='ignore', divide='ignore'):
            lo = np.where(k > 0, stats.beta.ppf(g, np.maximum(k, 1), n - k + 1), 0.0)
            hi = np.where(k < n, stats.beta.ppf(1.0 - g, k + 1, np.maximum(n - k, 1)), 1.0)
        return lo, hi


class LinearSafety:
    """P(linearly stable up to V) at values of x, exact or by Monte Carlo (module doc)."""

    def __init__(self, unc: Uncertainty, name: str, V: float, samples: Samples | None):
        self.unc, self.name, self.V = unc, name, V
        self.samples = samples
        self.evaluations = 0
        if unc.single is not None:
            self.u = np.linspace(0.0, 1.0, VARY_U_POINTS)
            self.theta = unc.single.ppf(self.u)

    def _arrays(self, xs, values):
        return self.unc.design.arrays(**{self.name: xs}, **values)

    def grid(self, xs: np.ndarray) -> Probability:
        """Return the probability at a grid of x (continuation over the grid)."""
        self.evaluations += xs.size
        if self.unc.single is not None:
            t = self.unc.single.name
            vc = hopf.critical_speed_map(self._arrays(xs[:, None], {t: self.theta[None, :]}))[0]
            return Probability(self._mass(xs, np.isnan(vc) | (vc > self.V)), None)
        vc = speeds_along(self.unc, self.name, xs, self.samples.values)
        self._last = (xs, vc)
        return Probability((np.isnan(vc) | (vc > self.V)).mean(axis=1), self.samples.n)

    def at(self, xs: np.ndarray) -> Probability:
        """Return the probability at a few values of x (bisection points)."""
        self.evaluations += xs.size
        if self.unc.single is not None:
            t = self.unc.single.name
            safe = hopf.stable_up_to(self._arrays(xs[:, None], {t: self.theta[None, :]}),
                                     self.V)
            return Probability(self._mass(xs, safe), None)
        gx, gv = self._last
        near = np.clip(np.searchsorted(gx, xs), 0, gx.size - 1)
        vals = {k: v[None, :] for k, v in self.samples.values.items()}
        p = self._arrays(xs[:, None], vals)
        shape = (xs.size, self.samples.n)
        vc, _ = hopf.continue_speeds({k: np.broadcast_to(a, shape) for k, a in p.items()},
                                     gv[near])
        return Probability((np.isnan(vc) | (vc > self.V)).mean(axis=1), self.samples.n)

    def _mass(self, xs: np.ndarray, safe: np.ndarray) -> np.ndarray:
        t = self.unc.single.name

        def judge(rows, u):
            return hopf.stable_up_to(self._arrays(xs[rows], {t: self.unc.single.ppf(u)}),
                                     self.V)
        return row_safe_mass(self.u, safe, judge)


class SimulatedSafety:
    """P(safe at V) at values of x by a simulated criterion, on the first M samples."""

    def __init__(self, unc: Uncertainty, name: str, V: float, samples: Samples, engine,
                 criterion: str):
        self.unc, self.name, self.V, self.samples = unc, name, V, samples
        self.engine, self.criterion = engine, criterion
        # safe iff at most this many samples fail (P_hat >= P)
        self.allowed = int(math.floor((1.0 - unc.confidence) * samples.n + 1e-9))
        self.evaluations = 0
        self.undecided: list[float] = []

    def _verdicts(self, pairs) -> list[bool]:
        """Safe verdicts of (x, sample) pairs, in one batch through the engine."""
        designs = [self.unc.design.caster(**{self.name: float(x)}, **self.samples.at(i))
                   for x, i in pairs]
        if self.criterion == 'hit':
            vcs = hopf.critical_speeds({k: np.array([d.as_dict()[k] for d in designs])
                                        for k in designs[0].as_dict()}) if designs else []
            tasks = [hit_task(d, self.V, None if not math.isfinite(v) else float(v))
                     for d, v in zip(designs, vcs)]
            return [r.get('shimmy') is False for r in self.engine.run(tasks, phase='hit')]
        rs = persistence_verdicts([(d, self.V) for d in designs], self.engine)
        self.undecided += [float(x) for (x, _), r in zip(pairs, rs) if r is None]
        return [r is False for r in rs]

    def at(self, xs: np.ndarray) -> Probability:
        """Return the probability at values of x, each stopped once its verdict on P is sure."""
        n, step = self.samples.n, max(24, self.samples.n // 4)
        fails = np.zeros(xs.size, dtype=int)
        done = np.zeros(xs.size, dtype=int)
        open_ = np.ones(xs.size, dtype=bool)
        while open_.any():
            pairs = [(xs[k], i) for k in np.nonzero(open_)[0]
                     for i in range(done[k], min(n, done[k] + step))]
            verdicts = self._verdicts(pairs)
            self.evaluations += len(pairs)
            pos = 0
            for k in np.nonzero(open_)[0]:
                m = min(n, done[k] + step) - done[k]
                fails[k] += m - sum(verdicts[pos:pos + m])
                done[k] += m
                pos += m
            open_ &= ~((fails > self.allowed) | (fails + (n - done) <= self.allowed))
        # the estimate from the samples run (its side of P is the verdict of all n)
        return Probability(1.0 - fails / done, done.copy(), fails <= self.allowed)

    grid = at


@dataclass
class UncertainRanges:
    """The ranges of one criterion safe with probability >= P, and their sampling error."""

    safe: list
    method: str
    samples: int | None
    evaluations: int
    surely_safe: list | None = None
    possibly_safe: list | None = None
    notes: list = field(default_factory=list)
    grid: tuple | None = None     # (x, probability, its 95 % interval lo, hi): for a plot

    def as_json(self) -> dict:
        """Return the ranges as JSON."""
        return {'safe': self.safe, 'method': self.method, 'samples': self.samples,
                'evaluations': self.evaluations, 'surely_safe': self.surely_safe,
                'possibly_safe': self.possibly_safe, 'notes': self.notes}


def _runs(xs: np.ndarray, ok: np.ndarray) -> list:
    """Return the stretches of the grid where ``ok`` holds, as [lo, hi] pairs."""
    out, start = [], None
    for i, (x, o) in enumerate(zip(xs, ok)):
        if o and start is None:
            start = x
        if not o and start is not None:
            out.append([float(start), float(xs[i - 1])])
            start = None
    if start is not None:
        out.append([float(start), float(xs[-1])])
    return out


def ranges(safety, lo: float, hi: float, n: int, tol: float, P: float, method: str
           ) -> UncertainRanges:
    """Return where ``safety``'s probability is at least P on [lo, hi] (module doc)."""
    grid_p = {}

    def judge_grid(xs):
        pr = safety.grid(xs)
        grid_p['xs'], grid_p['pr'] = xs, pr
        return pr.verdict(P)

    def judge(xs):
        return safety.at(np.asarray(xs, dtype=float)).verdict(P)
    iv = find_intervals(lo, hi, n, tol, judge, judge_grid)
    pr = grid_p['pr']
    n = None if pr.n is None else int(np.max(pr.n))
    out = UncertainRanges(iv.safe, method, n, safety.evaluations)
    blo, bhi = pr.bounds()
    out.grid = (grid_p['xs'], pr.p, blo, bhi)
    if pr.n is not None:
        out.surely_safe = _runs(grid_p['xs'], blo >= P)
        out.possibly_safe = _runs(grid_p['xs'], bhi >= P)
    return out


def check_valid_over(unc: Uncertainty, name: str, lo: float, hi: float,
                     samples: Samples | None) -> None:
    """Refuse a range of ``name`` over which the uncertain designs are not all valid."""
    xs = np.linspace(lo, hi, CHECK_GRID)
    if unc.single is not None:      # its valid interval at the design's own value
        t = unc.single.name
        vals = {t: np.array([unc.single.a, unc.single.b,
                             unc.groups[0].center()[t]])[None, :]}
    else:
        vals = {k: v[None, :] for k, v in samples.values.items()}
    ok = valid_designs(unc.design, {name: xs[:, None], **vals})
    bad = np.nonzero(~ok.all(axis=1))[0]
    if bad.size:
        raise ParameterError(
            f'--vary {name}: at {name}={xs[bad[0]]:g} some of the uncertain designs are no '
            f'valid casters ({", ".join(unc.names)} reach invalid values there): narrow the '
            'range or the distributions')


def vary_uncertain(unc: Uncertainty, name: str, lo: float, hi: float, V: float, budget,
                   engine=None, resolution: float = 0.01, linear_only: bool = False,
                   persistence: bool = True) -> dict:
    """Return the ranges of ``name`` safe up to V with probability >= P, by each criterion."""
    from .uncertain_design import draw
    if name in unc.names:
        raise ParameterError(f'--vary {name}: {name} is uncertain too; vary a variable that '
                             'is not (--uncertain, --uncertain-from)')
    P = unc.confidence
    exact = unc.single is not None
    samples = draw(unc, budget, linear_only)
    check_valid_over(unc, name, lo, hi, samples)
    out = {}
    lin = LinearSafety(unc, name, V, None if exact else samples.head(budget.n_linear))
    method = (f'exact: the probability of the safe set of {unc.single.name} at each value'
              if exact else f'Monte Carlo: {budget.n_linear} samples (seed {budget.seed}), '
              'the same at every value')
    out['linear'] = ranges(lin, lo, hi, LINEAR_GRID, X_TOL * (hi - lo), P, method)
    if linear_only:
        return {'answers': out, 'seed': None if samples is None else budget.seed}
    sims = samples.head(budget.n_sim)
    sim_method = (f'Monte Carlo: {sims.n} samples (seed {budget.seed}) at each value, '
                  'stopped once the verdict on P is sure')
    coarse, tol = _coarse(resolution), resolution * (hi - lo)
    for crit in ('hit',) + (('persistent',) if persistence else ()):
        s = SimulatedSafety(unc, name, V, sims, engine, crit)
        out[crit] = ranges(s, lo, hi, coarse, tol, P, sim_method)
        if s.undecided:
            out[crit].notes.append(f'persistence undecided (taken as unsafe) for '
                                   f'{len(s.undecided)} sampled designs')
    return {'answers': out, 'seed': budget.seed}
