"""sample_loss: the one definition of a lost sample, per run, on streams the test makes."""

from __future__ import annotations

import numpy as np
import pytest

from caster_bench import sample_loss as sl
from caster_sim.ros.runs import RunSplitter

MS = 1_000_000
BASE = 1_700_000_000 * 10**9     # publication times [ns]


def stream(rate_hz, n, t0_ns=0, seq0=1, rtf=1.0, pub0=BASE):
    """Return n samples of one publisher: (sequence numbers, stamps [ns], publications)."""
    seq = np.arange(seq0, seq0 + n)
    st = t0_ns + np.rint(np.arange(1, n + 1) * 1e9 / rate_hz).astype(np.int64)
    return seq, st, pub0 + ((st - t0_ns) / rtf).astype(np.int64)


def clocks(st, pub, every=10):
    """Return the /clock of a stream: the stamp of its last sample, every ``every``."""
    idx = np.arange(every - 1, st.size, every).tolist()
    if idx[-1] != st.size - 1:
        idx.append(st.size - 1)
    idx = np.asarray(idx)
    return np.arange(1, idx.size + 1), st[idx], pub[idx] + 1000


def test_complete_stream_is_0_lost_only_with_the_clock():
    seq, st, pub = stream(1000, 5000)
    loss = sl.count(seq, st, pub, clocks(st, pub))
    assert loss.total == 0 and loss.method == sl.SEQUENCE
    assert loss.describe().startswith('0 lost')
    no_clock = sl.count(seq, st, pub)
    assert no_clock.total is None and no_clock.runs[0].at_end is None
    assert '0 lost' not in no_clock.describe()
    assert no_clock.describe().startswith('no sample missing seen, end unknown')


def test_a_record_that_did_not_end_cleanly_says_end_unknown_never_0_lost():
    # a killed recorder: the samples after its last flush are gone, the bag's last /clock
    # is the one of its last sample (both were written), and still the end is not known
    seq, st, pub = stream(1000, 5000)
    keep = np.ones(seq.size, bool)
    keep[:30] = False
    loss = sl.count(seq[keep], st[keep], pub[keep], clocks(st[keep], pub[keep]),
                    end_clean=False)
    assert loss.total is None and loss.known == 30
    assert loss.describe().startswith('at least 30 lost, end unknown')
    assert 'did not end cleanly' in loss.describe()


def test_start_inner_gaps_and_tail():
    seq, st, pub = stream(1000, 10000)
    keep = np.ones(seq.size, bool)
    keep[:250] = False            # recorder started late: 250 before the first
    keep[4000:4007] = False       # a gap of 7
    keep[6000] = False            # and of 1
    keep[-30:] = False            # 30 after the last received, before the last /clock
    (loss,) = sl.count(seq[keep], st[keep], pub[keep], clocks(st, pub)).runs
    assert (loss.at_start, loss.in_gaps, loss.gaps, loss.at_end) == (250, 8, 2, 30)
    assert loss.total == int((~keep).sum()) == 288
    assert loss.first_gaps == [(4000, 7), (6000, 1)]


def test_streaming_in_batches_equals_one_batch():
    seq, st, pub = stream(1000, 20000)
    rng = np.random.default_rng(3)
    keep = rng.random(seq.size) > 0.01
    c = clocks(st, pub)
    one = sl.count(seq[keep], st[keep], pub[keep], c)
    runs, clock = RunSplitter(), RunSplitter(strict=False)
    clock.feed(*c)
    for part in np.array_split(np.flatnonzero(keep), 37):
        runs.feed(seq[part], st[part], pub[part])
    assert sl.losses(runs, clock).as_dict() == one.as_dict()
    assert one.total == int((~keep).sum())


def test_each_simulator_run_is_counted_on_its_own_with_its_own_clock():
    a = stream(1000, 3000)                               # simulator 1: 3 s, complete
    b = stream(1000, 2000, pub0=BASE + 5 * 10**9)        # restarted: from seq 1, t = 0
    seq = np.concatenate([a[0], b[0][120:]])             # its first 120 not received
    st = np.concatenate([a[1], b[1][120:]])
    pub = np.concatenate([a[2], b[2][120:]])
    ca, cb = clocks(a[1], a[2]), clocks(b[1], b[2])
    c = tuple(np.concatenate([x, y]) for x, y in zip(ca, cb))
    loss = sl.count(seq, st, pub, c)
    assert [r.run for r in loss.runs] == [1, 2]
    assert loss.runs[0].total == 0 and loss.runs[1].total == 120
    assert loss.total == 120
    text = loss.describe()
    assert text.startswith('120 lost in 2 simulator runs: run 1: 0 lost'), text
    # run 1 ended (run 2 began after it): its end is proven by its own /clock even when
    # the record did not end cleanly; run 2's is not
    open_end = sl.count(seq, st, pub, c, end_clean=False)
    assert open_end.runs[0].total == 0 and open_end.runs[1].total is None


