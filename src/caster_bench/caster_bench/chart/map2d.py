"""Two-parameter map (``chart --x NAME=LO:HI --y NAME=LO:HI``).

Critical speed and shimmy boundaries over any two design variables, the speed among them
or not.

- Two design variables: the linear critical speed on an n x n grid by continuation of the
  Hopf crossing over both parameters (:func:`caster_sim.physics.hopf.critical_speed_map`),
  drawn as contours. With ``speed`` V given, the linear boundary is the contour v_crit = V
  and the nonlinear boundaries at V are found by bisection along y at sample columns x
  (:func:`caster_bench.chart.inverse.find_intervals`): the paper's criterion (20 N hit, ten
  seconds) and persistence (no stable limit cycle).
- One variable and ``speed``: the linear boundary is the Hopf curve v_crit(x) (the crossing
  solved at every x); along it, at sample values of x, the occurrence speed by the chart's
  bisection (paper's criterion) and the lowest speed of a stable limit cycle. Between that
  speed and the critical speed straight running is stable but a shimmy once started goes on:
  the bistable band.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from caster_sim.physics import hopf
from caster_sim.physics.design import SPEED, Design

from ..outputs import OutputFolder
from . import inverse


@dataclass
class Axis:
    """One axis of the map: a variable (or the speed) from lo to hi [unit] in n steps."""

    name: str
    unit: str
    lo: float
    hi: float
    n: int

    @property
    def values(self) -> np.ndarray:
        """The n values of the axis, evenly spaced from lo to hi."""
        return np.linspace(self.lo, self.hi, self.n)

    def as_json(self) -> dict:
        """Return the axis as a JSON-ready dict."""
        return {'name': self.name, 'unit': self.unit, 'lo': self.lo, 'hi': self.hi,
                'n': self.n}


@dataclass
class MapResult:
    """The map: critical speeds on the grid and the nonlinear boundaries found."""

    x: Axis
    y: Axis
    speed_axis: bool
    critical_speed: np.ndarray            # (n_x, n_y) or (n_x,) with the speed axis
    level: float | None = None            # the speed V of the boundaries (no speed axis)
    hit: list = field(default_factory=list)          # boundary points (x, y) or (x, v_occ)
    persistent: list | None = None
    bistable: list | None = None                     # (x, v_lo, v_hi) bands
    notes: list = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    # the speed axis's sample columns: x, critical, occurrence, persistence speed [m/s]
    columns: list | None = None

    def as_json(self) -> dict:
        """Return the map as a JSON-ready dict (nan critical speeds as null)."""
        vc = np.where(np.isnan(self.critical_speed), None, self.critical_speed).tolist()
        return {'x': self.x.as_json(), 'y': self.y.as_json(), 'speed_axis': self.speed_axis,
                'speed_mps': self.level, 'critical_speed_mps': vc,
                'hit_boundary': self.hit, 'persistence_boundary': self.persistent,
                'bistable': self.bistable, 'notes': self.notes, 'stats': self.stats,
                'summary': self.summary()}

    def _design(self, flat_index: int) -> dict:
        """Return the variables' values of the design at ``flat_index`` of the map."""
        if self.speed_axis:
            return {self.x.name: float(self.x.values[flat_index])}
        i, j = np.unravel_index(flat_index, self.critical_speed.shape)
        return {self.x.name: float(self.x.values[i]), self.y.name: float(self.y.values[j])}

    def summary(self) -> dict:
        """Return the map's answer: the range of the critical speed and where it lies.

        ``designs``; ``no_critical_speed`` (designs stable up to 15 m/s); the lowest and
        highest critical speed [m/s] and their designs; with a speed V (no speed axis) the
        designs that run straight stably at V (critical speed above V or none); with the
        speed axis the sample columns: critical, occurrence and persistence speed [m/s].
        """
        vc = self.critical_speed
        finite = np.isfinite(vc)
        out: dict = {'designs': int(vc.size), 'no_critical_speed': int(np.sum(~finite))}
        if finite.any():
            lo, hi = int(np.nanargmin(vc)), int(np.nanargmax(vc))
            out.update(critical_speed_min_mps=float(vc.flat[lo]), at_min=self._design(lo),
                       critical_speed_max_mps=float(vc.flat[hi]), at_max=self._design(hi))
        if self.level is not None:
            out['stable_at_speed'] = int(np.sum(~finite | (vc > self.level)))
        if self.columns is not None:
            out['columns'] = self.columns
        return out


