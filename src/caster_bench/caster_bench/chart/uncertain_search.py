"""The simulated criteria under uncertainty: the safe speed at confidence P from sampled designs.

Each sampled design's safe speed is the one ``design --safe-speed`` gives a single design:
the paper's criterion (:func:`caster_bench.chart.inverse.speed_limits`: the highest speed
below the occurrence speed where the 20 N hit decays) and persistence
(:func:`caster_bench.chart.inverse.persistence_limits`: the highest speed below every speed
not shown free of a stable limit cycle). The answer at confidence P is an order statistic
of them, with its sampling interval (:mod:`caster_bench.chart.order_stats`).

Only three order statistics are needed, so no design is searched further than they need
(:func:`select`). Each design's searches are the chart's own (:class:`~caster_bench.chart.
speed_search.OccurrenceSearch`, :class:`~caster_bench.chart.speed_search.PersistenceSearch`)
driven one point at a time: the speed grid is walked from its lowest speed up to the first
speed with shimmy (the searches use no grid point above it), then the searches go on. At
every moment each design's safe speed is known to lie in an interval [lo, hi]; the k-th
smallest safe speed lies between the k-th smallest lo and the k-th smallest hi, and only
the designs whose interval overlaps that bracket (and is not yet a point) take their next
point, all of them in one batch per round, until the brackets of the three ranks are
points. The result is exactly the order statistic of the complete searches (the points a
design takes are the same, only fewer), as the benchmark shows side by side.
"""

from __future__ import annotations

import math

import numpy as np

from .inverse import HIT_GRID_SPEEDS, hit_task, persistence_limits, persists
from .order_stats import Ranks
from .speed_search import OccurrenceSearch, PersistenceSearch
from .sweep import CycleTask, SweepEngine

HIT, PERSISTENT_C = 'hit', 'persistent'
INF = math.inf


def grid_speeds() -> list[float]:
    """Return the occurrence search's speed grid [m/s] (that of :func:`inverse.speed_limits`)."""
    from caster_sim.physics.params import SPEED_MAX_MPS, SPEED_MIN_MPS
    return [float(v) for v in np.geomspace(SPEED_MIN_MPS, SPEED_MAX_MPS, HIT_GRID_SPEEDS)]


class SampleSearch:
    """One sampled design's occurrence and persistence searches, a point at a time."""

    def __init__(self, params, crit: float | None, speeds: list[float], resolution: float):
        self.params, self.crit, self.speeds = params, crit, speeds
        self.resolution = resolution
        self.walk: list[dict] = []
        self.occ: OccurrenceSearch | None = None
        self.pers: PersistenceSearch | None = None

    @property
    def walking(self) -> bool:
        """Tell whether the grid walk to the first speed with shimmy is still going on."""
        return self.occ is None

    def walk_task(self):
        """Return the next grid point of the walk."""
        return hit_task(self.params, self.speeds[len(self.walk)], self.crit)

    def feed_walk(self, r: dict) -> None:
        """Take the walk's next result; at the first shimmy (or the grid's top) it ends."""
        self.walk.append(r)
        if r.get('shimmy') is True or len(self.walk) == len(self.speeds):
            self.occ = OccurrenceSearch(self.speeds, [self.walk], self._hit, self.resolution)
            self.pers = PersistenceSearch(self.speeds, [self.walk], self._cycle,
                                          self.resolution)

    def _hit(self, d: int, v: float):
        return hit_task(self.params, v, self.crit)

    def _cycle(self, d: int, v: float):
        return CycleTask.make(self.params, v)

    def next_point(self, criterion: str):
        """Return the next (speed, task) of the criterion's search, or None if it has ended."""
        s = self.occ if criterion == HIT else self.pers
        pts = s.next_points()
        return (pts[0][1], pts[0][2]) if pts else None

    def feed(self, criterion: str, v: float, r: dict) -> None:
        """Take the result ``r`` at speed ``v`` [m/s] of the criterion's search."""
        (self.occ if criterion == HIT else self.pers).feed(0, v, r)

    # ------------------------------------------------------------------ the safe speeds

    def hit_bounds(self) -> tuple[float, float]:
        """Where the safe speed by the paper's criterion lies, [lo, hi] [m/s].

        Its value is ``Occurrence.below`` (0 if the lowest grid speed shimmies, inf if no
        grid speed does).
        """
        if self.walking:
            return (self.speeds[len(self.walk) - 1] if self.walk else 0.0), INF
        o = self.occ.out[0]
        if o.speed is None:
            return INF, INF
        if o.below is None:
            return 0.0, 0.0
        if self.occ.done(0):
            return o.below, o.below
        return o.below, o.speed

    def persistence_bounds(self) -> tuple[float, float]:
        """Where the safe speed by persistence lies, [lo, hi] [m/s].

        Its value is ``below`` of :func:`persistence_limits` (0 where none): the search's
        later points can only add to its path, on the side its state says.
        """
        if self.walking:
            return 0.0, INF
        p = self.pers.out[0]
        below = persistence_limits(p)[1]
        below = 0.0 if below is None else below
        s = self.pers.state.get(0)
        if s is None:                              # ended
            return below, below
        if s['j'] is not None:                     # walking the grid
            if s['step'] is None:
                return 0.0, INF
            if s['step'] < 0:                      # down: every point so far persists
                return 0.0, min(v for v, _ in p.path)
            if any(persists(k) is None for _, k in p.path):   # up, past an undecided one
                return below, below
            return below, INF
        if below >= s['a']:                        # bisection inside (a, b)
            return s['a'], s['b']
        return below, below

    def bounds(self, criterion: str) -> tuple[float, float]:
        """Return the bounds of the criterion's safe speed."""
        return self.hit_bounds() if criterion == HIT else self.persistence_bounds()


