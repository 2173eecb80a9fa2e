"""The detector's engine (caster_bench.detection.watch) in this process, without ROS.

Samples, acknowledgements and a clock are fed by hand to a ShimmyWatch; its verdicts,
outcomes, log lines and status are checked against the rules it owns: the coverage of a
watch (a late start, a gap, a silent stream), a superseded or abandoned watch, the measured
interval, a window that cannot fit, and the verdicts of the criterion it feeds.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from caster_bench.detection.history import SampleHistory
from caster_bench.detection.watch import (
    ACK_OLD, ACK_RESTART, ACK_WATCH, ERROR, IMU_SILENT_S, OK, SAME_STREAM_S, UNJUDGED, WARN,
    ShimmyWatch, ack_kind)
from caster_sim.physics import shimmy
from caster_sim.physics.params import ParameterError
from caster_sim.ros.contract import (
    OUTCOME_ABANDONED, OUTCOME_DECAYED, OUTCOME_SHIMMY, OUTCOME_SUPERSEDED, OUTCOMES,
    OUTCOME_UNJUDGED_GAP, OUTCOME_UNJUDGED_SILENT, OUTCOME_UNJUDGED_START,
    OUTCOME_UNJUDGED_STOPPED)

DT = 1.0e-3
BASE = 1.0e6   # the simulator's clock [s] when it published the sample stamped 0


class Log:
    """Records the engine's log lines as (level, text)."""

    def __init__(self):
        self.lines: list[tuple[str, str]] = []

    def info(self, msg, **kw):
        self.lines.append(('info', msg))

    def warning(self, msg, **kw):
        self.lines.append(('warning', msg))

    def error(self, msg, **kw):
        self.lines.append(('error', msg))

    def text(self) -> str:
        return '\n'.join(m for _, m in self.lines)


class Bench:
    """A ShimmyWatch with recorded outputs, a hand-driven steady clock and simulator."""

    def __init__(self, threshold=1.0, duration=0.5, window=0.05):
        self.params = dict(threshold=threshold, duration=duration, window=window)
        self.log = Log()
        self.verdicts, self.detected = [], []
        self.statuses = 0
        self.now = 100.0
        self.sim = SimpleNamespace(alive=True, sim_time=None, describe=lambda: 'sim gone')
        self.w = ShimmyWatch(self.params.__getitem__, self.log, self.verdicts.append,
                             self.detected.append, self._status, clock=lambda: self.now)
        self.seq = 0

    def _status(self):
        self.statuses += 1

    def feed(self, t, a=None, skip_seq=0, sent=None):
        """Feed samples at times ``t`` and flush.

        ``a``: accelerations (shimmy by default); ``sent``: publication times (default:
        published in real time from BASE on).
        """
        t = np.round(np.asarray(t, dtype=float), 9)
        a = _shimmy(t) if a is None else np.asarray(a, dtype=float)
        sent = BASE + t if sent is None else np.asarray(sent, dtype=float)
        self.seq += skip_seq
        seq = list(range(self.seq + 1, self.seq + 1 + t.size))
        self.seq += t.size
        self.w.t_buf.extend(t.tolist())
        self.w.a_buf.extend(a.tolist())
        self.w.sent_buf.extend(sent.tolist())
        self.w.seq_buf.extend(seq)
        self.w.ns_buf.extend((t * 1e9).round().astype(np.int64).tolist())
        self.w.heard()
        self.w.flush()
        self.sim.sim_time = float(t[-1])

    def ack(self, t_applied, hit_id, age=0.0, sent=None):
        """Acknowledge an applied hit, ``age`` s old; sent (default) as the stream reached it."""
        self.w.on_ack(t_applied, hit_id, BASE + t_applied if sent is None else sent, age)

    def outcomes(self):
        return [v.outcome for v in self.verdicts]


def _shimmy(t):
    """Return a vibration that stays above the threshold: 5 m/s^2 at 20 Hz."""
    return 5.0 * np.sin(2 * np.pi * 20.0 * t)


