"""Uncertain design variables: their distributions, physical edges and samples.

A source of uncertainty is a :class:`Normal` group (one or more variables jointly normal,
in the variables themselves or in their logarithms: ``log=True``, a lognormal) or a
:class:`Uniform` (one variable between two values). Groups are independent of each other;
the variables of one group keep their correlations (the covariance a fit gives).

**The edge of the physical range.** A normal distribution reaches values no caster has
(a negative c_A). Such values are cut off: the distribution is *truncated* to the designs
that are valid (every parameter inside its range of
:data:`caster_sim.physics.params.SPECS`, the mass centre inside the eccentric length) and
renormalised. The mass cut off is reported (``truncated_mass``), and a distribution is
refused when it is more than 1 - P (P the confidence asked for): then the answer, which is
about the worst 1 - P of the casters, would depend on how impossible values are treated
rather than on what was measured. One variable: the cut is computed exactly (the valid
interval around the centre and the distribution's CDF); several: by rejection of the
invalid samples, the rejected fraction of the first batch being the estimate. A uniform
distribution must lie inside the valid designs (its ends are checked, nothing is cut).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from caster_sim.physics.design import Design, variable
from caster_sim.physics.params import SPECS, ParameterError

Z95 = 1.959963984540054
TAIL_SD = 40.0          # beyond this many standard deviations a normal has no mass (double)
_EDGE_GRID = 2001       # values scanned for the valid interval of one variable
_EDGE_STEPS = 60        # bisection steps of each end of that interval
_LN_MAX = math.log(sys.float_info.max)


@dataclass(frozen=True)
class Normal:
    """Variables jointly normal (``log``: their logarithms jointly normal, a lognormal).

    ``mean`` and ``cov`` are those of the variables, or of their natural logarithms.
    """

    names: tuple[str, ...]
    mean: tuple[float, ...]
    cov: tuple[tuple[float, ...], ...]
    log: bool = False
    source: str = ''

    @property
    def kind(self) -> str:
        """'normal' or 'lognormal'."""
        return 'lognormal' if self.log else 'normal'

    def center(self) -> dict[str, float]:
        """Return the central values: the means (normal) or the medians (lognormal)."""
        m = np.asarray(self.mean)
        return dict(zip(self.names, (float(x) for x in (np.exp(m) if self.log else m))))

    def sd(self) -> np.ndarray:
        """Return the standard deviations (of the logarithms for a lognormal)."""
        return np.sqrt(np.diag(np.asarray(self.cov)))

    def _factor(self) -> np.ndarray:
        c = np.asarray(self.cov, dtype=float)
        try:
            return np.linalg.cholesky(c)
        except np.linalg.LinAlgError:    # singular (a correlation of +-1): eigenvectors
            w, v = np.linalg.eigh(c)
            return v * np.sqrt(np.clip(w, 0.0, None))

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` samples, an (n, k) array of the variables' values."""
        z = rng.standard_normal((n, len(self.names)))
        x = np.asarray(self.mean) + z @ self._factor().T
        return np.exp(x) if self.log else x

    def cdf(self, x):
        """CDF of the one variable of the group at ``x`` (untruncated)."""
        x = np.asarray(x, dtype=float)
        m, s = self.mean[0], math.sqrt(self.cov[0][0])
        if self.log:
            with np.errstate(divide='ignore'):
                return stats.norm.cdf((np.log(np.maximum(x, 0.0)) - m) / s)
        return stats.norm.cdf((x - m) / s)

    def ppf(self, q):
        """Quantile of the one variable of the group at probability ``q`` (untruncated)."""
        m, s = self.mean[0], math.sqrt(self.cov[0][0])
        x = m + s * stats.norm.ppf(np.asarray(q, dtype=float))
        return np.exp(x) if self.log else x

    def reach(self) -> tuple[float, float]:
        """Return the values beyond which the one variable has no mass in double precision."""
        m, s = self.mean[0], math.sqrt(self.cov[0][0])
        lo, hi = m - TAIL_SD * s, m + TAIL_SD * s
        if not self.log:
            return lo, hi
        # a wide lognormal reaches past the largest double: its reach is then unbounded
        return math.exp(lo), (math.exp(hi) if hi < _LN_MAX else math.inf)

    def as_json(self) -> dict:
        """Return the distribution as JSON: kind, names, centre, deviations, correlations."""
        sd = self.sd()
        c = np.asarray(self.cov)
        out = {'kind': self.kind, 'names': list(self.names), 'source': self.source,
               ('median' if self.log else 'mean'): self.center(),
               ('sd_log' if self.log else 'sd'): dict(zip(self.names, (float(x) for x in sd)))}
        if len(self.names) > 1:
            with np.errstate(invalid='ignore', divide='ignore'):
                r = c / np.outer(sd, sd)
            out['correlation'] = [[float(x) if math.isfinite(x) else None for x in row]
                                  for row in r]
        return out

    def text(self) -> str:
        """Return the distribution in words, as the command lines print it."""
        sd = self.sd()
        parts = []
        for n, c, s in zip(self.names, self.center().values(), sd):
            parts.append(f'{n} lognormal(median {c:.4g}, sd of ln {s:.3g})' if self.log
                         else f'{n} normal({c:.4g}, sd {s:.3g})')
        if len(self.names) == 2:
            parts.append(f'correlation {self.cov[0][1] / (sd[0] * sd[1]):+.3f}')
        return ', '.join(parts)


