"""Inverse design questions, by three criteria side by side.

Which values of a variable are safe up to a speed, and up to which speed a design is safe.

- **linear**: straight running is linearly stable at every speed up to V (the Hopf speed
  of :mod:`caster_sim.physics.hopf` is above V, or there is none up to 15 m/s).
- **hit**: the paper's criterion: after the 20 N pendulum hit at V the lateral vibration
  does not go on for ten seconds (:func:`caster_sim.physics.shimmy.judge` on a
  :func:`caster_sim.physics.simulate.simulate` run, through the chart's sweep engine).
  As in the paper's experiment the speed limit is the occurrence speed (the chart's
  occurrence search); a variable's safe range is judged at V itself (a design whose
  occurrence speed is below V shimmies at V too, as every design of the chart does).
- **persistent**: no persistent shimmy at V (a stable limit cycle, or an irregular
  persistent shimmy, of :func:`caster_sim.physics.cycle.find_cycle`); 'none' and 'departed'
  are safe, 'undecided' is not. Its points are the chart's cycle points
  (:class:`~caster_bench.chart.sweep.CycleTask`), run and cached by the sweep engine; the
  speed limits come from the chart's own searches (:func:`speed_limits`: the occurrence
  search and the persistence search, in the same rounds).

Every criterion goes through :func:`find_intervals`: a grid of the variable (the simulated
ones COARSE_FRACTION of the range apart: a safe or unsafe stretch narrower than that can be
missed), then bisection of every bracket where the verdict changes. A reported interval
ends on a value judged safe; the value beyond it (within the tolerance) was judged unsafe.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from caster_sim.physics import shimmy
from caster_sim.physics import hopf
from caster_sim.physics.cycle import NOT_PERSISTENT, PERSISTENT
from caster_sim.physics.design import Design
from caster_sim.physics.params import SPEED_MAX_MPS, SPEED_MIN_MPS

from .chart import EXPECT_DECAY_BELOW
from .designs import Pulse
from .speed_search import OccurrenceSearch, Persistence, PersistenceSearch, run_searches
from .sweep import CycleTask, PointTask, SweepEngine

COARSE_FRACTION = 0.05  # grid spacing of the simulated criteria before the bisection
PEAK_N = 20.0
DURATION_S = 12.0
HIT_GRID_SPEEDS = 40    # geometric speed grid of the occurrence search, 0.05 to 15 m/s


def persists(kind: str | None) -> bool | None:
    """Read a cycle verdict as the persistence criterion does.

    Return True (a shimmy persists), False (none about straight running persists) or None
    (undecided).
    """
    return True if kind in PERSISTENT else False if kind in NOT_PERSISTENT else None


def persistence_verdicts(pairs: list, engine: SweepEngine) -> list:
    """Return the persistence criterion of every (params, speed): True, False or None (undecided).

    Cycle points run through the engine (its workers and its cache).
    """
    rs = engine.run([CycleTask.make(p, v) for p, v in pairs], phase='persistence')
    return [persists(r.get('cycle')) for r in rs]


@dataclass
class Intervals:
    """Safe intervals of one criterion and the work it took."""

    safe: list[list[float]]
    evaluations: int
    tolerance: float
    undecided: list = field(default_factory=list)   # values the criterion left open


def find_intervals(lo: float, hi: float, n: int, tol: float,
                   judge: Callable[[np.ndarray], np.ndarray],
                   judge_grid: Callable | None = None) -> Intervals:
    """Where ``judge`` (values -> safe booleans, in one batch) holds on [lo, hi].

    ``n`` grid values (judged by ``judge_grid`` if given: the same verdict, computed in a
    way that suits a grid), then every bracket whose verdict changes is halved, all brackets
    in one batch per round, until it is at most ``tol`` wide. Each interval is reported from
    a safe value to a safe value.
    """
    xs = np.linspace(lo, hi, n)
    safe = np.asarray((judge_grid or judge)(xs), dtype=bool)
    count = n
    # brackets (a, b): a and b the grid neighbours with different verdicts
    flips = np.nonzero(safe[:-1] != safe[1:])[0]
    a, b = xs[flips].copy(), xs[flips + 1].copy()
    sa = safe[flips].copy()
    while a.size and np.any(b - a > tol):
        mid = 0.5 * (a + b)
        s = np.asarray(judge(mid), dtype=bool)
        count += mid.size
        a, b = np.where(s == sa, mid, a), np.where(s == sa, b, mid)
    # safe-side value of every flip, in order along x
    edges = np.where(sa, a, b)
    out, start = [], (lo if safe[0] else None)
    for i, edge in zip(flips, edges):
        if safe[i]:
            out.append([float(start), float(edge)])
            start = None
        else:
            start = edge
    if start is not None:
        out.append([float(start), float(hi)])
    return Intervals(out, count, tol)


def hit_task(params, v: float, v_crit: float | None, pulse: Pulse = Pulse()) -> PointTask:
    """Return the paper's trial at speed v [m/s]: the 20 N hit, judged over ten seconds."""
    return PointTask.make(params, v, peak=PEAK_N, t_hit=pulse.t_start,
                          pulse_duration=pulse.duration, duration=DURATION_S,
                          threshold=shimmy.THRESHOLD_MPS2,
                          expect_decay=v_crit is None or v < EXPECT_DECAY_BELOW * v_crit)


