"""The simulated criteria under uncertainty: stopping the searches early changes no answer.

`uncertain_search.select` drives each sampled design's occurrence and persistence searches
(the chart's own classes) only as far as three order statistics need. Here the designs'
verdicts come from known rules (a design shimmies from its own speed on, has a stable
cycle from another, some verdicts undecided or diverged), through an engine that answers
them without simulating. The order statistics must equal those of every design's
complete searches (`inverse.speed_limits`, the plain Monte Carlo loop) on the same
engine, exactly, at every confidence, and take fewer points.
"""

from __future__ import annotations

import numpy as np
import pytest

from caster_bench.chart.order_stats import order_statistics, ranks
from caster_bench.chart.sweep import CycleTask
from caster_bench.chart.uncertain_search import (HIT, PERSISTENT_C, SampleSearch,
                                                 complete_safe_speeds, grid_speeds, select)
from caster_sim.physics.params import CasterParams


class RuleEngine:
    """Answer points from each design's rule: (occurrence speed, cycle speed, undecided band)."""

    def __init__(self, rules: dict):
        self.rules, self.points, self.stats = rules, 0, {}

    def run(self, tasks, phase='points'):
        self.points += len(tasks)
        out = []
        for t in tasks:
            occ, cyc, band, diverge = self.rules[t.params]
            if isinstance(t, CycleTask):
                kind = ('undecided' if band and band[0] <= t.speed < band[1] else
                        'stable' if t.speed >= cyc else 'none')
                out.append({'cycle': kind})
            elif diverge and t.speed < occ:
                out.append({'shimmy': None})        # a run that ends without a verdict
            else:
                out.append({'shimmy': bool(t.speed >= occ)})
        return out


def designs_and_rules(n: int, seed: int):
    rng = np.random.default_rng(seed)
    designs, rules = [], {}
    for i in range(n):
        p = CasterParams.from_case(1, c_A=0.0139 * (1 + 1e-6 * i))
        r = rng.random()
        occ = 0.01 if r < 0.03 else np.inf if r > 0.9 else float(np.exp(rng.normal(-0.3, 0.5)))
        cyc = occ * float(rng.uniform(0.7, 1.6)) if np.isfinite(occ) else 3.0
        band = (0.8 * cyc, cyc) if i % 7 == 0 else None
        rules[tuple(p.as_dict().items())] = (occ, cyc, band, i % 11 == 0)
        designs.append(p)
    return designs, rules


@pytest.mark.parametrize('confidence', [0.95, 0.5, 0.1])
def test_select_gives_the_order_statistics_of_the_complete_searches(confidence):
    designs, rules = designs_and_rules(240, seed=3)
    r = ranks(len(designs), confidence)
    speeds = grid_speeds()
    lazy_engine = RuleEngine(rules)
    searches = [SampleSearch(p, None, speeds, 0.01) for p in designs]
    got = select(searches, [HIT, PERSISTENT_C], r, lazy_engine)
    full_engine = RuleEngine(rules)
    full = complete_safe_speeds(designs, full_engine, 0.01, persistence=True)
    for c in (HIT, PERSISTENT_C):
        assert got[c] == order_statistics(full[c], r), c
    assert lazy_engine.points < 0.6 * full_engine.points, (lazy_engine.points,
                                                           full_engine.points)


def test_the_bounds_always_hold_the_final_value():
    designs, rules = designs_and_rules(60, seed=5)
    speeds = grid_speeds()
    engine = RuleEngine(rules)
    full = complete_safe_speeds(designs, RuleEngine(rules), 0.01, persistence=True)
    for i, p in enumerate(designs):
        s = SampleSearch(p, None, speeds, 0.01)
        while True:
            for c, final in ((HIT, full[HIT][i]), (PERSISTENT_C, full[PERSISTENT_C][i])):
                lo, hi = s.bounds(c)
                assert lo <= final <= hi, (i, c, lo, final, hi)
            if s.walking:
                s.feed_walk(engine.run([s.walk_task()])[0])
                continue
            pts = [(c, s.next_point(c)) for c in (HIT, PERSISTENT_C)]
            pts = [(c, pt) for c, pt in pts if pt is not None]
            if not pts:
                break
            for c, (v, task) in pts:
                s.feed(c, v, engine.run([task])[0])
        assert s.bounds(HIT) == (full[HIT][i], full[HIT][i])
        assert s.bounds(PERSISTENT_C) == (full[PERSISTENT_C][i], full[PERSISTENT_C][i])
