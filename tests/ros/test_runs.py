"""caster_sim.ros.runs: the one rule that splits a stream into simulator runs."""

from __future__ import annotations

import numpy as np

from caster_sim.ros.runs import (CONFLICT_S, RunSplitter, ack_fit, ack_late_start, pair,
                                 publishing_at)

S = 10**9


def writer(n, seq0=1, t0=0.0, pub0=0.0, rate=1000.0, rtf=1.0):
    """Return (seq, stamp ns, pub ns) of n messages of one writer."""
    seq = np.arange(seq0, seq0 + n)
    t = t0 + np.arange(n) / rate
    return seq, np.rint(t * S).astype(np.int64), np.rint((pub0 + (t - t0) / rtf) * S).astype(
        np.int64)


def test_a_restart_begins_a_new_run_by_the_numbers_or_the_stamps():
    r = RunSplitter()
    assert set(r.feed(*writer(100)).tolist()) == {1}
    # a new writer: its numbers go back (and its stamps)
    assert set(r.feed(*writer(50, pub0=10.0)).tolist()) == {2}
    # stamps going back with numbers going on: still not the same writer
    seq, st, pub = writer(10, seq0=200, pub0=20.0)
    assert set(r.feed(seq, st, pub).tolist()) == {3}
    assert [x.received for x in r.runs] == [100, 50, 10]
    assert not r.conflict(int(21 * S))            # a restart never interleaves


def test_a_new_writer_above_a_short_lived_one_is_told_by_the_silence_before_it():
    # a receiver matched the new writer late, after a predecessor that lived briefly:
    # its numbers and stamps are above the old one's, but it comes after a silence
    r = RunSplitter()
    r.feed(*writer(100))                               # 0.1 s of messages
    seq, st, pub = writer(100, seq0=600, t0=0.6, pub0=5.0)
    assert set(r.feed(seq, st, pub).tolist()) == {2}
    # a third one repeats the second one's numbers and stamps: one message at a time, each
    # goes on with the one that published last
    third = writer(100, pub0=9.0)
    for one in zip(*third):
        r.feed(*([x] for x in one))
    seq, st, pub = writer(100, seq0=101, t0=0.1, pub0=9.1)
    assert set(r.feed(seq, st, pub).tolist()) == {3} and r.get(1).received == 100
    # a writer that held (nothing lost) goes on after any silence
    held = RunSplitter()
    held.feed(*writer(100))
    seq, st, pub = writer(100, seq0=101, t0=0.1, pub0=30.0)
    assert set(held.feed(seq, st, pub).tolist()) == {1}


def test_a_receiver_that_slept_takes_the_silence_for_its_own_not_a_new_writer():
    # SIGSTOP of the receiver for 5 s: the writer ran on, the receiver lost what its
    # queue could not hold; the next message it gets is numbered and stamped above
    seq, st, pub = writer(100, seq0=5000, t0=5.0, pub0=5.0)
    for slept in (False, True):
        r = RunSplitter()
        r.feed(*writer(100))
        if slept:
            r.slept(int(0.2 * S), int(4.9 * S))
        assert set(r.feed(seq, st, pub).tolist()) == ({1} if slept else {2})
    assert r.get(1).in_gaps == 5000 - 101


def test_gaps_duplicates_and_a_late_start_are_counted_per_run():
    r = RunSplitter()
    seq, st, pub = writer(100, seq0=41)           # 40 before the first received
    keep = np.ones(100, bool)
    keep[10:13] = False
    r.feed(seq[keep], st[keep], pub[keep])
    r.feed(seq[-1:], st[-1:], pub[-1:])            # the last one again
    (run,) = r.runs
    assert (run.at_start, run.in_gaps, run.gaps, run.duplicates) == (40, 3, 1, 1)
    assert run.lost_so_far == 43 and run.received == 97


def test_two_writers_at_once_are_two_runs_and_a_conflict_while_they_interleave():
    a = writer(2000, seq0=5001, t0=5.0, pub0=100.0)
    b = writer(2000, pub0=100.5)
    pub = np.concatenate([a[2], b[2]])
    order = np.argsort(pub, kind='stable')
    seq, st, pb = (np.concatenate([x, y])[order] for x, y in zip(a, b))
    r = RunSplitter()
    runs = r.feed(seq, st, pb)
    assert [x.received for x in r.runs] == [2000, 2000]
    assert np.array_equal(runs[order < 2000], np.full(2000, 1))
    assert r.conflict(int(101.9 * S)) and r.interleaved_runs == (1, 2)
    assert not r.conflict(int((102.5 + CONFLICT_S + 0.1) * S))   # both stopped since
    # what was acknowledged while both published (not before the second, not after)
    assert r.interleaved_at(int(101.0 * S)) == (1, 2)
    assert r.interleaved_at(int(99.0 * S)) is None
    assert r.interleaved_at(int(103.5 * S)) is None


def test_a_clock_may_repeat_its_time_while_the_simulator_holds():
    r = RunSplitter(strict=False)
    r.feed([1, 2, 3, 4], [5 * S, 5 * S, 5 * S, 6 * S], [1, 2, 3, 4])
    assert [x.received for x in r.runs] == [4] and r.runs[0].duplicates == 0
    assert RunSplitter().feed([1, 2], [5, 5], [1, 2]).tolist() == [1, 2]  # samples: not


def test_pairing_and_ended():
    imu, clock = RunSplitter(), RunSplitter(strict=False)
    imu.feed(*writer(1000, pub0=0.0))
    imu.feed(*writer(1000, pub0=5.0))
    clock.feed(*writer(100, rate=100.0, pub0=0.0))
    clock.feed(*writer(100, rate=100.0, pub0=5.0))
    paired = pair(imu, clock)
    assert paired[1].index == 1 and paired[2].index == 2
    assert imu.ended(imu.get(1)) and not imu.ended(imu.get(2))


def test_an_ack_belongs_to_the_run_publishing_not_past_the_hit_when_it_was_sent():
    t = np.arange(0, 10, 1e-3)
    pub = 100.0 + t                               # real time
    assert ack_fit(t, pub, 5.5, 105.0) is not None          # ahead of the stream
    assert ack_fit(t, pub, 5.0, 105.0) is not None          # at its current time
    assert ack_fit(t, pub, 3.0, 105.0) is None              # a hit it was past
    assert ack_fit(t, pub, 5.0, 120.0) is None              # not publishing then
    # of two runs publishing at once, the one nearer the hit took it
    other = np.arange(0, 10, 1e-3) + 30.0
    assert ack_fit(other, pub, 35.5, 105.0) > ack_fit(t, pub, 35.5, 105.0)
    # publishing when it was sent: it took the hit too
    assert publishing_at(pub, 105.0) and publishing_at(pub, 110.4)
    assert not publishing_at(pub, 111.1) and not publishing_at(pub, 99.4)
    # a run this receiver joined only after the hit
    assert ack_late_start(6.0, 106.0, 5.5, 105.2)
    assert not ack_late_start(6.0, 130.0, 5.5, 105.2)
    assert not ack_late_start(5.0, 106.0, 5.5, 105.2)