def _crit(design: Design, name: str, xs) -> np.ndarray:
    return hopf.critical_speeds(design.arrays(**{name: np.asarray(xs, dtype=float)}))


def _none(x):
    return None if x is None or not math.isfinite(x) else float(x)


@dataclass
class VaryResult:
    """The answer of ``design --vary``."""

    parameter: str
    unit: str
    range: tuple[float, float]
    max_speed_mps: float
    safe_linear: list
    safe_hit: list
    safe_persistent: list | None
    limits: dict = field(default_factory=dict)       # 'lo'/'hi' -> criterion -> speed
    notes: list = field(default_factory=list)
    work: dict = field(default_factory=dict)

    def as_json(self) -> dict:
        """Return the result as a JSON-ready dict (the speed limits at both ends of the range)."""
        return {'parameter': self.parameter, 'unit': self.unit, 'range': list(self.range),
                'max_speed_mps': self.max_speed_mps, 'safe_linear': self.safe_linear,
                'safe_hit': self.safe_hit, 'safe_persistent': self.safe_persistent,
                'speed_limit_at_lo_mps': self.limits.get('lo'),
                'speed_limit_at_hi_mps': self.limits.get('hi'),
                'notes': self.notes, 'work': self.work}


def safe_linear(design: Design, name: str, lo: float, hi: float, V: float,
                n: int = 401) -> Intervals:
    """Return the values of ``name`` whose Hopf speed is above V [m/s] (or absent).

    The grid's critical speeds come by continuation, the brackets by the stability scan up
    to V.
    """
    def grid(xs):
        vc = hopf.critical_speed_map(design.arrays(**{name: xs[:, None]}))[0][:, 0]
        return np.isnan(vc) | (vc > V)

    def judge(xs):
        return hopf.stable_up_to(design.arrays(**{name: xs}), V)
    return find_intervals(lo, hi, n, 1e-9 * (hi - lo), judge, grid)


def safe_hit(design: Design, name: str, lo: float, hi: float, V: float, engine: SweepEngine,
             resolution: float) -> Intervals:
    """Values of ``name`` where the 20 N hit at V decays within the ten seconds."""
    def judge(xs):
        vcs = _crit(design, name, xs)
        tasks = [hit_task(design.caster(**{name: float(x)}), V, _none(vc))
                 for x, vc in zip(xs, vcs)]
        return [r.get('shimmy') is False for r in engine.run(tasks, phase='hit')]
    return find_intervals(lo, hi, _coarse(resolution), resolution * (hi - lo), judge)


def _coarse(resolution: float) -> int:
    """Grid values of a simulated criterion: COARSE_FRACTION apart (or finer)."""
    return int(math.ceil(1.0 / max(resolution, COARSE_FRACTION))) + 1


def safe_persistent(design: Design, name: str, lo: float, hi: float, V: float,
                    resolution: float, engine: SweepEngine) -> Intervals:
    """Values of ``name`` with no stable limit cycle at V (undecided counts as unsafe)."""
    undecided = []

    def judge(xs):
        rs = persistence_verdicts([(design.caster(**{name: float(x)}), V) for x in xs],
                                  engine)
        undecided.extend(float(x) for x, r in zip(xs, rs) if r is None)
        return [r is False for r in rs]
    iv = find_intervals(lo, hi, _coarse(resolution), resolution * (hi - lo), judge)
    iv.undecided = sorted(undecided)
    return iv


