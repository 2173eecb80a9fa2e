"""The detector's engine (caster_bench.detection.watch) in this process, without ROS.

Samples of numbered simulators, acknowledgements, states and clocks are fed by hand to a
ShimmyWatch; its verdicts, outcomes, log lines and status are checked against the rules it
owns: one verdict per applied hit, on the run that applied it, the coverage of a watch (a
late start, a gap, a silent stream), a superseded or abandoned watch, two simulators, the
measured interval, a window that cannot fit, the losses per run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from caster_bench.detection.history import SampleHistory
from caster_bench.detection.journal import Journal, key
from caster_bench.detection.views import speed_at
from caster_bench.detection.watch import ERROR, OK, ORPHAN_S, UNJUDGED, WARN
from caster_sim.physics import shimmy
from caster_sim.physics.params import ParameterError
from caster_sim.ros.contract import (
    OUTCOME_ABANDONED, OUTCOME_DECAYED, OUTCOME_SHIMMY, OUTCOME_SUPERSEDED, OUTCOMES,
    OUTCOME_UNJUDGED_GAP, OUTCOME_UNJUDGED_KILLED, OUTCOME_UNJUDGED_SILENT,
    OUTCOME_UNJUDGED_START, OUTCOME_UNJUDGED_STOPPED, OUTCOME_UNJUDGED_TWO_SIMS)
from tests.detection._bench import BASE, DT, Bench, shimmy_accel, times


def test_a_late_start_is_not_judged_no_sample_at_the_hit():
    b = Bench()
    b.ack(0.5, 7.0)                              # the ack before any sample: pending
    assert b.outcomes() == [] and b.w.hits == 0
    b.feed(times(0.6, 0.7))                      # the first sample 100 ms after the hit
    assert b.outcomes() == [OUTCOME_UNJUDGED_START]
    assert OUTCOMES[b.verdicts[0].outcome] == 'not judged: no Imu samples at the hit'
    v = b.verdicts[0]
    assert (v.hit_id, v.t_hit) == (7.0, 0.5)
    assert v.t_verdict == v.t_fed == pytest.approx(0.6, abs=1e-12)
    assert math.isnan(v.amplitude) and v.t_acked == pytest.approx(0.699, abs=1e-12)
    assert b.detected == []                       # no Bool for a watch not judged
    assert b.w.state() == UNJUDGED
    level, message, values = b.w.status(b.sim)
    assert level == WARN and 'was not judged' in message and 'started late' in message
    assert values['state'] == UNJUDGED and values['hits'] == '1'


def test_a_gap_in_the_window_is_not_judged_and_the_verdict_counts_its_window():
    b = Bench()
    b.feed(times(0.0, 0.5))
    b.ack(0.3, 1.0)                              # inside the kept samples: covered
    assert b.outcomes() == [] and b.w.watching()
    b.feed(times(0.5, 0.55))
    b.feed(times(0.555, 0.6), skip_seq=5)        # 4 samples missing, 5 by the numbers
    assert b.outcomes() == [OUTCOME_UNJUDGED_GAP]
    assert OUTCOMES[OUTCOME_UNJUDGED_GAP] == 'not judged: Imu samples missing in the window'
    assert b.verdicts[0].t_verdict == pytest.approx(0.555)
    assert b.w.lost == 5 and b.verdicts[0].imu_lost == 5
    text = b.log.text()
    assert 'no /caster/imu sample between t=0.549000 s and t=0.555000 s' in text
    assert 'none lost by sequence numbers' not in text


def test_a_sparser_stream_is_a_gap_none_lost_by_sequence_numbers():
    b = Bench()
    b.feed(times(0.0, 0.5))
    b.ack(0.45, 1.0)
    t = times(0.5, 0.6)[::5]                     # every fifth sample, numbers unbroken
    b.feed(t, pub=BASE + t)
    assert b.outcomes() == [OUTCOME_UNJUDGED_GAP]
    assert b.w.lost == 0 and b.verdicts[0].imu_lost == 0
    assert 'none lost by sequence numbers: the stream came sparser' in b.log.text()


def test_two_missing_samples_are_tolerated_and_the_vibration_is_shimmy():
    b = Bench(duration=0.5, window=0.05)
    t = times(0.0, 1.2)
    b.feed(t[:200])
    b.ack(0.1, 3.0)
    keep = np.ones(t.size, bool)
    keep[300:302] = False                         # two in a row: still covered
    tt = t[200:][keep[200:]]
    b.feed(tt[:100])
    b.feed(tt[100:], skip_seq=2)
    assert b.outcomes() == [OUTCOME_SHIMMY]
    assert b.detected == [True]
    v = b.verdicts[0]
    assert v.t_verdict - v.t_hit == pytest.approx(0.5, abs=2 * DT)
    assert v.amplitude == pytest.approx(5.0, rel=0.05)
    assert v.frequency == pytest.approx(20.0, rel=0.1)
    assert v.imu_lost == 2
    level, message, values = b.w.status(b.sim)
    assert level == WARN and message.startswith('shimmy: the vibration continued')
    assert values['verdicts'] == '1' and values['state'] == 'shimmy'


def test_a_vibration_that_dies_out_decays_and_the_status_is_ok():
    b = Bench()
    t = times(0.0, 0.6)
    a = np.where(t < 0.2, shimmy_accel(t), 0.0)
    b.feed(t[:50], a[:50])
    b.ack(0.04, 2.0)
    b.feed(t[50:], a[50:])
    assert b.outcomes() == [OUTCOME_DECAYED]
    assert b.detected == [False]
    assert 0.2 < b.verdicts[0].t_verdict < 0.3 and b.verdicts[0].imu_lost == 0
    level, message, _ = b.w.status(b.sim)
    assert level == OK and message.startswith('decayed: the vibration fell below 1 m/s^2')


def test_a_hit_before_the_verdict_supersedes_the_watch():
    b = Bench()
    b.feed(times(0.0, 0.2))
    b.ack(0.1, 1.0)
    b.ack(0.19, 2.0)
    assert b.outcomes() == [OUTCOME_SUPERSEDED]
    assert b.verdicts[0].hit_id == 1.0 and b.verdicts[0].t_hit == 0.1
    assert b.w.t_hit == 0.19 and b.w.hits == 2 and b.w.watching()
    assert 'watching the new hit (the old one gets no verdict)' in b.log.text()


def test_the_roller_speed_is_the_simulators_at_the_hit_on_its_run():
    b = Bench()
    b.states(times(0.0, 0.2, 0.01), np.linspace(0.5, 0.69, 20))
    b.feed(times(0.0, 0.2))
    b.ack(0.1, 1.0)
    b.states(times(0.2, 1.0, 0.01), 2.5)
    b.feed(times(0.2, 1.0))
    (v,) = b.verdicts
    assert v.outcome == OUTCOME_SHIMMY and v.roller_speed == pytest.approx(0.6)


def test_the_roller_speed_at_the_hit_is_unknown_without_the_states_around_it():
    # the detector's states of the run begin after the hit (it matched the writer late):
    # the speed at the hit is not told, not taken from a later state
    b = Bench()
    b.feed(times(0.0, 0.2))
    b.ack(0.1, 1.0)
    b.states(times(0.15, 1.0, 0.01), 2.5)
    b.feed(times(0.2, 1.0))
    assert math.isnan(b.verdicts[0].roller_speed)
    # states lost around the hit (a gap in their numbers): unknown too
    b = Bench()
    b.states(times(0.0, 0.09, 0.01), 0.5)
    b._next('state', 1, 3)                        # three states lost
    b.states(times(0.12, 1.0, 0.01), 2.5)
    b.feed(times(0.0, 0.2))
    b.ack(0.1, 1.0)
    b.feed(times(0.2, 1.0))
    assert math.isnan(b.verdicts[0].roller_speed)


def test_a_rogue_roller_speed_on_caster_state_is_no_speed():
    b = Bench()
    for v in (math.nan, -math.inf, 16.0):
        b.w.on_states([1], [v], [1], [1])              # another writer: one state each
    assert math.isnan(b.w.speed) and not b.w.state_runs.runs
    assert 'ignored roller speed nan m/s on /caster/state: allowed [0, ' in b.log.text()
    b.states(times(0.0, 0.2, 0.01), 0.6)
    assert b.w.speed == 0.6


def test_a_verdict_waits_for_the_state_after_its_hit():
    # the states lag behind the samples (a lost one repaired on the next heartbeat): the
    # verdict goes once the state after the hit came, with the speed at the hit
    b = Bench(duration=0.3)
    b.states(times(0.0, 0.1, 0.01), 0.6)
    b.feed(times(0.0, 0.2))
    b.ack(0.095, 1.0)
    b.feed(times(0.2, 0.6))
    assert b.verdicts == [] and b.detected == [True]
    b.states(times(0.1, 0.3, 0.01), 2.5)
    assert b.outcomes() == [OUTCOME_SHIMMY] and b.verdicts[0].roller_speed == 0.6
    # none comes: after SPEED_WAIT_S it goes with the speed unknown
    b.ack(0.705, 2.0)
    b.feed(times(0.6, 1.2))
    assert len(b.verdicts) == 1
    b.pub_now += 2.5
    b.w.check_silence()
    assert len(b.verdicts) == 2 and math.isnan(b.verdicts[1].roller_speed)


def test_speed_at_takes_the_last_state_once_the_next_one_came():
    h = SampleHistory(10.0, 10.0)
    assert speed_at(None, 1.0)[0] is False
    h.append(np.array([0.0, 0.01]), np.array([0.5, 0.6]), np.zeros(2), np.array([1, 2]))
    assert speed_at(h, 0.015)[0] is False                     # the next one is to come
    assert speed_at(h, 0.01) == (True, 0.6)                   # a state at the time
    assert speed_at(h, 0.005) == (True, 0.5)
    assert speed_at(h, -0.1)[0] is True and math.isnan(speed_at(h, -0.1)[1])
    h.append(np.array([0.05]), np.array([2.0]), np.zeros(1), np.array([6]))
    assert speed_at(h, 0.02)[0] is True and math.isnan(speed_at(h, 0.02)[1])   # lost ones
    g = SampleHistory(10.0, 10.0)                   # no numbers (0): the stamps decide
    g.append(np.array([0.0, 0.05]), np.array([0.5, 2.0]), np.zeros(2), np.zeros(2))
    assert speed_at(g, 0.02) == (True, 0.5)


def test_every_ack_is_answered_once_a_repeated_delivery_is_not_a_second_hit():
    b = Bench()
    b.feed(times(0.0, 0.2))
    b.ack(0.1, 1.0, sent=BASE + 0.09)
    b.ack(0.1, 1.0, sent=BASE + 0.09)            # the same ack again (transient local)
    b.feed(times(0.2, 1.0))
    assert b.outcomes() == [OUTCOME_SHIMMY] and b.w.hits == 1


def test_an_ack_sent_before_this_detector_ran_is_answered_unless_a_predecessor_did(tmp_path):
    # A detector started after a hit gets its ack from the history: it answers "not
    # judged" (a client waiting for that hit hears why); one its predecessor answered it
    # leaves alone (the journal), one its killed predecessor was watching it reports.
    path = str(tmp_path / 'journal.json')
    first = Bench(journal=Journal(path))
    first.feed(times(0.0, 0.3))
    first.ack(0.1, 1.0)                          # decided
    first.feed(times(0.3, 1.0), a=np.zeros(700))
    first.ack(1.2, 2.0, sent=BASE + 0.95)        # watched when it was killed
    first.feed(times(1.0, 1.3))
    assert first.outcomes() == [OUTCOME_DECAYED] and first.w.watching()
    first.ack(9.0, 5.0, sim=2, sent=BASE + 9.0)  # held, its run's samples not here yet
    assert Journal(path).inherited(key(5.0, round((BASE + 9.0) * 1e9))) is not None
    later = Bench(started=BASE + 1.3, journal=Journal(path))
    later.pub_now = BASE + 1.3
    later.ack(0.1, 1.0)                          # answered by the first: nothing
    later.ack(1.2, 2.0, sent=BASE + 0.95)        # the killed one's
    later.ack(0.9, 3.0, sent=BASE + 0.85)        # nobody's: no detector answered it
    assert later.outcomes() == []                # until its samples of the run come
    later.seq[('imu', 1)] = 1300
    later.feed(times(1.3, 1.5))
    assert sorted(later.outcomes()) == [OUTCOME_UNJUDGED_START, OUTCOME_UNJUDGED_KILLED]
    killed = [v for v in later.verdicts if v.outcome == OUTCOME_UNJUDGED_KILLED][0]
    assert killed.hit_id == 2.0 and killed.imu_lost == -1
    assert (killed.t_fed, killed.t_acked) == pytest.approx((0.0, 0.999), abs=1e-12)
    assert 'answered by the detector before this one' in later.log.text()
    assert later.w.hits == 2


def test_a_killed_detectors_hit_whose_ack_died_with_its_simulator_is_answered(tmp_path):
    # the detector was killed mid-watch, then its simulator: no ack of that hit will ever
    # reach the next detector (transient local dies with its writer); the journal says
    # it was watched, and the next detector answers it once, after ORPHAN_S or at its stop
    for stop in (False, True):
        path = str(tmp_path / f'journal-{stop}.json')
        first = Bench(journal=Journal(path))
        first.feed(times(0.0, 0.3))
        first.ack(0.2, 4.0, sent=BASE + 0.25)
        first.feed(times(0.3, 0.5))
        assert first.w.watching()
        later = Bench(started=BASE + 2.0, journal=Journal(path))
        later.pub_now = BASE + 2.0
        later.w.check_silence()
        assert later.outcomes() == []               # its ack may still come
        if stop:
            later.w.stop()
        else:
            later.pub_now = BASE + 2.0 + ORPHAN_S + 0.1
            later.w.check_silence()
        assert later.outcomes() == [OUTCOME_UNJUDGED_KILLED], stop
        v = later.verdicts[0]
        assert (v.hit_id, v.t_hit, v.imu_lost) == (4.0, pytest.approx(0.2), -1)
        assert 'acknowledgement never came' in later.log.text()
        later.ack(0.2, 4.0, sent=BASE + 0.25)       # it came after all: answered already
        later.w.check_silence()
        assert later.outcomes() == [OUTCOME_UNJUDGED_KILLED]
        assert Journal(path).inherited(key(4.0, round((BASE + 0.25) * 1e9))) is None


def test_a_restart_abandons_the_watch_once_the_new_run_runs_and_counts_per_run():
    b = Bench()
    b.states(times(0.0, 5.2, 0.01), 0.3)
    b.feed(times(5.0, 5.2), skip_seq=5000)       # run 1: joined late, 5000 before
    b.ack(5.1, 1.0)
    b.base[2] = BASE + 20.0                      # a restarted simulator
    b.states(times(0.0, 2.0, 0.01), 2.0, sim=2)
    b.feed(times(0.0, 0.5), sim=2)               # 15 s after run 1's last sample
    assert b.outcomes() == [OUTCOME_ABANDONED]
    b.feed(times(0.5, 1.5), sim=2)
    v = b.verdicts[0]
    assert v.roller_speed == 0.3 and v.imu_lost == 0       # run 1's speed, run 1's window
    assert 'run 1 ended' in b.log.text()
    b.ack(1.6, 2.0, sim=2)
    b.feed(times(1.5, 2.2), sim=2)
    assert b.outcomes() == [OUTCOME_ABANDONED, OUTCOME_SHIMMY]
    v = b.verdicts[1]
    assert v.imu_lost == 0 and v.roller_speed == 2.0 and v.t_fed == 0.0
    assert b.w.lost == 0                         # run 2's total: nothing of run 1's 5000
    assert b.w.runs.get(1).lost_so_far == 5000


def _dies_at(t, t_end):
    """Return the shimmy vibration, cut to 0 m/s^2 from ``t_end`` on."""
    return np.where(t < t_end, shimmy_accel(t), 0.0)


@pytest.mark.parametrize('rtf, t_hit', [(1.0, 0.2), (3.0, 0.2), (10.0, 5.0)])
def test_an_ack_delivered_after_later_samples_is_judged_from_the_kept_samples(rtf, t_hit):
    # A reliable writer repairs a lost ack on its next heartbeat (seconds later), a late
    # matched reader gets it from the history: the hit is still judged, as the whole
    # record would judge it (shimmy.judge, the offline reference).
    b = Bench()
    t = times(0.0, t_hit + 1.5)
    a = _dies_at(t, t_hit + 0.3)
    b.feed(t, a, pub=BASE + t / rtf)
    b.ack(t_hit, 4.0, sent=BASE + (t_hit - 0.05) / rtf)
    ref = shimmy.judge(t, a, t_hit, **b.params)
    assert not ref.shimmy
    assert b.outcomes() == [OUTCOME_DECAYED] and b.verdicts[0].hit_id == 4.0
    assert b.verdicts[0].t_verdict == ref.t_verdict
    assert b.verdicts[0].t_acked == t[-1]
    assert t_hit + 0.3 < ref.t_verdict <= t_hit + 0.3 + 0.05    # within a window of the end
    assert b.detected == [False]


def test_a_late_ack_over_a_gap_in_the_kept_samples_is_not_judged():
    b = Bench()
    t = times(0.0, 1.0)
    b.feed(t[t < 0.4])
    b.feed(t[t >= 0.45], skip_seq=50)
    b.ack(0.2, 1.0, sent=BASE + 0.15)
    assert b.outcomes() == [OUTCOME_UNJUDGED_GAP]
    assert b.verdicts[0].t_verdict == pytest.approx(0.45) and b.verdicts[0].imu_lost == 50


@pytest.mark.parametrize('chunk', [5, 1000])
def test_two_hits_before_a_late_start_are_not_judged_whatever_the_chunks(chunk):
    # both acks before the detector's first sample (it was started after them): the
    # first hit is not judged for want of samples, not superseded by the second, whether
    # the run's interval was known when they were placed (big chunks, the replay) or not
    b = Bench()
    b.ack(0.5, 7.0)
    b.ack(0.55, 8.0)
    t = times(0.6, 0.8)
    for i in range(0, t.size, chunk):
        b.feed(t[i:i + chunk])
    assert b.outcomes() == [OUTCOME_UNJUDGED_START] * 2, b.verdicts
    assert [v.t_verdict for v in b.verdicts] == pytest.approx([0.6, 0.6], abs=1e-12)


def test_a_restarted_simulators_ack_before_its_samples_waits_for_them():
    # The old simulator published up to 30 s and died; a new one, whose samples have not
    # arrived, applied a hit at its t = 5 s: it is watched on the new run.
    b = Bench()
    b.feed(times(0.0, 30.0))
    b.base[2] = BASE + 31.0
    b.ack(5.0, 9.0, sim=2, sent=BASE + 31.0 + 4.9)
    assert b.outcomes() == [] and not b.w.watching()
    b.feed(times(4.0, 6.0), sim=2)
    assert b.outcomes() == [OUTCOME_SHIMMY] and b.verdicts[0].hit_id == 9.0
    assert b.verdicts[0].t_fed == 4.0


def test_a_late_ack_of_a_hit_before_the_watched_one_gets_its_own_verdict():
    # As if it had come in order: watched until the newer hit's ack was taken.
    b = Bench()
    t = times(0.0, 2.0)
    b.feed(t[:1000])
    b.ack(0.8, 2.0, sent=BASE + 0.75)            # watched, taken at 0.999 s
    b.ack(0.1, 1.0, sent=BASE + 0.05)            # older, delivered late: shimmy at 0.6 s
    b.ack(0.6, 3.0, sent=BASE + 0.55)            # its verdict (1.1 s) would come later
    assert b.outcomes() == [OUTCOME_SHIMMY, OUTCOME_SUPERSEDED]
    assert [v.hit_id for v in b.verdicts] == [1.0, 3.0]
    assert b.verdicts[0].t_verdict == pytest.approx(0.6)
    b.feed(t[1000:])
    assert b.outcomes()[-1] == OUTCOME_SHIMMY and b.verdicts[-1].hit_id == 2.0


def test_a_hit_two_simulators_applied_is_answered_once_not_judged():
    b = Bench()
    b.base[2] = BASE + 10.0                      # started 10 s after the first
    b.feed(times(10.0, 10.5))
    b.feed(times(0.0, 0.5), sim=2)
    b.ack(10.6, 5.0, sent=BASE + 10.55)
    b.ack(0.6, 5.0, sim=2, sent=BASE + 10.551)   # the same hit, the second simulator
    assert b.outcomes() == [OUTCOME_UNJUDGED_TWO_SIMS]
    b.ack(10.6, 5.0, sim=2, sent=BASE + 10.552)  # ... applied at the first one's time
    assert b.outcomes() == [OUTCOME_UNJUDGED_TWO_SIMS]
    assert 'two simulators applied it' in b.log.text()
    b.feed(times(10.5, 11.5))
    b.feed(times(0.5, 1.5), sim=2)
    assert len(b.verdicts) == 1
    # while both publish, a hit either applied is not judged either (the other took it)
    b.ack(1.6, 6.0, sim=2, sent=BASE + 11.55)
    assert b.outcomes() == [OUTCOME_UNJUDGED_TWO_SIMS] * 2
    # the second one stopped: a hit of the first is judged on its run, the other's apart
    b.feed(times(11.5, 13.0))
    b.ack(13.1, 7.0, sent=BASE + 13.05)
    b.feed(times(13.0, 14.0))
    assert b.outcomes()[-1] == OUTCOME_SHIMMY and b.verdicts[-1].t_fed == 10.0


def test_a_hit_acknowledged_while_two_clocks_interleave_is_not_judged_once():
    # the second simulator's /clock interleaves with the first's (what the pendulum
    # refuses on), none of its samples came yet: the first one's ack is not judged
    b = Bench()
    b.base[2] = BASE + 10.0                      # started 10 s after the first
    b.feed(times(5.0, 10.5))
    for k in range(5):
        b.clock(10.1 + 0.1 * k)
        b.clock(0.1 + 0.1 * k, sim=2)
    b.ack(10.6, 5.0, sent=BASE + 10.55)
    assert b.outcomes() == [OUTCOME_UNJUDGED_TWO_SIMS]
    assert '/clock runs 1 and 2 interleaved' in b.log.text()
    # the second simulator's ack of the same hit, whose run never fed the detector
    b.ack(0.6, 5.0, sim=2, sent=BASE + 10.56)
    b.feed(times(10.5, 16.6))
    assert b.outcomes() == [OUTCOME_UNJUDGED_TWO_SIMS], b.verdicts
    assert 'applied by a second simulator too (no sample of it here' in b.log.text()
    # a clock that interleaved before is no evidence at a later hit
    b.ack(16.7, 6.0, sent=BASE + 16.65)
    b.feed(times(16.6, 18.0))
    assert b.outcomes()[-1] == OUTCOME_SHIMMY, b.verdicts


def test_a_stream_that_stops_while_its_clock_runs_ends_the_watch_unjudged():
    b = Bench()
    b.feed(times(0.0, 0.2))
    b.ack(0.15, 1.0)
    b.clock(0.199)
    b.clock(0.5, pub=BASE + 0.199 + 1.0)        # the clock runs on, no sample comes
    b.w.check_silence()
    assert b.outcomes() == []                    # not silent long enough
    b.clock(1.5, pub=BASE + 0.199 + 2.5)
    level, message, _ = b.w.status(b.sim)
    assert level == ERROR and 'no /caster/imu sample of run 1 for 2.5 s' in message
    b.w.check_silence()
    assert b.outcomes() == [OUTCOME_UNJUDGED_SILENT]
    assert b.verdicts[0].t_verdict == pytest.approx(0.199)


def test_a_held_simulator_is_no_silence():
    b = Bench()
    b.feed(times(0.0, 0.2))
    b.ack(0.15, 1.0)
    for pub in np.arange(0.2, 10.0, 0.1):       # /clock stays at the last sample
        b.clock(0.199, pub=BASE + pub)
    b.w.check_silence()
    assert b.outcomes() == [] and b.w.watching()


def test_a_stopped_detector_answers_what_it_holds_once():
    b = Bench()
    b.feed(times(0.0, 0.2))
    b.ack(0.15, 1.0)
    b.base[2] = BASE + 50.0
    b.ack(3.0, 2.0, sim=2, sent=BASE + 52.0)     # pending: its run's samples not here
    b.w.stop()
    assert b.outcomes() == [OUTCOME_UNJUDGED_STOPPED] * 2
    b.w.stop()                                    # once only
    assert len(b.verdicts) == 2


def test_the_interval_is_measured_and_a_change_rebuilds_the_criterion():
    b = Bench()
    b.feed(times(0.0, 0.01))                     # 10 samples: too few to measure
    assert b.w.dt is None and b.w.received == 10
    b.feed(times(0.01, 0.03))
    assert b.w.dt == pytest.approx(DT) and b.w.received == 30
    t = np.arange(1, 101) * 2 * DT + 0.03
    b.feed(t, pub=BASE + t)
    assert b.w.dt == pytest.approx(2 * DT)
    assert 'Imu interval of run 1 is now 0.002 s' in b.log.text()


def test_a_window_below_two_samples_gives_no_criterion_and_an_error():
    b = Bench(window=0.02)
    t = np.arange(30) * 0.02
    b.feed(t, pub=BASE + t)                      # 50 Hz: one sample per window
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


def test_the_runs_total_counts_the_start_and_a_loss_warns_once():
    b = Bench()
    b.feed(times(0.0, 0.1), skip_seq=40)         # joined late: 40 published before
    level, message, values = b.w.status(b.sim)
    assert level == WARN and values['imu_lost'] == '40'
    assert b.w.status(b.sim)[0] == OK
    b.feed(times(0.103, 0.2), skip_seq=2)
    level, message, values = b.w.status(b.sim)
    assert level == WARN and message.endswith('; 42 Imu samples of this run lost so far')
    assert values['imu_lost'] == '42' and values['run'] == '1'
    assert b.w.status(b.sim)[0] == OK


def test_non_finite_and_repeated_samples_are_dropped_and_count_as_missing():
    b = Bench()
    b.feed(times(0.0, 0.2))
    b.ack(0.15, 1.0)
    t = times(0.2, 0.3)
    a = shimmy_accel(t)
    a[10:13] = np.nan                             # three in a row: a gap of four intervals
    b.feed(t, a)
    assert b.w.received == 300                    # received; the NaNs are not judged
    assert '3 /caster/imu samples with a non-finite linear_acceleration.y dropped' in (
        b.log.text())
    assert b.outcomes() == [OUTCOME_UNJUDGED_GAP]
    assert b.verdicts[0].t_verdict == pytest.approx(0.213)
    assert b.verdicts[0].imu_lost == 3


def test_the_journal_survives_its_process_and_an_unwritable_one_is_said(tmp_path):
    j = Journal(str(tmp_path / 'a' / 'j.json'))
    j.watch(key(1.0, 5), {'t_fed': 0.0, 't_acked': 1.0})
    j.answer(key(2.0, 6))
    again = Journal(str(tmp_path / 'a' / 'j.json'))
    assert again.was_answered(key(2.0, 6)) and not again.was_answered(key(1.0, 5))
    assert again.inherited(key(1.0, 5))['t_acked'] == 1.0
    # the same id sent 1 ms later: the same hit from a second simulator; 7 s later another
    assert again.was_answered(key(2.0, 6 + 10**6))
    assert not again.was_answered(key(2.0, 6 + 7 * 10**9))
    (tmp_path / 'a_file').write_text('')         # its folder cannot be made
    bad = Journal(str(tmp_path / 'a_file' / 'sub' / 'j.json'))
    bad.answer(key(1.0, 1))
    assert bad.error and 'unwritable' in bad.error and bad.was_answered(key(1.0, 1))