def _times(t0, t1):
    return np.arange(round(t0 / DT), round(t1 / DT)) * DT


def test_a_late_start_is_not_judged_no_sample_at_the_hit():
    b = Bench()
    b.ack(0.5, 7.0, 0.0)                         # the ack before any sample: a watch
    assert b.w.state() == 'watching'
    b.feed(_times(0.6, 0.7))                      # the first sample 100 ms after the hit
    assert b.outcomes() == [OUTCOME_UNJUDGED_START]
    assert OUTCOMES[b.verdicts[0].outcome] == 'not judged: no Imu samples at the hit'
    v = b.verdicts[0]
    assert (v.hit_id, v.t_hit, v.t_verdict) == (7.0, 0.5, 0.6)
    assert math.isnan(v.amplitude)
    assert b.detected == []                       # no Bool for a watch not judged
    assert b.w.state() == UNJUDGED
    level, message, values = b.w.status(b.sim)
    assert level == WARN and 'was not judged' in message and 'started late' in message
    assert values['state'] == UNJUDGED and values['hits'] == '1'


def test_a_gap_in_the_window_is_not_judged_samples_missing():
    b = Bench()
    b.feed(_times(0.0, 0.5))
    b.ack(0.3, 1.0, 0.0)                         # inside the kept samples: covered
    assert b.outcomes() == [] and b.w.watching()
    b.feed(_times(0.5, 0.55))
    b.feed(_times(0.555, 0.6), skip_seq=5)        # 4 samples missing, 5 by the numbers
    assert b.outcomes() == [OUTCOME_UNJUDGED_GAP]
    assert OUTCOMES[OUTCOME_UNJUDGED_GAP] == 'not judged: Imu samples missing in the window'
    assert b.verdicts[0].t_verdict == pytest.approx(0.555)
    assert b.w.lost == 5 and b.verdicts[0].imu_lost == 5
    text = b.log.text()
    assert 'no /caster/imu sample between t=0.549000 s and t=0.555000 s' in text
    assert 'none lost by sequence numbers' not in text
    assert '5 Imu samples lost (5 in all' in text


def test_a_sparser_stream_is_a_gap_none_lost_by_sequence_numbers():
    b = Bench()
    b.feed(_times(0.0, 0.5))
    b.ack(0.45, 1.0, 0.0)
    b.feed(_times(0.5, 0.6)[::5])                 # every fifth sample, numbers unbroken
    assert b.outcomes() == [OUTCOME_UNJUDGED_GAP]
    assert b.w.lost == 0
    assert 'none lost by sequence numbers: the stream came sparser' in b.log.text()


def test_two_missing_samples_are_tolerated_and_the_vibration_is_shimmy():
    b = Bench(duration=0.5, window=0.05)
    t = _times(0.0, 1.2)
    a = _shimmy(t)
    b.feed(t[:200], a[:200])
    b.ack(0.1, 3.0, 0.0)
    keep = np.ones(t.size, bool)
    keep[300:302] = False                         # two in a row: still covered
    b.feed(t[200:][keep[200:]], a[200:][keep[200:]])
    assert b.outcomes() == [OUTCOME_SHIMMY]
    assert b.detected == [True]
    v = b.verdicts[0]
    assert v.t_verdict - v.t_hit == pytest.approx(0.5, abs=2 * DT)
    assert v.amplitude == pytest.approx(5.0, rel=0.05)
    assert v.frequency == pytest.approx(20.0, rel=0.1)
    level, message, values = b.w.status(b.sim)
    assert level == WARN and message.startswith('shimmy: the vibration continued')
    assert values['verdicts'] == '1' and values['state'] == 'shimmy'


def test_a_vibration_that_dies_out_decays_and_the_status_is_ok():
    b = Bench()
    t = _times(0.0, 0.6)
    a = np.where(t < 0.2, _shimmy(t), 0.0)
    b.feed(t[:50], a[:50])
    b.ack(0.04, 2.0, 0.0)
    b.feed(t[50:], a[50:])
    assert b.outcomes() == [OUTCOME_DECAYED]
    assert b.detected == [False]
    assert 0.2 < b.verdicts[0].t_verdict < 0.3
    level, message, _ = b.w.status(b.sim)
    assert level == OK and message.startswith('decayed: the vibration fell below 1 m/s^2')