def _finite_or_none(v):
    return None if v is None or not math.isfinite(v) else float(v)


def linear_map(design: Design, x: Axis, y: Axis) -> tuple[np.ndarray, dict]:
    """Critical speed [m/s] of every (x, y) design, by continuation (nan: none to 15 m/s)."""
    p = design.arrays(**{x.name: x.values[:, None], y.name: y.values[None, :]})
    return hopf.critical_speed_map(p)


def compute_map(design: Design, x: Axis, y: Axis, engine=None, speed: float | None = None,
                samples: int = 7, resolution: float = 0.01) -> MapResult:
    """Compute the map; the nonlinear boundaries (``samples`` columns) need an engine."""
    if x.name == SPEED:
        raise ValueError('the speed goes on the y axis')
    speed_axis = y.name == SPEED
    if speed_axis:
        vc = hopf.critical_speeds(design.arrays(**{x.name: x.values}))
        res = MapResult(x, y, True, vc, stats={'linear_points': x.n})
    else:
        vc, stats = linear_map(design, x, y)
        res = MapResult(x, y, False, vc, level=speed, stats=stats)
    if not speed_axis and speed is None and samples > 0:
        res.notes.append('the nonlinear boundaries of a map without a speed axis need --speed')
    if engine is None or samples <= 0 or (not speed_axis and speed is None):
        return res
    xs = np.linspace(x.lo, x.hi, samples)
    if speed_axis:
        designs = [design.caster(**{x.name: float(v)}) for v in xs]
        occ, pers = inverse.speed_limits(designs, engine)
        res.hit = [[float(a), o.speed] for a, o in zip(xs, occ)]
        per = [inverse.persistence_limits(p)[0] for p in pers]
        res.persistent = [[float(a), s] for a, s in zip(xs, per)]
        crit = hopf.critical_speeds(design.arrays(**{x.name: xs}))
        res.bistable = [[float(a), s, None if math.isnan(c) else float(c)]
                        for a, s, c in zip(xs, per, crit)
                        if s is not None and (math.isnan(c) or s < c)]
        res.columns = [{x.name: float(a), 'critical_speed_mps': _finite_or_none(c),
                        'occurrence_speed_mps': o.speed, 'persistence_speed_mps': s}
                       for a, c, o, s in zip(xs, crit, occ, per)]
        return res
    for a in xs:
        col = design.with_values(**{x.name: float(a)})
        iv = inverse.safe_hit(col, y.name, y.lo, y.hi, speed, engine, resolution)
        res.hit += [[float(a), e] for e in _edges(iv.safe, y)]
        pv = inverse.safe_persistent(col, y.name, y.lo, y.hi, speed, resolution, engine)
        res.persistent = (res.persistent or []) + [[float(a), e]
                                                   for e in _edges(pv.safe, y)]
        lin = inverse.safe_linear(col, y.name, y.lo, y.hi, speed)
        res.bistable = (res.bistable or []) + [
            [float(a), lo, hi] for lo, hi in _minus(lin.safe, pv.safe)]
    return res


def _minus(a: list, b: list) -> list:
    """Return the parts of the intervals ``a`` outside every interval of ``b``."""
    out = []
    for lo, hi in a:
        cuts = [(max(lo, c), min(hi, d)) for c, d in b if c < hi and d > lo]
        start = lo
        for c, d in sorted(cuts):
            if c > start:
                out.append([start, c])
            start = max(start, d)
        if start < hi:
            out.append([start, hi])
    return out


def _edges(intervals, y: Axis) -> list[float]:
    """Return the inner ends of safe intervals: where the verdict changes inside the range."""
    out = []
    for a, b in intervals:
        out += [v for v in (a, b) if y.lo < v < y.hi]
    return out


#: The files of a map in its --out folder.
MAP_FILES = ('map.json', 'map.png')


def write_map(res: MapResult, out_dir, plot: bool = True) -> dict[str, str]:
    """Write map.json (and map.png) into ``out_dir``, each whole (caster_bench.outputs).

    A file of the same name that is not an earlier map's is refused before any is written.
    Return the paths by kind.
    """
    folder = OutputFolder(out_dir, '--out', 'chart')
    folder.check(MAP_FILES if plot else MAP_FILES[:1])
    files = {'json': folder.write_text('map.json',
                                       json.dumps(res.as_json(), allow_nan=False) + '\n')}
    if plot:
        files['plot'] = plot_map(res, folder.path / 'map.png', folder)
    return {k: str(v) for k, v in files.items()}