def speed_limits(designs: list, engine: SweepEngine, resolution: float = 0.01,
                 persistence: bool = True) -> tuple[list, list | None]:
    """Run the chart's searches for each CasterParams, in the same rounds.

    The occurrence speed (the lowest speed at which the 20 N hit is followed by more than
    ten seconds of vibration: Occurrence records) and the persistence speed (from the first
    grid speed with shimmy, the grid walked and then bisected: Persistence records).
    """
    speeds = [float(v) for v in np.geomspace(SPEED_MIN_MPS, SPEED_MAX_MPS, HIT_GRID_SPEEDS)]
    crit = [_none(float(hopf.critical_speeds(p.as_dict()))) for p in designs]

    def make(d, v):
        return hit_task(designs[d], v, crit[d])

    def cycle(d, v):
        return CycleTask.make(designs[d], v)
    tasks = [make(d, v) for d in range(len(designs)) for v in speeds]
    flat = engine.run(tasks, phase='occurrence grid')
    n = len(speeds)
    grid = [flat[i * n:(i + 1) * n] for i in range(len(designs))]
    search = OccurrenceSearch(speeds, grid, make, resolution)
    cycles = PersistenceSearch(speeds, grid, cycle, resolution) if persistence else None
    run_searches(engine, [search] + ([cycles] if cycles else []))
    return search.out, (cycles.out if cycles else None)


def persistence_limits(p: Persistence) -> tuple:
    """Return (onset, below, undecided) of a persistence search.

    The lowest speed [m/s] found with a persistent shimmy (None: none up to 15 m/s), the
    highest speed tried below every speed not shown free of one (None: none), the speeds
    left undecided (no speed above an undecided one is claimed safe).
    """
    path = sorted(p.path)
    undecided = [v for v, kind in path if persists(kind) is None]
    below = None
    for v, kind in path:
        if persists(kind) is not False:
            break
        below = v
    return p.speed, below, undecided


def vary(design: Design, name: str, lo: float, hi: float, V: float, engine: SweepEngine,
         resolution: float = 0.01, linear_only: bool = False,
         persistence: bool = True) -> VaryResult:
    """``design --vary``: the safe values of ``name`` up to speed V by the three criteria.

    ``persistence`` False: no limit-cycle search (``safe_persistent`` None).
    """
    from caster_sim.physics.design import variable
    lin = safe_linear(design, name, lo, hi, V)
    res = VaryResult(parameter=name, unit=variable(name).spec.unit, range=(lo, hi),
                     max_speed_mps=V, safe_linear=lin.safe, safe_hit=[],
                     safe_persistent=None)
    res.work['linear_evaluations'] = lin.evaluations
    vc = _crit(design, name, [lo, hi])
    res.limits = {k: {'linear': _none(v)} for k, v in zip(('lo', 'hi'), vc)}
    res.notes += design.extrapolations(**{name: lo}) + design.extrapolations(**{name: hi})
    if linear_only:
        res.safe_hit = None
        return res
    hit = safe_hit(design, name, lo, hi, V, engine, resolution)
    res.safe_hit = hit.safe
    res.work['hit_runs'] = hit.evaluations
    if persistence:
        per = safe_persistent(design, name, lo, hi, V, resolution, engine)
        res.safe_persistent = per.safe
        res.work['persistence_tests'] = per.evaluations
        if per.undecided:
            res.notes.append(f'persistence undecided (taken as unsafe) at {name} = '
                             + ', '.join(f'{x:g}' for x in per.undecided))
    occ, pers = speed_limits([design.caster(**{name: lo}), design.caster(**{name: hi})],
                             engine, persistence=persistence)
    for (k, x), o, p in zip((('lo', lo), ('hi', hi)), occ, pers or [None, None]):
        res.limits[k]['hit'] = o.speed
        if p is None:
            continue
        v, _, open_ = persistence_limits(p)
        res.limits[k]['persistent'] = v
        if open_:
            res.notes.append(f'persistence at {name}={x:g} undecided at speeds '
                             + ', '.join(f'{u:.3g}' for u in open_) + ' m/s')
    res.work['engine'] = {ph: {'points': st.points, 'cached': st.cached,
                               'simulated_s': round(st.integrated_s, 1)}
                          for ph, st in engine.stats.items()}
    return res
