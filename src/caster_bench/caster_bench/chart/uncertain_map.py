"""The probability of shimmy over a map (``chart --x ... --y ... --uncertain ...``).

Over two design variables at a speed V, or over one design variable and the speed: at
every point of the grid, the probability that the design with the uncertain variables is
not linearly stable up to that speed (its Hopf speed is at most the speed). The contour
at 1 - P bounds the designs (or the speeds) safe with probability at least P.

- **The samples.** One uncertain variable: the N quantiles (j + 1/2)/N of its truncated
  distribution (stratified: deterministic, each change of the verdict along it within 1/N
  of its probability); several: N Monte Carlo samples (seeded; the standard error of a
  probability p is sqrt(p (1 - p) / N), at most 0.5/sqrt(N)). The Hopf speed of every
  sample at every grid value by continuation along x (:func:`caster_bench.chart.
  uncertain_linear.speeds_along`).
- **With the speed axis** the safe speed at confidence P of every x is the order statistic
  of its Hopf speeds (:mod:`caster_bench.chart.order_stats`), the 1 - P contour.
- **The simulated criteria** at ``columns`` values of x evenly inside its range: with
  the speed axis the safe speed at P of the paper's criterion (and persistence), as
  ``design --safe-speed`` finds it (:mod:`caster_bench.chart.uncertain_design`); over two
  variables at V the edges along y of the values safe at V with probability P, as
  ``design --vary`` finds them (:mod:`caster_bench.chart.uncertain_vary`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from caster_sim.physics import hopf
from caster_sim.physics.params import ParameterError

from ..outputs import OutputFolder
from .map2d import Axis
from .order_stats import order_statistics, ranks
from .uncertain_linear import speeds_along
from .uncertainty import Uncertainty, valid_designs

FILES = ('probability_map.json', 'probability_map.png')


@dataclass
class ProbabilityMap:
    """The map of the probability of shimmy and the safe boundaries at confidence P."""

    x: Axis
    y: Axis
    speed_axis: bool
    probability: np.ndarray           # (n_x, n_y): P(Hopf speed <= speed)
    confidence: float
    samples: int
    method: str
    seed: int | None
    level: float | None = None        # the speed V of a map over two variables
    nominal_critical_speed: np.ndarray | None = None    # speed axis: (n_x,)
    safe_speed: list | None = None     # speed axis: per x [x, safe, lo, hi]
    hit: list = field(default_factory=list)
    persistent: list | None = None
    sim_samples: int | None = None     # of the simulated columns
    uncertain: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    def as_json(self) -> dict:
        """Return the map as JSON (probabilities row by row of x)."""
        return {'x': self.x.as_json(), 'y': self.y.as_json(), 'speed_axis': self.speed_axis,
                'speed_mps': self.level, 'confidence': self.confidence,
                'contour_probability_of_shimmy': 1.0 - self.confidence,
                'probability_of_shimmy': [[float(p) for p in row] for row in self.probability],
                'samples': self.samples, 'method': self.method, 'seed': self.seed,
                'linear_safe_speed_mps': self.safe_speed,
                'nominal_critical_speed_mps': None if self.nominal_critical_speed is None
                else [None if math.isnan(v) else float(v) for v in self.nominal_critical_speed],
                'hit': self.hit, 'persistent': self.persistent,
                'sim_samples': self.sim_samples, 'uncertain': self.uncertain,
                'notes': self.notes}


def map_samples(unc: Uncertainty, n: int, seed: int) -> tuple[dict, str, int | None]:
    """Return the samples of the map (module doc), how they were taken, the seed (or None)."""
    if unc.single is not None:
        u = (np.arange(n) + 0.5) / n
        return ({unc.single.name: unc.single.ppf(u)},
                f'the {n} quantiles (j + 1/2)/{n} of {unc.single.name} (stratified)', None)
    s = unc.sample(n, seed)
    return s.values, f'Monte Carlo: {n} samples (seed {seed})', seed


def _check_valid(unc: Uncertainty, x: Axis, y: Axis, values: dict) -> None:
    xs = np.linspace(x.lo, x.hi, 11)
    extra = {} if y.name == 'speed' else {y.name: np.linspace(y.lo, y.hi, 11)[None, :, None]}
    vals = {k: np.asarray(v)[None, None, :] for k, v in values.items()}
    ok = valid_designs(unc.design, {x.name: xs[:, None, None], **extra, **vals})
    if not ok.all():
        raise ParameterError(f'the map {x.name} x {y.name} reaches designs that are no valid '
                             f'casters for some of the sampled {", ".join(unc.names)}: narrow '
                             'the axes or the distributions')


def probability_map(unc: Uncertainty, x: Axis, y: Axis, budget, engine=None,
                    speed: float | None = None, columns: int = 0, resolution: float = 0.01,
                    persistence: bool = True) -> ProbabilityMap:
    """Compute the map (module doc); the simulated columns need an engine."""
    for a in (x, y):
        if a.name in unc.names:
            raise ParameterError(f'{a.name} is both an axis of the map and uncertain: give '
                                 'it one way')
    speed_axis = y.name == 'speed'
    if not speed_axis and speed is None:
        raise ParameterError('a probability map over two design variables is at a speed: '
                             'give --speed V [m/s] (or put speed on the y axis)')
    values, method, seed = map_samples(unc, budget.n_linear, budget.seed)
    _check_valid(unc, x, y, values)
    xs, ys = x.values, y.values
    if speed_axis:
        vc = speeds_along(unc, x.name, xs, values)            # (n_x, N)
        s = np.where(np.isnan(vc), np.inf, vc)
        prob = (s[:, :, None] <= ys[None, None, :]).mean(axis=1)
        res = ProbabilityMap(x, y, True, prob, unc.confidence, budget.n_linear, method, seed,
                             uncertain=unc.as_json(), notes=list(unc.notes))
        res.nominal_critical_speed = hopf.critical_speeds(unc.nominal.arrays(**{x.name: xs}))
        r = ranks(budget.n_linear, unc.confidence)
        res.safe_speed = []
        for xv, row in zip(xs, s):
            lo, est, hi = order_statistics(row, r)
            res.safe_speed.append([float(xv)] + [None if not math.isfinite(v) else v
                                                 for v in (est, lo, hi)])
    else:
        prob = np.stack([(lambda v: (~np.isnan(v) & (v <= speed)).mean(axis=1))(
            speeds_along(unc, x.name, xs, {**values, y.name: float(yv)})) for yv in ys],
            axis=1)
        res = ProbabilityMap(x, y, False, prob, unc.confidence, budget.n_linear, method, seed,
                             level=speed, uncertain=unc.as_json(), notes=list(unc.notes))
    if engine is not None and columns > 0:
        _columns(res, unc, budget, engine, columns, resolution, persistence)
    return res


def _columns(res: ProbabilityMap, unc: Uncertainty, budget, engine, columns: int,
             resolution: float, persistence: bool) -> None:
    """Add the simulated criteria at ``columns`` values of x (module doc)."""
    from .uncertain_design import simulated_safe_speeds
    from .uncertain_linear import sample_critical_speeds
    from .uncertain_vary import SimulatedSafety, ranges
    from .uncertainty import Uncertainty as U
    xs = np.linspace(res.x.lo, res.x.hi, columns + 2)[1:-1]     # inside the map
    res.persistent = [] if persistence else None
    res.sim_samples = budget.n_sim
    for xv in xs:
        col = U(unc.design.with_values(**{res.x.name: float(xv)}), unc.groups, unc.confidence)
        sims = col.sample(budget.n_sim, budget.seed)
        if res.speed_axis:
            crit = sample_critical_speeds(col, sims)
            out = simulated_safe_speeds(col, sims, crit, engine, resolution, persistence)
            res.hit.append([float(xv), out['hit'].speed, *out['hit'].interval])
            if persistence:
                p = out['persistent']
                res.persistent.append([float(xv), p.speed, *p.interval])
            continue
        from .inverse import _coarse
        for crit, store in (('hit', res.hit), ('persistent', res.persistent)):
            if store is None:
                continue
            s = SimulatedSafety(col, res.y.name, res.level, sims, engine, crit)
            iv = ranges(s, res.y.lo, res.y.hi, _coarse(resolution),
                        resolution * (res.y.hi - res.y.lo), unc.confidence, 'simulated')
            store += [[float(xv), e] for a, b in iv.safe for e in (a, b)
                      if res.y.lo < e < res.y.hi]


def write_probability_map(res: ProbabilityMap, out_dir, plot: bool = True) -> dict[str, str]:
    """Write probability_map.json (and .png) into ``out_dir``, each whole (caster_bench.outputs).

    A file of the same name that is not an earlier map's is refused before any is written.
    """
    folder = OutputFolder(out_dir, '--out', 'chart')
    folder.check(FILES if plot else FILES[:1])
    files = {'json': folder.write_text(FILES[0], json.dumps(res.as_json(), allow_nan=False)
                                       + '\n')}
    if plot:
        files['plot'] = plot_probability_map(res, folder.path / FILES[1], folder)
    return {k: str(v) for k, v in files.items()}


def plot_probability_map(res: ProbabilityMap, path,
                         folder: OutputFolder | None = None) -> Path:
    """Draw the probability of shimmy with its contour at 1 - P; return the path."""
    from ..figures import plt, save_figure
    fig, ax = plt.subplots(figsize=(6.8, 4.9), dpi=110)
    xs, ys = res.x.values, res.y.values
    alpha = 1.0 - res.confidence
    levels = np.linspace(0.0, 1.0, 11)
    cf = ax.contourf(xs, ys, res.probability.T, levels=levels, cmap='RdYlGn_r', vmin=0,
                     vmax=1)
    what = ('Hopf speed <= roller speed' if res.speed_axis else
            f'Hopf speed <= {res.level:g} m/s')
    fig.colorbar(cf, ax=ax, label=f'probability of shimmy (linear: {what})')
    ax.contour(xs, ys, res.probability.T, levels=[alpha], colors='k', linewidths=1.8)
    ax.plot([], [], color='k', lw=1.8,
            label=f'probability {alpha:g}: safe with >= {100 * res.confidence:g} % below it'
            if res.speed_axis else
            f'probability {alpha:g}: the edge of the designs safe with >= '
            f'{100 * res.confidence:g} %')
    if res.speed_axis:
        ax.plot(xs, res.nominal_critical_speed, color='w', lw=1.2, ls='--',
                label='nominal critical speed (central values)')
        shift = 0.006 * (res.x.hi - res.x.lo)     # the two criteria side by side
        for rows, mark, color, label, dx in (
                (res.hit, 'o', 'tab:blue', "paper's criterion", -shift),
                (res.persistent or [], 's', 'tab:purple', 'persistence', shift)):
            pts = [r for r in rows if r[1] is not None and r[1] <= res.y.hi]
            above = [r[0] + dx for r in rows if r[1] is None or r[1] > res.y.hi]
            if above:      # safe beyond the top of the map: a mark on its edge
                ax.plot(above, [res.y.hi] * len(above), '^', color=color, ms=6, clip_on=False,
                        label=f'{label}: safe speed at {100 * res.confidence:g} % above the map')
            if pts:
                a = np.array([[r[0] + dx, r[1], r[1] - (r[2] or r[1]), (r[3] or r[1]) - r[1]]
                              for r in pts], dtype=float)
                ax.errorbar(a[:, 0], a[:, 1], yerr=a[:, 2:].T, fmt=mark, color=color, ms=4,
                            capsize=2, label=f'{label}: safe speed at {100 * res.confidence:g}'
                            f' % ({res.sim_samples} samples, 95 % sampling interval)')
        ax.set_ylabel('roller speed [m/s]')
    else:
        for rows, mark, color, label in ((res.hit, 'o', 'tab:blue', "paper's criterion"),
                                         (res.persistent or [], 's', 'tab:purple',
                                          'persistence')):
            if rows:
                ax.plot(*zip(*rows), mark, color=color, ms=4,
                        label=f'{label}: edge at {100 * res.confidence:g} % '
                              f'({res.sim_samples} samples)')
        ax.set_ylabel(f'{res.y.name} [{res.y.unit}]')
    ax.set_xlabel(f'{res.x.name} [{res.x.unit}]')
    ax.set_xlim(res.x.lo, res.x.hi)
    ax.set_ylim(res.y.lo, res.y.hi)
    ax.legend(fontsize=7, loc='upper left' if res.speed_axis else 'best', framealpha=0.9)
    names = ', '.join(n for g in res.uncertain for n in g['names'])
    ax.set_title(f'probability of shimmy, {names} uncertain (linear: {res.samples} samples)',
                 fontsize=9)
    return save_figure(fig, path, folder=folder)