def test_a_hit_before_the_verdict_supersedes_the_watch():
    b = Bench()
    b.feed(_times(0.0, 0.2))
    b.ack(0.1, 1.0, 0.0)
    b.ack(0.19, 2.0, 0.0)
    assert b.outcomes() == [OUTCOME_SUPERSEDED]
    assert b.verdicts[0].hit_id == 1.0 and b.verdicts[0].t_hit == 0.1
    assert b.w.t_hit == 0.19 and b.w.hits == 2 and b.w.watching()
    assert 'watching the new hit (the old one gets no verdict)' in b.log.text()


def test_an_ack_of_a_hit_before_the_first_sample_is_not_judged_and_a_stale_one_ignored():
    # A detector started after a hit gets its ack from the history: it answers "not
    # judged" (a client waiting for that hit hears why); one sent over 5 s ago was before
    # this detector ran and is left alone.
    b = Bench()
    b.feed(_times(1.0, 1.5))
    b.ack(0.5, 1.0, 2.0)                          # before the kept samples, 2 s old
    assert b.outcomes() == [OUTCOME_UNJUDGED_START] and b.verdicts[0].hit_id == 1.0
    assert 'started late' in b.log.text()
    b.ack(1.4, 2.0, 6.0)                          # sent 6 s before it arrived
    assert b.w.hits == 1 and len(b.verdicts) == 1
    assert 'before this detector ran' in b.log.text()
    b.ack(0.4, 3.0, 0.5)                          # not after the hit it answered: history
    assert b.w.hits == 1 and 'the history of the acknowledgements' in b.log.text()


def test_a_hit_that_ended_not_judged_gets_no_more_outcomes_after_a_restart():
    # Seen by hand: after "not judged" the stream restarted and the old hit was watched
    # again, with outcomes 4, 5, 3 from a later second simulator, or "superseded".
    b = Bench()
    b.feed(_times(1.0, 1.5))
    b.ack(0.5, 1.0, 0.2)
    assert b.outcomes() == [OUTCOME_UNJUDGED_START]
    b.feed(_times(0.0, 0.2), sent=BASE + 10.0 + _times(0.0, 0.2))     # a new simulator
    b.feed(_times(0.2, 0.3), sent=BASE + 10.2 + _times(0.0, 0.1))
    assert b.outcomes() == [OUTCOME_UNJUDGED_START] and not b.w.watching()
    assert b.w.state() == 'idle'
    b.w.ignore('two simulators: test')
    b.w.ignore(None)
    b.ack(0.35, 2.0, sent=BASE + 10.35)
    b.feed(_times(0.3, 1.0), sent=BASE + 10.3 + _times(0.0, 0.7))
    assert b.outcomes() == [OUTCOME_UNJUDGED_START, OUTCOME_SHIMMY]
    assert b.verdicts[1].hit_id == 2.0


def test_the_silence_of_a_new_stream_counts_from_the_restart():
    b = Bench()
    b.feed(_times(5.0, 5.2))
    b.now += 3 * IMU_SILENT_S                     # the old simulator died long ago
    b.w.on_sim_restart(5.199, 0.0)                # the new one's /clock, no Imu yet
    b.sim.sim_time = 0.01
    assert b.w.status(b.sim)[0] != ERROR
    b.now += 2 * IMU_SILENT_S
    level, message, _ = b.w.status(b.sim)
    assert level == ERROR and 'none received yet' in message


def _dies_at(t, t_end):
    """Return the shimmy vibration, cut to 0 m/s^2 from ``t_end`` on."""
    return np.where(t < t_end, _shimmy(t), 0.0)