def test_rate_change_1000_to_10_hz_is_no_loss():
    """The simulator's imu_rate_hz changed at run time: same writer, numbers go on."""
    s1, t1, p1 = stream(1000, 4000)
    s2, t2, p2 = stream(10, 100, t0_ns=int(t1[-1]), seq0=int(s1[-1]) + 1, pub0=int(p1[-1]))
    seq, st, pub = (np.concatenate(x) for x in ((s1, s2), (t1, t2), (p1, p2)))
    loss = sl.count(seq, st, pub, clocks(st, pub))
    assert loss.total == 0, loss.describe()
    # the tail is counted at the new rate: 3 samples at 10 Hz after the last received
    late = sl.count(seq[:-3], st[:-3], pub[:-3], clocks(st, pub))
    assert late.runs[0].at_end == 3 and late.total == 3
    # and the stamp fallback does not mistake the rate change for a gap either
    assert sl.count(np.zeros(seq.size), st, pub, clocks(st, pub)).runs[0].in_gaps == 0


def test_interleaved_publishers_are_told_apart():
    a = stream(1000, 2000, seq0=5001)
    b = stream(1000, 2000)
    order = np.argsort(np.concatenate([a[1], b[1]]), kind='stable')
    seq, st, pub = (np.concatenate([x, y])[order] for x, y in zip(a, b))
    keep = np.ones(seq.size, bool)
    keep[1001] = False
    loss = sl.count(seq[keep], st[keep], pub[keep])
    assert len(loss.runs) == 2 and sum(r.in_gaps for r in loss.runs) == 1
    assert loss.runs[0].at_start == 5000   # the first publisher's first 5000 were before


def test_tail_cases():
    assert sl.tail(10 * MS, MS, 15 * MS) == (5, '5 sample(s) up to the last /clock')
    assert sl.tail(10 * MS, MS, 10 * MS)[0] == 0
    assert sl.tail(10 * MS, MS, 9 * MS)[0] is None       # clock older than the sample
    assert sl.tail(10 * MS, MS, 10 * MS - 1)[0] == 0     # within rounding of the sample
    assert sl.tail(10 * MS, MS, None)[0] is None
    assert sl.tail(10 * MS, None, 12 * MS)[0] is None


def test_stamp_fallback_counts_gaps_but_never_claims_0_lost():
    seq, st, pub = stream(1000, 3000)
    keep = np.ones(st.size, bool)
    keep[100:110] = False
    keep[2000] = False
    loss = sl.count(np.zeros(int(keep.sum())), st[keep], pub[keep], clocks(st, pub))
    (run,) = loss.runs
    assert loss.method == sl.STAMPS and run.in_gaps == 11 and run.gaps == 2
    assert run.at_start is None and loss.total is None
    assert 'header stamps' in loss.describe()
    assert loss.describe().startswith('at least 11 lost, start unknown')


def test_duplicates_are_not_losses():
    seq, st, pub = stream(1000, 100)
    seq, st, pub = (np.concatenate([x[:50], x[49:]]) for x in (seq, st, pub))
    loss = sl.count(seq, st, pub, clocks(st, pub))
    assert loss.total == 0 and loss.runs[0].duplicates == 1


def test_the_window_of_a_hit_counts_only_its_own_samples():
    seq = np.array([1, 2, 3, 6, 7, 9, 10], dtype=float)
    t = np.arange(seq.size) * 1e-3
    assert sl.window_missing(seq, t, 0, 6) == 3
    assert sl.window_missing(seq, t, 3, 4) == 0
    assert sl.window_missing(seq, t, 2, 3) == 2


def test_stamp_ns_decodes_clock_and_imu():
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    m = Clock()
    m.clock.sec, m.clock.nanosec = 12, 345
    assert sl.stamp_ns(serialize_message(m)) == 12_000_000_345
    from tests.bag._helpers import make_imu
    assert sl.stamp_ns(serialize_message(make_imu(1234))) == 1_234_000_000


@pytest.mark.parametrize('rate', [10, 1000, 10000])
def test_exact_at_every_rate(rate):
    seq, st, pub = stream(rate, 3 * rate)
    keep = np.ones(seq.size, bool)
    keep[rate // 2: rate // 2 + 3] = False
    loss = sl.count(seq[keep], st[keep], pub[keep], clocks(st, pub))
    assert loss.total == 3
