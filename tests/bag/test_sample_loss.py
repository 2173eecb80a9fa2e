"""sample_loss: the one count of lost samples, on streams whose losses the test makes."""

from __future__ import annotations

import numpy as np
import pytest

from caster_bench import sample_loss as sl

MS = 1_000_000


def stream(rate_hz, n, t0_ns=0, seq0=1):
    """Return n samples of one publisher: (sequence numbers, stamps [ns])."""
    seq = np.arange(seq0, seq0 + n)
    st = t0_ns + np.rint(np.arange(1, n + 1) * 1e9 / rate_hz).astype(np.int64)
    return seq, st


def test_complete_stream_is_0_lost_only_with_the_clock():
    seq, st = stream(1000, 5000)
    loss = sl.count(seq, st, last_clock_ns=int(st[-1]))
    assert loss.total == 0 and loss.method == sl.SEQUENCE
    assert loss.describe().startswith('0 lost')
    no_clock = sl.count(seq, st, clock_known=False)
    assert no_clock.total is None and no_clock.at_end is None
    assert '0 lost' not in no_clock.describe() and 'completeness unknown' in no_clock.describe()


def test_start_inner_gaps_and_tail():
    seq, st = stream(1000, 10000)
    keep = np.ones(seq.size, bool)
    keep[:250] = False            # recorder started late: 250 before the first
    keep[4000:4007] = False       # a gap of 7
    keep[6000] = False            # and of 1
    keep[-30:] = False            # 30 after the last received, before the last /clock
    loss = sl.count(seq[keep], st[keep], last_clock_ns=int(st[-1]))
    assert (loss.at_start, loss.in_gaps, loss.gaps, loss.at_end) == (250, 8, 2, 30)
    assert loss.total == int((~keep).sum()) == 288
    assert loss.first_gaps == [(4000, 7), (6000, 1)]


def test_streaming_in_batches_equals_one_batch():
    seq, st = stream(1000, 20000)
    rng = np.random.default_rng(3)
    keep = rng.random(seq.size) > 0.01
    one = sl.count(seq[keep], st[keep], int(st[-1]))
    c = sl.SequenceCounter()
    idx = np.flatnonzero(keep)
    for part in np.array_split(idx, 37):
        c.feed(seq[part], st[part])
    assert c.report(int(st[-1])).as_dict() == one.as_dict()
    assert one.total == int((~keep).sum())


def test_restart_counts_the_new_publishers_start():
    a_seq, a_st = stream(1000, 3000)                 # simulator 1: 3 s
    b_seq, b_st = stream(1000, 2000)                 # restarted: from seq 1, t = 0 again
    seq = np.concatenate([a_seq, b_seq[120:]])       # its first 120 not received
    st = np.concatenate([a_st, b_st[120:]])
    loss = sl.count(seq, st, last_clock_ns=int(b_st[-1]))
    assert loss.publishers == 2 and loss.at_start == 120 and loss.in_gaps == 0
    assert loss.total == 120
    late = sl.SequenceCounter()                        # a reader that started at seq 501
    late.feed(seq[500:], st[500:])
    assert (late.before_first, late.lost_since_first, late.lost) == (500, 120, 620)


def test_rate_change_1000_to_10_hz_is_no_loss():
    """The simulator's imu_rate_hz changed at run time: same writer, numbers go on."""
    s1, t1 = stream(1000, 4000)
    s2, t2 = stream(10, 100, t0_ns=int(t1[-1]), seq0=int(s1[-1]) + 1)
    seq, st = np.concatenate([s1, s2]), np.concatenate([t1, t2])
    loss = sl.count(seq, st, last_clock_ns=int(st[-1]))
    assert loss.total == 0, loss.describe()
    # the tail is counted at the new rate: 3 samples at 10 Hz after the last received
    late = sl.count(seq[:-3], st[:-3], last_clock_ns=int(st[-1]))
    assert late.at_end == 3 and late.total == 3
    # and the stamp fallback does not mistake the rate change for a gap either
    assert sl.count(np.zeros(seq.size), st, int(st[-1])).in_gaps == 0


def test_interleaved_publishers_are_told_apart():
    a_seq, a_st = stream(1000, 2000, seq0=5001)
    b_seq, b_st = stream(1000, 2000)
    order = np.argsort(np.concatenate([a_st, b_st]), kind='stable')
    seq = np.concatenate([a_seq, b_seq])[order]
    st = np.concatenate([a_st, b_st])[order]
    keep = np.ones(seq.size, bool)
    keep[1001] = False
    loss = sl.count(seq[keep], st[keep], int(st[-1]))
    assert loss.publishers == 2 and loss.in_gaps == 1
    assert loss.at_start == 5000       # the first publisher's first 5000 were before


def test_tail_cases():
    assert sl.tail(10 * MS, MS, 15 * MS) == (5, '5 sample(s) up to the last /clock')
    assert sl.tail(10 * MS, MS, 10 * MS)[0] == 0
    assert sl.tail(10 * MS, MS, 9 * MS)[0] is None       # clock older than the sample
    assert sl.tail(10 * MS, MS, 10 * MS - 1)[0] == 0     # within rounding of the sample
    assert sl.tail(10 * MS, MS, None)[0] is None
    assert sl.tail(10 * MS, None, 12 * MS)[0] is None


def test_stamp_fallback_counts_gaps_but_never_claims_0_lost():
    seq, st = stream(1000, 3000)
    keep = np.ones(st.size, bool)
    keep[100:110] = False
    keep[2000] = False
    loss = sl.count(np.zeros(int(keep.sum())), st[keep], last_clock_ns=int(st[-1]))
    assert loss.method == sl.STAMPS and loss.in_gaps == 11 and loss.gaps == 2
    assert loss.at_start is None and loss.total is None
    assert 'header stamps' in loss.describe() and loss.describe().startswith('at least 11')


def test_no_sequence_numbers_live_is_unavailable():
    c = sl.SequenceCounter()
    c.feed([0, 0, 0], [1, 2, 3])
    assert c.unavailable and c.report(3).total is None


def test_duplicates_are_not_losses():
    seq, st = stream(1000, 100)
    seq = np.concatenate([seq[:50], seq[49:]])
    st = np.concatenate([st[:50], st[49:]])
    loss = sl.count(seq, st, int(st[-1]))
    assert loss.total == 0 and loss.duplicates == 1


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
    seq, st = stream(rate, 3 * rate)
    keep = np.ones(seq.size, bool)
    keep[rate // 2: rate // 2 + 3] = False
    loss = sl.count(seq[keep], st[keep], int(st[-1]))
    assert loss.total == 3
