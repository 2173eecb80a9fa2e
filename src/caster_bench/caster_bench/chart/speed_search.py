"""Occurrence speed, persistence speed, the hit's persistence and bistable band per design.

Occurrence speed (the paper's Sec. IV-B): the lowest roller speed at which the vibration
after the pendulum's hit continues for more than ten seconds. On the chart's speed grid
the first speed with shimmy brackets it with the speed before (no shimmy); the bracket is
then narrowed by bisection to the stated resolution, keeping each time the half that still
shimmies at its top. The reported occurrence speed is the lowest speed found to shimmy; the
speed below it (within the resolution) did not.

Persistence, decided by the cycle itself (:func:`caster_sim.physics.cycle.find_cycle`):
at a speed a shimmy persists when the model has a stable limit cycle there, found by
shooting from a developed shimmy (or a bounded oscillation that after five minutes has
neither decayed nor settled: 'irregular'); otherwise the shimmy decays to straight running.
The persistence speed is the lowest speed with a stable cycle: from the first grid speed with
shimmy after the hit, the search walks the grid down while there is a cycle (or up while
there is none), then bisects between the last speed without a cycle and the first with one.
It assumes the speeds with a cycle form one interval upwards, as they do along every path
walked (kept in ``Persistence.path``).

The hit's persistence, decided by the cycle too: the same search started from the state
right after the standard hit (:func:`caster_sim.physics.cycle.after_hit`) says whether the
hit ends on a persistent shimmy or decays, however long either takes. The hit persistence
speed is the lowest speed where it persists: from the occurrence speed (below it the hit's
vibration is over within ten seconds, so it decays) up the grid while the hit decays, then
bisection. Where it lies above the occurrence speed, the ten-second criterion counted slow
decays of the hit as shimmy.

The bistable band is where a stable cycle coexists with straight running that survives
the standard hit: from the persistence speed up to the hit persistence speed. Straight
running itself stays stable to small hits far above both (the swivel's Coulomb friction
holds it), so the band depends on the hit; it is empty where the hit persists from the
first stable cycle on. When the pendulum's peak force is one of the chart's axes, the
speeds where a smaller hit decays but a larger one shimmies are reported too
(:func:`hit_size_bands`).

All searches go in rounds: every round evaluates the next point of every open search of
every design at once, spread over the workers (:func:`run_searches`). The points tried
depend on the verdicts only, never on the number of workers or the executor, so every
executor gives the same answer.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from caster_sim.physics.cycle import PERSISTENT

from .sweep import SweepEngine


@dataclass
class Occurrence:
    """Occurrence speed of one design (None: no shimmy up to the highest speed tried)."""

    speed: float | None = None
    below: float | None = None      # highest speed known not to shimmy below it
    below_grid: bool = False        # the lowest grid speed already shimmies
    result: dict | None = None      # the point at `speed`
    points: int = 0                 # refinement points evaluated


@dataclass
class Persistence:
    """Lowest speed with a stable limit cycle (shimmy persists), from the cycle."""

    speed: float | None = None      # lowest speed found with a stable cycle
    none_below: float | None = None     # highest speed tried below it without one
    at_grid_bottom: bool = False    # a stable cycle already at the lowest grid speed
    none_in_grid: bool = False      # no stable cycle up to the highest grid speed
    result: dict | None = None      # the cycle point at `speed`
    path: list = field(default_factory=list)   # (speed, cycle kind) in the order run


def first_shimmy(results: list[dict]) -> int | None:
    """Return the index of the first result with shimmy, or None if none has."""
    for i, r in enumerate(results):
        if r.get('shimmy') is True:
            return i
    return None


class OccurrenceSearch:
    """Bisection of every design's bracket [last speed without, first with shimmy]."""

    phase = 'refine'

    def __init__(self, speeds, grid_results, make_task, resolution):
        self.make_task, self.resolution = make_task, resolution
        self.out: list[Occurrence] = []
        for res in grid_results:
            i = first_shimmy(res)
            if i is None:
                self.out.append(Occurrence())
            elif i == 0:
                self.out.append(Occurrence(speed=speeds[0], below_grid=True, result=res[0]))
            else:
                self.out.append(Occurrence(speed=speeds[i], below=speeds[i - 1], result=res[i]))

    def done(self, d: int) -> bool:
        """Design ``d``'s occurrence speed is known to the resolution (or not in the grid)."""
        o = self.out[d]
        return o.below is None or o.speed - o.below <= self.resolution * (1 + 1e-9)

    def next_points(self) -> list[tuple[int, float, object]]:
        """Return the next point (design, speed [m/s], task) of every unfinished bisection."""
        pts = []
        for d, o in enumerate(self.out):
            if not self.done(d):
                v = 0.5 * (o.below + o.speed)
                pts.append((d, v, self.make_task(d, v)))
        return pts

    def feed(self, d: int, v: float, r: dict) -> None:
        """Take the result ``r`` of design ``d`` at speed ``v`` [m/s]: the bracket narrows."""
        o = self.out[d]
        o.points += 1
        if r.get('shimmy') is True:
            o.speed, o.result = v, r
        else:
            o.below = v