@pytest.mark.parametrize('rtf, t_hit, age', [(1.0, 0.2, 1.5), (1.0, 0.2, 0.5),
                                             (10.0, 5.0, 2.5)])
def test_an_ack_delivered_after_later_samples_is_judged_from_the_kept_samples(
        rtf, t_hit, age):
    # A reliable writer repairs a lost ack on its next heartbeat (seconds later), a late
    # matched reader gets it from the history: the hit is still judged, as the whole
    # record would judge it (shimmy.judge, the offline reference).
    b = Bench()
    t = _times(0.0, t_hit + 1.5)
    a = _dies_at(t, t_hit + 0.3)
    b.feed(t, a, sent=BASE + t / rtf)
    b.ack(t_hit, 4.0, age, sent=BASE + t_hit / rtf)
    ref = shimmy.judge(t, a, t_hit, **b.params)
    assert not ref.shimmy
    assert b.outcomes() == [OUTCOME_DECAYED] and b.verdicts[0].hit_id == 4.0
    assert b.verdicts[0].t_verdict == ref.t_verdict
    assert t_hit + 0.3 < ref.t_verdict <= t_hit + 0.3 + 0.05    # within a window of the end
    assert b.detected == [False]


def test_a_late_ack_of_a_sustained_vibration_is_shimmy_at_once_and_then_idle():
    b = Bench()
    t = _times(0.0, 2.0)
    b.feed(t)
    b.ack(0.2, 1.0, 1.8)
    assert b.outcomes() == [OUTCOME_SHIMMY]
    assert b.verdicts[0].t_verdict == pytest.approx(0.2 + 0.5)
    assert b.detected == [True] and not b.w.watching()


def test_a_late_ack_over_a_gap_in_the_kept_samples_is_not_judged():
    b = Bench()
    t = _times(0.0, 1.0)
    b.feed(t[(t < 0.4) | (t >= 0.45)])
    b.ack(0.2, 1.0, 0.8)
    assert b.outcomes() == [OUTCOME_UNJUDGED_GAP]
    assert b.verdicts[0].t_verdict == pytest.approx(0.45)


def test_an_ack_sent_after_the_stream_passed_its_hit_is_a_restarted_simulator():
    # The old simulator published up to 30 s and died; a new one, whose samples have not
    # arrived, applied a hit at its t = 5 s: sent after the old stream's sample at 5 s
    # (25 s later), however old the ack is when it arrives.
    b = Bench()
    b.feed(_times(0.0, 30.0))
    b.ack(5.0, 9.0, 1.5, sent=BASE + 32.0)
    assert b.w.watching() and b.w.t_hit == 5.0 and b.w.t_last is None
    assert 'the simulator restarted' in b.log.text()
    b.feed(_times(4.0, 6.0), sent=BASE + 33.0 + _times(0.0, 2.0))
    assert b.outcomes() == [OUTCOME_SHIMMY] and b.verdicts[0].hit_id == 9.0


def test_a_clock_going_back_after_the_new_simulators_samples_keeps_their_watch():
    # The new simulator's Imu reached the detector before its /clock: the restart is
    # already taken from the stamps, its watch must survive the clock's late news.
    b = Bench()
    b.feed(_times(20.0, 30.0))
    b.feed(_times(0.0, 0.3), sent=BASE + 40.0 + _times(0.0, 0.3))
    b.ack(0.35, 2.0, sent=BASE + 40.3)
    b.w.on_sim_restart(30.0, 0.31)
    assert b.w.watching() and b.w.t_first == 0.0
    b.feed(_times(0.3, 1.0), sent=BASE + 40.0 + _times(0.3, 1.0))
    assert b.outcomes() == [OUTCOME_SHIMMY] and b.verdicts[0].hit_id == 2.0