def plot_map(res: MapResult, path, folder: OutputFolder | None = None) -> Path:
    """Contours of the critical speed (two variables) or the Hopf curve (with speed)."""
    from matplotlib.colors import LogNorm
    from matplotlib.patches import Patch

    from ..figures import plt, save_figure
    fig, ax = plt.subplots(figsize=(6.6, 5.6), dpi=110)
    xs = res.x.values
    extra = []                  # legend entries of the filled areas
    if res.speed_axis:
        vc = res.critical_speed
        ax.fill_between(xs, np.where(np.isnan(vc), res.y.hi, vc), res.y.hi,
                        color='#f4a582', alpha=0.6, label='linearly unstable')
        ax.plot(xs, vc, color='tab:blue', lw=1.5, label='linear critical speed (Hopf)')
        if res.hit:
            pts = [(a, v) for a, v in res.hit if v is not None]
            if pts:
                ax.plot(*zip(*pts), 'o-', color='tab:red', ms=4, lw=1,
                        label='occurrence speed (20 N hit, 10 s)')
        pts = [(a, v) for a, v in res.persistent or [] if v is not None]
        if pts:
            ax.plot(*zip(*pts), 's--', color='tab:purple', ms=3, lw=1,
                    label='lowest speed of a stable limit cycle')
        for a, lo, hi in res.bistable or []:
            ax.plot([a, a], [lo, hi if hi is not None else res.y.hi], color='tab:purple',
                    lw=5, alpha=0.7)
        ax.set_ylim(res.y.lo, res.y.hi)
        ax.set_ylabel('roller speed [m/s]')
    else:
        ys = res.y.values
        vc = np.ma.masked_invalid(res.critical_speed.T)
        lo, hi = max(np.nanmin(res.critical_speed), 0.05), np.nanmax(res.critical_speed)
        if not np.isfinite(lo) or not hi > lo:
            lo, hi = 0.05, 15.0
        levels = np.geomspace(lo, hi, 14)
        cf = ax.contourf(xs, ys, vc, levels=levels, norm=LogNorm(lo, hi), cmap='viridis')
        fig.colorbar(cf, ax=ax, label='linear critical speed [m/s]', format='%.3g')
        cs = ax.contour(xs, ys, vc, levels=levels[1:-1:2], colors='w', linewidths=0.6)
        ax.clabel(cs, fmt='%.2g', fontsize=6)
        if np.isnan(res.critical_speed).any():
            ax.contourf(xs, ys, np.isnan(res.critical_speed.T).astype(float), levels=[0.5, 2],
                        colors=['#dddddd'])
            extra.append(Patch(color='#dddddd', label='no critical speed up to 15 m/s '
                               '(stable at every speed)'))
        if res.level is not None:
            ax.contour(xs, ys, vc, levels=[res.level], colors='tab:red', linewidths=1.8)
            # the side that shimmies at that speed: critical speed below it
            ax.contourf(xs, ys, vc.filled(np.inf), levels=[0.0, res.level], colors='none',
                        hatches=['///'])
            extra.append(Patch(facecolor='none', edgecolor='k', hatch='///',
                               label=f'linearly unstable at {res.level:g} m/s: shimmy'))
            ax.plot([], [], color='tab:red', label=f'linear boundary at {res.level:g} m/s')
            if res.hit:
                ax.plot(*zip(*res.hit), 'o', color='tab:orange', ms=7, mfc='none', mew=1.5,
                        label=f"paper's criterion boundary at {res.level:g} m/s")
            if res.persistent:
                ax.plot(*zip(*res.persistent), 's', color='tab:purple', ms=3,
                        label=f'persistence boundary at {res.level:g} m/s')
            for a, lo, hi in res.bistable or []:
                ax.plot([a, a], [lo, hi], color='tab:purple', lw=4, alpha=0.6)
        ax.set_ylabel(f'{res.y.name} [{res.y.unit}]')
    ax.set_xlabel(f'{res.x.name} [{res.x.unit}]')
    handles = ax.get_legend_handles_labels()[0] + extra
    if handles:     # below the axes, never on the data
        ax.legend(handles=handles, fontsize=7, loc='upper center',
                  bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    ax.set_title('shimmy boundaries over the design and the speed' if res.speed_axis else
                 'critical speed map (linear: Hopf continuation)', fontsize=9)
    return save_figure(fig, path, folder=folder)
