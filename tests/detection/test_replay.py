"""The replay of a recording (caster_bench.detection.replay) says what the engine said live.

Seeded scenarios, in this process: simulators that restart, change their sample rate and
lose samples, hits whose acknowledgements arrive late or early, responses that decay or
go on, fed to a live ShimmyWatch in random chunks in the order they would arrive. The
same messages, as a bag holds them, replayed: every verdict equal field by field, and
every acknowledged hit with exactly one verdict. The live engine is also fed the same
scenario in other chunks: its verdicts do not depend on them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from caster_bench.detection.replay import diff, replay
from caster_sim.ros.contract import (OUTCOME_SHIMMY, OUTCOME_UNJUDGED_SILENT,
                                     OUTCOME_UNJUDGED_TWO_SIMS, OUTCOMES)
from tests.detection._bench import BASE, Bench, times

SEEDS = range(40)


def scenario(seed: int):
    """Return the messages of one random scenario: [(arrival, kind, payload)] and params."""
    rng = np.random.default_rng(seed)
    events = []
    sims = int(rng.integers(1, 4))
    base = BASE
    for sim in range(1, sims + 1):
        t_end = float(rng.uniform(3.0, 8.0))
        rtf = float(rng.choice([1.0, 3.0, 10.0]))
        rate_changes = sorted(rng.uniform(0.5, t_end, int(rng.integers(0, 3))).tolist())
        rates = [1000.0] + [float(rng.choice([100.0, 250.0, 1000.0])) for _ in rate_changes]
        t, edges = [], [0.0] + rate_changes + [t_end]
        for k in range(len(rates)):
            dt = 1.0 / rates[k]
            lo = edges[k] if not t else t[-1] + dt
            t.extend(np.arange(lo, edges[k + 1], dt).tolist())
        t = np.round(np.asarray(t), 9)
        hits = np.sort(rng.uniform(0.2, t_end, int(rng.integers(1, 5))))
        a = np.zeros(t.size)
        for h in hits:                       # a response from each hit
            grow = rng.choice([-3.0, 0.0])
            on = t >= h
            a[on] = 4.0 * np.exp(grow * (t[on] - h)) * np.sin(2 * np.pi * 20 * (t[on] - h))
        a += 0.01 * rng.standard_normal(t.size)
        pub = base + t / rtf
        keep = np.ones(t.size, bool)
        for _ in range(int(rng.integers(0, 3))):         # losses
            i = int(rng.integers(0, t.size))
            keep[i:i + int(rng.integers(1, 8))] = False
        seq = np.arange(1, t.size + 1)
        first = int(rng.integers(0, 50)) if sim > 1 or rng.random() < 0.5 else 0
        keep[:first] = False                 # joined late
        idx = np.flatnonzero(keep)
        cuts = np.sort(rng.choice(np.arange(1, idx.size), min(idx.size - 1, 40),
                                  replace=False)) if idx.size > 1 else []
        ts = np.round(np.arange(0.0, t_end, 0.01), 9)
        speed = np.where(ts < t_end / 2, 0.5, 2.5)
        ps = base + ts / rtf
        done = 0
        for part in np.split(idx, cuts):
            if part.size:
                p_end = float(pub[part[-1]])
                # the node takes the states queued before the samples it judges
                k = int(np.searchsorted(ps, p_end, side='right'))
                if k > done:
                    events.append((p_end - 1e-6, 'state', (sim, ts[done:k], speed[done:k],
                                                           ps[done:k])))
                    done = k
                events.append((p_end, 'imu', (sim, t[part], a[part], pub[part], seq[part])))
        for c in np.arange(0.0, t_end, 0.05):
            events.append((float(base + c / rtf) + 1e-4, 'clock', (sim, float(c),
                                                                   float(base + c / rtf))))
        for k, h in enumerate(hits):
            sent = base + max(h - rng.uniform(0.0, 0.5) * rtf, 0.0) / rtf
            late = float(rng.choice([0.0, 0.0, 0.01, 0.5, 2.0]))
            events.append((sent + late, 'ack', (sim, float(h), 100.0 * sim + k, sent)))
        # the next simulator after this one, or (a second one) while it runs
        base = float(pub[-1]) + float(rng.uniform(1.5, 4.0)) if rng.random() < 0.7 else \
            float(pub[0]) + float(rng.uniform(1.0, 2.0))
    events.sort(key=lambda e: e[0])
    return events


def run_live(events, chunk_seed: int | None = None) -> Bench:
    """Feed a scenario to a live engine in arrival order (states up front, as they come)."""
    b = Bench(duration=2.0, window=0.1)
    rng = np.random.default_rng(chunk_seed)
    for _, kind, p in events:
        if kind == 'imu':
            sim, t, a, pub, seq = p
            b.seq[('imu', sim)] = int(seq[0]) - 1
            splits = [t.size] if chunk_seed is None else sorted(
                set(rng.integers(1, t.size + 1, 3).tolist()) | {t.size})
            lo = 0
            for hi in splits:
                if hi > lo:
                    b.feed(t[lo:hi], a[lo:hi], sim=sim, pub=pub[lo:hi])
                lo = hi
        elif kind == 'state':
            sim, ts, speed, pub = p
            b.states(ts, speed, sim=sim, pub=pub)
        elif kind == 'clock':
            sim, c, pub = p
            b.clock(c, sim=sim, pub=pub)
            b.w.check_silence()
        else:
            sim, h, hid, sent = p
            b.ack(h, hid, sent=sent, sim=sim)
    b.pub_now = math.inf                         # long after: a simulator gone is gone
    b.w.check_silence()
    return b


@pytest.mark.parametrize('seed', SEEDS)
def test_the_replay_of_a_recording_gives_every_verdict_the_engine_gave_live(seed):
    events = scenario(seed)
    live = run_live(events)
    acks = [p for _, kind, p in events if kind == 'ack']
    # exactly one verdict per applied hit
    per_hit = {}
    for v in live.verdicts:
        per_hit.setdefault((v.hit_id, v.t_hit), []).append(OUTCOMES[v.outcome])
    assert all(len(x) == 1 for x in per_hit.values()), (seed, per_hit)
    assert len(per_hit) == len(acks), (seed, per_hit, acks)
    # the replay of the bag
    _, results = replay(live.streams(params=(1.0, 2.0, 0.1)))
    assert len(results) == len(acks)
    for res in results:
        assert res.replayed is not None, (seed, res.ack, res.recorded)
        # a stream that reached the detector late (it said "stopped") is the one input
        # the bag has and the detector did not: said, not replayed
        late = res.recorded[0].outcome == OUTCOME_UNJUDGED_SILENT and res.explained
        assert res.agree or late, (seed, res.ack, diff(res.recorded[0], res.replayed))
    # and other chunks give the same verdicts
    again = run_live(events, chunk_seed=seed)
    assert [v for v in again.verdicts] == [v for v in live.verdicts] or all(
        not diff(x, y) for x, y in zip(again.verdicts, live.verdicts)), seed


def test_the_scenarios_cover_every_kind_of_outcome():
    seen = set()
    for seed in SEEDS:
        seen |= {v.outcome for v in run_live(scenario(seed)).verdicts}
    names = {OUTCOMES[o] for o in seen}
    assert {'shimmy', 'decayed', 'superseded', 'abandoned',
            'not judged: two simulators applied the hit'} <= names, names
    assert any(n.startswith('not judged') for n in names), names
    assert math.isfinite(len(seen))


@pytest.mark.parametrize('heard_first', [False, True])
def test_a_second_simulator_is_replayed_as_the_detector_knew_it_at_the_ack(heard_first):
    # A second simulator publishes from 10.2 s (publication time) on; the ack at 10.55 s.
    # Whether the detector had its samples when it took the ack decides "two simulators"
    # or a judgement; the bag has them either way: the replay follows what the detector
    # knew, and agrees field by field.
    b = Bench(duration=0.5, window=0.05)
    b.base[2] = BASE + 10.0
    b.feed(times(10.0, 10.5))
    if heard_first:
        b.feed(times(0.2, 0.6), sim=2)
    b.ack(10.6, 5.0, sent=BASE + 10.55)
    if not heard_first:
        b.feed(times(0.2, 0.6), sim=2)                # came after the ack
    b.feed(times(10.5, 11.5))
    b.feed(times(0.6, 1.5), sim=2)
    b.pub_now = math.inf
    b.w.check_silence()
    want = OUTCOME_UNJUDGED_TWO_SIMS if heard_first else OUTCOME_SHIMMY
    assert b.outcomes() == [want], b.log.text()
    _, results = replay(b.streams(params=(1.0, 0.5, 0.05)))
    assert len(results) == 1 and results[0].agree, (results[0].replayed, results[0].diffs)