def test_the_rule_of_acknowledgements_at_its_edges():
    h = SampleHistory(10.0, 1.0)
    t = np.round(np.arange(3900, 4901) * DT, 9)          # kept: 3.9 to 4.9 s
    h.append(t, np.zeros(t.size), BASE + t)
    assert ack_kind(5.0, BASE + 4.9, h, None) == ACK_WATCH             # ahead of the stream
    assert ack_kind(4.9, BASE + 99.0, h, 4.0) == ACK_WATCH             # at its last sample
    assert ack_kind(4.5, BASE + 4.5, h, None) == ACK_WATCH             # delivered late
    assert ack_kind(4.5, BASE + 4.2, h, None) == ACK_WATCH             # sent as it was taken
    assert ack_kind(4.5, BASE + 4.5 + SAME_STREAM_S, h, None) == ACK_WATCH
    assert ack_kind(4.5, BASE + 4.51 + SAME_STREAM_S, h, None) == ACK_RESTART
    assert ack_kind(0.5, BASE + 3.9 + 0.51, h, None) == ACK_RESTART    # a new simulator
    assert ack_kind(0.5, BASE + 0.5, h, None) == ACK_WATCH             # before the samples
    assert ack_kind(4.5, BASE + 4.5, h, 4.6) == ACK_OLD                # before the watched
    assert ack_kind(4.5, BASE + 4.5, h, 4.5) == ACK_OLD
    assert ack_kind(0.5, BASE, SampleHistory(10.0, 1.0), 4.0) == ACK_WATCH   # no samples


def test_the_history_keeps_the_publication_span_and_the_simulated_span():
    h = SampleHistory(2.0, 1.0)
    for k in range(100):                                  # RTF 10: 0.1 s published each
        t = np.round((np.arange(1000) + 1000 * k) * DT, 9)
        h.append(t, t, BASE + t / 10.0)
    assert h.t[-1] == 99.999 and abs(h.t[0] - 80.0) <= 1.5 * DT       # 2 s of publication
    assert h.published_at(90.0) == BASE + 9.0 and h.published_at(100.0) is None
    assert np.array_equal(h.a, h.t)
    h.keep_published_s = 0.0                              # then 1 simulated s
    h.append(np.array([100.0]), np.array([1.0]), np.array([BASE + 10.0]))
    assert abs(h.t[0] - 99.0) <= 1.5 * DT and h.t[-1] == 100.0
    h.clear()
    assert len(h) == 0 and h.published_at(0.0) is None


def test_two_simulators_abandon_the_watch_and_no_sample_or_ack_is_taken_until_one_stops():
    b = Bench()
    b.feed(_times(0.0, 0.2))
    b.ack(0.15, 1.0)
    b.w.ignore('two simulators: test')
    assert b.outcomes() == [OUTCOME_ABANDONED] and b.w.t_last is None
    b.feed(_times(0.2, 0.4))
    b.ack(0.45, 2.0)
    assert b.w.t_last is None and b.w.received == 200 and not b.w.watching()
    assert 'not watched: hit 2 at t=0.450000 s: two simulators: test' in b.log.text()
    b.w.ignore(None)                              # one left: a new stream
    b.feed(_times(0.4, 0.6))
    b.ack(0.65, 3.0)
    b.feed(_times(0.6, 1.2))
    assert b.outcomes() == [OUTCOME_ABANDONED, OUTCOME_SHIMMY]
    assert b.verdicts[1].hit_id == 3.0 and b.w.lost == 0


def test_a_stream_that_stops_while_the_clock_runs_ends_the_watch_unjudged():
    b = Bench()
    b.feed(_times(0.0, 0.2))
    b.ack(0.15, 1.0, 0.0)
    b.sim.sim_time = 0.5                          # the clock runs on, no sample comes
    b.now += IMU_SILENT_S / 2
    b.w.check_silence(b.sim)
    assert b.outcomes() == []                     # not silent long enough
    b.now += IMU_SILENT_S
    level, message, _ = b.w.status(b.sim)
    assert level == ERROR and message.startswith('no /caster/imu sample for 3.0 s')
    b.w.check_silence(b.sim)
    assert b.outcomes() == [OUTCOME_UNJUDGED_SILENT]
    assert b.verdicts[0].t_verdict == pytest.approx(0.199)