def _active(lo: np.ndarray, hi: np.ndarray, r: Ranks) -> tuple[np.ndarray, bool]:
    """Return the designs to advance for the three ranks, and whether all three are known."""
    slo, shi = np.sort(lo), np.sort(hi)
    act = np.zeros(lo.size, dtype=bool)
    known = True
    for k in sorted({r.l, r.m, r.u}):
        a, b = slo[k - 1], shi[k - 1]
        if a != b:
            known = False
            act |= (lo <= b) & (hi >= a)
    return act & (lo < hi), known


def select(searches: list[SampleSearch], criteria: list[str], r: Ranks,
           engine: SweepEngine) -> dict[str, tuple[float, float, float]]:
    """Return the (l-th, m-th, u-th) smallest safe speed of each criterion (module doc)."""
    rounds = 0
    while True:
        batch, walk = [], set()
        for c in criteria:
            lo, hi = (np.array(x) for x in zip(*(s.bounds(c) for s in searches)))
            act, known = _active(lo, hi, r)
            for i in np.nonzero(act)[0]:
                s = searches[i]
                if s.walking:
                    walk.add(int(i))
                else:
                    nxt = s.next_point(c)
                    if nxt is not None:
                        batch.append((c, int(i), *nxt))
        batch += [('walk', i, None, searches[i].walk_task()) for i in sorted(walk)]
        if not batch:
            break
        rounds += 1
        phase = {'walk': 'occurrence grid', HIT: 'refine', PERSISTENT_C: 'persistence'}
        results = engine.run([b[3] for b in batch], phase=[phase[b[0]] for b in batch])
        for (c, i, v, _), res in zip(batch, results):
            if c == 'walk':
                searches[i].feed_walk(res)
            else:
                searches[i].feed(c, v, res)
    out = {}
    for c in criteria:
        lo = np.sort([s.bounds(c)[0] for s in searches])
        out[c] = tuple(float(lo[k - 1]) for k in (r.l, r.m, r.u))
    out['rounds'] = rounds
    return out


def undecided_count(searches: list[SampleSearch]) -> int:
    """How many designs met an undecided persistence verdict on their path."""
    return sum(1 for s in searches if s.pers is not None and any(
        persists(k) is None for _, k in s.pers.out[0].path))


def complete_safe_speeds(designs: list, engine: SweepEngine, resolution: float,
                         persistence: bool) -> dict[str, np.ndarray]:
    """Every design's safe speeds by the complete searches (the plain Monte Carlo loop).

    :func:`inverse.speed_limits` on all designs: what :func:`select` must reproduce.
    """
    from .inverse import speed_limits
    occ, pers = speed_limits(designs, engine, resolution, persistence)
    hit = np.array([INF if o.speed is None else 0.0 if o.below is None else o.below
                    for o in occ])
    out = {HIT: hit}
    if persistence:
        out[PERSISTENT_C] = np.array([0.0 if b is None else b for b in
                                      (persistence_limits(p)[1] for p in pers)])
    return out