class PersistenceSearch:
    """Every design's persistence speed: grid walk, then bisection (module doc)."""

    phase = 'persistence'

    def __init__(self, speeds, grid_results, make_task, resolution):
        self.speeds, self.make_task, self.resolution = list(speeds), make_task, resolution
        self.out = [Persistence() for _ in grid_results]
        self.state: dict[int, dict] = {}
        for d, res in enumerate(grid_results):
            i = first_shimmy(res)
            # a: highest speed without a cycle, b: lowest with one, step: walk direction.
            self.state[d] = {'j': len(self.speeds) - 1 if i is None else i, 'step': None,
                             'a': None, 'b': None}

    def next_points(self):
        """Return the next point (design, speed [m/s], task) of every unfinished search."""
        pts = []
        for d, s in self.state.items():
            v = self.speeds[s['j']] if s['j'] is not None else 0.5 * (s['a'] + s['b'])
            pts.append((d, v, self.make_task(d, v)))
        return pts

    def feed(self, d: int, v: float, r: dict) -> None:
        """Take the cycle result ``r`` of design ``d`` at ``v`` [m/s]: walk the grid, or bisect."""
        s, p = self.state[d], self.out[d]
        stable = r.get('cycle') in PERSISTENT
        p.path.append((v, r.get('cycle')))
        if stable:
            s['b'], p.speed, p.result = v, v, r
        else:
            s['a'], p.none_below = v, v
        if s['j'] is not None:   # walking the grid
            if s['step'] is None:
                s['step'] = -1 if stable else 1
            if stable == (s['step'] < 0):
                s['j'] += s['step']
                if 0 <= s['j'] < len(self.speeds):
                    return
                p.at_grid_bottom, p.none_in_grid = s['j'] < 0, s['j'] >= len(self.speeds)
                del self.state[d]
                return
            s['j'] = None
        if s['b'] - s['a'] <= self.resolution * (1 + 1e-9):
            p.none_below = s['a']
            del self.state[d]


@dataclass
class HitPersistence:
    """Lowest speed at which the standard hit ends on a persistent shimmy.

    The hit's fate comes from the cycle search; None: it decays at every speed tried.
    """

    speed: float | None = None
    decays_below: float | None = None   # highest speed below it where the hit decays
    result: dict | None = None          # the cycle point at `speed`
    decay_at_occurrence_s: float | None = None   # the hit's decay time there, if it decays
    path: list = field(default_factory=list)   # (speed, cycle kind) in the order run