def test_a_held_simulator_is_no_silence():
    b = Bench()
    b.feed(_times(0.0, 0.2))
    b.ack(0.15, 1.0, 0.0)
    b.now += 10.0                                 # /clock stays at the last sample
    b.w.check_silence(b.sim)
    assert b.outcomes() == [] and b.w.watching()


def test_the_clock_going_back_abandons_the_watch():
    b = Bench()
    b.feed(_times(5.0, 5.2))
    b.ack(5.1, 1.0, 0.0)
    b.feed(_times(0.0, 0.05))                     # a restarted simulator
    assert b.outcomes() == [OUTCOME_ABANDONED]
    assert b.w.t_hit is None and b.w.t_first == 0.0
    assert 'the simulator restarted): Imu history cleared, the watch' in b.log.text()


def test_a_stopped_detector_ends_the_watch_unjudged():
    b = Bench()
    b.feed(_times(0.0, 0.2))
    b.ack(0.15, 1.0, 0.0)
    b.w.stop()
    assert b.outcomes() == [OUTCOME_UNJUDGED_STOPPED]
    b.w.stop()                                    # once only
    assert len(b.verdicts) == 1


def test_the_interval_is_measured_and_a_change_rebuilds_the_criterion():
    b = Bench()
    b.feed(_times(0.0, 0.01))                     # 10 samples: too few to measure
    assert b.w.dt is None and b.w.received == 0
    b.feed(_times(0.01, 0.03))
    assert b.w.dt == pytest.approx(DT) and b.w.received == 30
    b.feed(np.arange(1, 101) * 2 * DT + 0.03)
    assert b.w.dt == pytest.approx(2 * DT)
    assert 'Imu interval changed: 0.001 s -> 0.002 s' in b.log.text()


def test_a_window_below_two_samples_gives_no_criterion_and_an_error():
    b = Bench(window=0.02)
    b.feed(np.arange(30) * 0.02)                  # 50 Hz: one sample per window
    assert b.w.crit is None and 'holds fewer than 2 samples' in b.w.unfit
    level, message, _ = b.w.status(b.sim)
    assert level == ERROR and message == b.w.unfit
    assert not b.w.ready(True, 2.0)
    with pytest.raises(ParameterError, match='window=0.03 s holds fewer than 2 samples'):
        b.w.validate(dict(window=0.03, duration=0.5))
    with pytest.raises(ParameterError, match='must be shorter than duration=0.5 s'):
        b.w.validate(dict(window=0.5, duration=0.5))
    b.w.validate(dict(window=0.05, duration=0.5))
    b.params['window'] = 0.05
    b.w.applied({'window': 0.05})
    assert b.w.crit is not None and b.w.unfit is None and b.w.ready(True, 2.0)


def test_a_loss_warns_once_in_the_status():
    b = Bench()
    b.feed(_times(0.0, 0.1))
    assert b.w.status(b.sim)[0] == OK
    b.feed(_times(0.103, 0.2), skip_seq=3)
    level, message, values = b.w.status(b.sim)
    assert level == WARN and message.endswith('; 3 Imu samples lost so far')
    assert values['imu_lost'] == '3'
    assert b.w.status(b.sim)[0] == OK


def test_non_finite_and_repeated_samples_are_dropped_and_count_as_missing():
    b = Bench()
    b.feed(_times(0.0, 0.2))
    b.ack(0.15, 1.0, 0.0)
    t = _times(0.2, 0.3)
    a = _shimmy(t)
    a[10:13] = np.nan                             # three in a row: a gap of four intervals
    b.feed(np.concatenate([t[:5], t[3:5], t[5:]]), np.concatenate([a[:5], a[3:5], a[5:]]))
    assert b.w.received == 200 + 97               # the repeats and the NaNs not counted
    assert '3 /caster/imu samples with a non-finite linear_acceleration.y dropped' in (
        b.log.text())
    assert b.outcomes() == [OUTCOME_UNJUDGED_GAP]
    assert b.verdicts[0].t_verdict == pytest.approx(0.213)