@dataclass(frozen=True)
class Uniform:
    """One variable uniform between ``lo`` and ``hi``."""

    name: str
    lo: float
    hi: float
    source: str = ''

    kind = 'uniform'

    @property
    def names(self) -> tuple[str, ...]:
        """The one variable, as a tuple."""
        return (self.name,)

    def center(self) -> dict[str, float]:
        """Return the middle of the range."""
        return {self.name: 0.5 * (self.lo + self.hi)}

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` samples, an (n, 1) array."""
        return (self.lo + (self.hi - self.lo) * rng.random(n))[:, None]

    def cdf(self, x):
        """CDF at ``x``."""
        return np.clip((np.asarray(x, dtype=float) - self.lo) / (self.hi - self.lo), 0.0, 1.0)

    def ppf(self, q):
        """Quantile at probability ``q``."""
        return self.lo + (self.hi - self.lo) * np.asarray(q, dtype=float)

    def reach(self) -> tuple[float, float]:
        """Return the range itself."""
        return self.lo, self.hi

    def as_json(self) -> dict:
        """Return the distribution as JSON."""
        return {'kind': 'uniform', 'names': [self.name], 'source': self.source,
                'lo': self.lo, 'hi': self.hi}

    def text(self) -> str:
        """Return the distribution in words."""
        return f'{self.name} uniform({self.lo:.4g}, {self.hi:.4g})'


def valid_designs(design: Design, values: dict) -> np.ndarray:
    """Tell which designs are valid casters: ``values`` maps variables to arrays.

    Every physical parameter inside its range (SPECS), every derived variable (e, H)
    inside its own, and the mass centre inside the eccentric length (r_a < e): the checks
    of CasterParams, on arrays.
    """
    p = design.arrays(**values)
    shape = np.broadcast_shapes(*(np.shape(v) for v in p.values()))
    ok = np.ones(shape, dtype=bool)

    def inside(spec, x):
        x = np.asarray(x, dtype=float)
        low = x > spec.low if spec.low_open else x >= spec.low
        return np.isfinite(x) & low & (x <= spec.high)
    for name, spec in SPECS.items():
        ok &= inside(spec, p[name])
    for name, x in values.items():
        if name not in SPECS:
            ok &= inside(variable(name).spec, x)
    return ok & (np.asarray(p['r_a']) < np.asarray(p['eccentric_length']))


@dataclass(frozen=True)
class Truncated:
    """One uncertain variable, its distribution cut to the valid interval [a, b]."""

    dist: Normal | Uniform
    a: float
    b: float

    @property
    def name(self) -> str:
        """The variable."""
        return self.dist.names[0]

    @property
    def cut(self) -> float:
        """The probability of the untruncated distribution outside [a, b]."""
        fa, fb = self.dist.cdf([self.a, self.b])
        return float(max(0.0, fa + (1.0 - fb)))

    def ppf(self, q):
        """Return the truncated distribution's quantile at probability ``q`` (0 -> a, 1 -> b)."""
        fa, fb = (float(x) for x in self.dist.cdf([self.a, self.b]))
        q = np.asarray(q, dtype=float)
        x = self.dist.ppf(fa + q * (fb - fa))
        return np.clip(np.where(q <= 0.0, self.a, np.where(q >= 1.0, self.b, x)),
                       self.a, self.b)


def valid_interval(design: Design, dist, center: float) -> tuple[float, float]:
    """Return the valid values of ``dist``'s one variable around ``center`` (a valid value).

    Within the variable's reach (its spec range and the distribution's mass): a grid of
    _EDGE_GRID values, the nearest invalid one on either side of the centre, and between
    it and the valid grid value next to it a bisection to the valid side.
    """
    name = dist.names[0]
    spec = variable(name).spec
    lo, hi = dist.reach()
    lo, hi = max(lo, spec.low), min(hi, spec.high)
    xs = np.linspace(lo, hi, _EDGE_GRID)
    ok = valid_designs(design, {name: xs})

    def valid(x: float) -> bool:
        return bool(valid_designs(design, {name: np.array([x])})[0])

    def edge(inner: float, outer: float) -> float:
        for _ in range(_EDGE_STEPS):
            mid = 0.5 * (inner + outer)
            inner, outer = (mid, outer) if valid(mid) else (inner, mid)
        return inner
    below = np.nonzero(~ok & (xs < center))[0]
    above = np.nonzero(~ok & (xs > center))[0]
    if below.size:
        j = below[-1]
        a = edge(xs[j + 1] if xs[j + 1] < center else center, xs[j])
    else:
        a = xs[0]
    if above.size:
        k = above[0]
        b = edge(xs[k - 1] if xs[k - 1] > center else center, xs[k])
    else:
        b = xs[-1]
    return float(min(a, center)), float(max(b, center))


@dataclass
class Samples:
    """Sampled values of the uncertain variables (arrays of n each) and how they were got."""

    values: dict[str, np.ndarray]
    seed: int
    rejected_fraction: float

    @property
    def n(self) -> int:
        """The number of samples."""
        return len(next(iter(self.values.values())))

    def head(self, n: int) -> 'Samples':
        """Return the first ``n`` samples (a sample of n of the same distribution)."""
        return Samples({k: v[:n] for k, v in self.values.items()}, self.seed,
                       self.rejected_fraction)

    def at(self, i: int) -> dict[str, float]:
        """Sample ``i`` as {variable: value}."""
        return {k: float(v[i]) for k, v in self.values.items()}


@dataclass
class Uncertainty:
    """Every uncertain variable of a design and the confidence asked for.

    ``design`` holds the fixed values, ``nominal`` the design with each uncertain
    variable at its centre (mean, median or middle).
    """

    design: Design
    groups: list
    confidence: float
    nominal: Design = None
    notes: list[str] = field(default_factory=list)
    single: Truncated | None = None      # one uncertain variable: its truncation

    def __post_init__(self) -> None:
        names = [n for g in self.groups for n in g.names]
        for n in names:
            variable(n)
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            where = '; '.join(g.source for g in self.groups if set(g.names) & set(twice))
            raise ParameterError(f'{", ".join(twice)} given uncertain more than once ({where}): '
                                 'give each variable one distribution')
        fixed = sorted(set(names) & set(self.design.given))
        if fixed:
            raise ParameterError(f'{", ".join(fixed)} is both set (--set) and uncertain: '
                                 'give it one way')
        centers = {k: v for g in self.groups for k, v in g.center().items()}
        for g in self.groups:
            for n, c in g.center().items():
                try:
                    variable(n).check(c)
                except ParameterError as exc:
                    raise ParameterError(f'{g.source}: the centre of the distribution: {exc}') \
                        from None
        self.nominal = self.design.with_values(**centers)
        for g in self.groups:
            if isinstance(g, Uniform):
                for x in (g.lo, g.hi):     # both ends valid casters (nothing is cut)
                    try:
                        self.nominal.caster(**{g.name: x})
                    except ParameterError as exc:
                        raise ParameterError(f'{g.source}: {exc}') from None
        alpha = 1.0 - self.confidence
        if len(names) == 1:
            g = self.groups[0]
            if isinstance(g, Uniform):
                self.single = Truncated(g, g.lo, g.hi)
            else:
                a, b = valid_interval(self.design, g, centers[names[0]])
                self.single = Truncated(g, a, b)
                self._check_cut(self.single.cut, alpha, g)

    def _check_cut(self, cut: float, alpha: float, g, estimated: bool = False) -> None:
        if cut > alpha:
            how = 'an estimate from the first samples' if estimated else 'exactly'
            raise ParameterError(
                f'{g.source}: {100 * cut:.3g} % of the distribution lies outside the valid '
                f'designs ({how}; physical ranges: '
                + ', '.join(f'{n} {variable(n).spec.range_text()}' for n in g.names)
                + f'), more than 1 - confidence = {100 * alpha:.3g} % would be cut off: give '
                'a narrower distribution, a uniform range, or a lower --confidence')
        if cut > 1e-9:
            self.notes.append(f'{g.source}: {100 * cut:.3g} % of the distribution lies '
                              'outside the valid designs and is cut off (truncated)')

    @property
    def names(self) -> list[str]:
        """Every uncertain variable, in the order given."""
        return [n for g in self.groups for n in g.names]

    def sample(self, n: int, seed: int) -> Samples:
        """``n`` valid samples of the uncertain variables (rejection of invalid designs).

        Deterministic for a seed, and the first m of n samples are the samples of m: each
        group draws from its own stream (spawned from the seed), in draw order.
        """
        rngs = [np.random.default_rng(s)
                for s in np.random.SeedSequence(seed).spawn(len(self.groups))]
        kept: dict[str, list] = {k: [] for k in self.names}
        have, first_rejected = 0, None
        while have < n:
            batch = max(n - have, 64)
            cols = {}
            for g, rng in zip(self.groups, rngs):
                x = g.draw(rng, batch)
                cols.update({name: x[:, i] for i, name in enumerate(g.names)})
            ok = valid_designs(self.design, cols)
            if first_rejected is None:
                first_rejected = 1.0 - float(ok.mean())
                if self.single is None:
                    self._check_cut(first_rejected, 1.0 - self.confidence,
                                    _Joint(self.groups), estimated=True)
            for k in kept:
                kept[k].append(cols[k][ok])
            have += int(ok.sum())
        values = {k: np.concatenate(v)[:n] for k, v in kept.items()}
        return Samples(values, seed, first_rejected)

    def as_json(self) -> list[dict]:
        """Every distribution as JSON, with the mass cut off where it is known exactly."""
        out = [g.as_json() for g in self.groups]
        if self.single is not None:
            out[0]['valid_interval'] = [self.single.a, self.single.b]
            out[0]['truncated_mass'] = self.single.cut
        return out

    def text(self) -> str:
        """All distributions in words."""
        return '; '.join(g.text() for g in self.groups)


@dataclass(frozen=True)
class _Joint:
    """Every group at once, for the message of a joint truncation."""

    groups: list

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for g in self.groups for n in g.names)

    @property
    def source(self) -> str:
        return 'the uncertain variables together'