class HitPersistenceSearch:
    """Search every design's hit persistence speed, once its occurrence speed is known.

    Module doc: the occurrence speed, then up the grid while the hit decays, then bisection.
    """

    phase = 'hit fate'

    def __init__(self, speeds, occurrence: OccurrenceSearch, make_task, resolution):
        self.speeds, self.occurrence = list(speeds), occurrence
        self.make_task, self.resolution = make_task, resolution
        self.out = [HitPersistence() for _ in occurrence.out]
        self.waiting = set(range(len(occurrence.out)))
        # a: highest speed where the hit decays, b: lowest where it persists, v: next
        # speed to try (None: bisect between a and b).
        self.state: dict[int, dict] = {}

    def _start(self, d: int) -> None:
        o = self.occurrence.out[d]
        if o.speed is not None:   # no ten-second shimmy up to the top: it never persists
            self.state[d] = {'a': o.below, 'b': None, 'v': o.speed}
            self.out[d].decays_below = o.below

    def next_points(self):
        """Return the next point (design, speed [m/s], task) of every search under way.

        Searches start for the designs whose occurrence search has ended.
        """
        for d in sorted(self.waiting):
            if self.occurrence.done(d):
                self.waiting.discard(d)
                self._start(d)
        pts = []
        for d, s in self.state.items():
            v = s['v'] if s['v'] is not None else 0.5 * (s['a'] + s['b'])
            pts.append((d, v, self.make_task(d, v)))
        return pts

    def feed(self, d: int, v: float, r: dict) -> None:
        """Take the hit's fate ``r`` for design ``d`` at ``v`` [m/s]: walk up, bisect, or end."""
        s, h = self.state[d], self.out[d]
        h.path.append((v, r.get('cycle')))
        if len(h.path) == 1 and r.get('cycle') not in PERSISTENT:   # at the occurrence speed
            h.decay_at_occurrence_s = r.get('decay_time_s')
        if r.get('cycle') in PERSISTENT:
            s['b'], h.speed, h.result = v, v, r
        else:
            s['a'], h.decays_below = v, v
        if s['b'] is None:        # walking up the grid while the hit decays
            above = [u for u in self.speeds if u > v * (1 + 1e-12)]
            if above:
                s['v'] = above[0]
                return
        elif s['a'] is not None and s['b'] - s['a'] > self.resolution * (1 + 1e-9):
            s['v'] = None
            return
        del self.state[d]


def run_searches(engine: SweepEngine, searches: list) -> None:
    """Round after round, the next points of every search in one batch, until all end."""
    while True:
        batch = [(s, d, v, task) for s in searches for d, v, task in s.next_points()]
        if not batch:
            return
        results = engine.run([b[3] for b in batch], phase=[b[0].phase for b in batch])
        for (s, d, v, _), r in zip(batch, results):
            s.feed(d, v, r)


def hit_size_bands(speeds: list[float], results_by_peak: dict[float, list[dict]],
                   occurrence_by_peak: dict[float, float | None]) -> dict:
    """Where a smaller hit decays but a larger one shimmies, for one design group.

    ``results_by_peak[peak][i]`` is the point at ``speeds[i]`` hit with that peak force,
    ``occurrence_by_peak[peak]`` the refined occurrence speed for that hit. Returns the
    band between the lowest occurrence speed (of the hit that starts shimmy soonest) and
    the occurrence speed of the smallest hit, and the grid speeds where the verdicts show
    it (a smaller hit decayed, a larger one shimmied).
    """
    peaks = sorted(results_by_peak, key=abs)
    grid_rows = []
    for i, v in enumerate(speeds):
        verdicts = [(p, results_by_peak[p][i].get('shimmy') is True) for p in peaks]
        shim = [p for p, s in verdicts if s]
        if not shim:
            continue
        small_decay = [p for p, s in verdicts if not s and abs(p) < abs(shim[0])]
        if small_decay:
            grid_rows.append({'speed_mps': v, 'decays_at_peak_n': small_decay[-1],
                              'shimmies_at_peak_n': shim[0]})
    occ = {p: occurrence_by_peak.get(p) for p in peaks}
    small = occ[peaks[0]]
    known = [(v, p) for p, v in occ.items() if v is not None]
    band = None
    if known:
        lo, p_lo = min(known)
        hi = small if small is not None else None
        if hi is None or lo < hi:
            band = {'from_mps': lo, 'to_mps': hi, 'large_peak_n': p_lo,
                    'small_peak_n': peaks[0]}
    return {'occurrence_by_peak': {str(p): v for p, v in occ.items()}, 'band': band,
            'grid_speeds': grid_rows}
