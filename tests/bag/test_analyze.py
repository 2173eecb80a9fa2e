"""`caster-bench analyze` on bags written without DDS: the detector's engine replayed.

A session is fed to a live detector engine (tests.detection._bench) and written as a bag
(the project's writer): its Imu, states, clocks, acks and the verdicts the engine gave.
`analyze` replays the engine over the bag and must give the same verdicts, per simulator
run; a verdict that differs is a disagreement (exit 1), a bag that lacks samples the
detector had is said, not counted as one.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_typestore

from caster_bench.analysis.hits import analyze_bag
from caster_bench.bag.writer import BagWriter
from caster_sim.ros.cdr import imu_stamp_accel
from caster_sim.ros.contract import OUTCOME_SHIMMY
from tests.bag._helpers import make_imu, run_cli, session_bag
from tests.detection._bench import BASE, Bench, times

TS = get_typestore(Stores.ROS2_JAZZY)


@pytest.mark.parametrize('frame', ['', 'a', 'swivel_link', 'x' * 8, 'y' * 13])
def test_imu_fast_path_matches_typestore(frame):
    m = make_imu(123456, ay=-3.25)
    m.header.frame_id = frame
    data = serialize_message(m)
    ref = TS.deserialize_cdr(data, 'sensor_msgs/msg/Imu')
    t, ay = imu_stamp_accel(data)
    assert t == pytest.approx(ref.header.stamp.sec + ref.header.stamp.nanosec * 1e-9)
    assert ay == ref.linear_acceleration.y == -3.25


def two_runs() -> Bench:
    """Return a session: two hits on run 1 (shimmy, decayed), a restart, one on run 2.

    Run 1 rolls at 0.6 m/s, run 2 at 2.5 m/s; the second simulator's times begin at 0 again.
    """
    b = Bench()
    t1 = times(0.0, 3.0)
    a1 = np.where((t1 > 2.0) & (t1 < 2.3), 0.0, 5.0 * np.sin(2 * np.pi * 20 * t1))
    a1[t1 >= 2.3] = 0.0
    for lo in range(0, t1.size, 100):
        sl = slice(lo, lo + 100)
        b.states(times(t1[lo], t1[lo] + 0.1, 0.01), 0.6)
        b.feed(t1[sl], a1[sl])
        b.clock(float(t1[sl][-1]))
        if lo == 400:
            b.ack(0.6, 1.0)
        if lo == 2000:
            b.ack(2.2, 2.0)
    b.base[2] = BASE + 10.0
    t2 = times(0.0, 2.0)
    for lo in range(0, t2.size, 100):
        sl = slice(lo, lo + 100)
        b.states(times(t2[lo], t2[lo] + 0.1, 0.01), 2.5, sim=2)
        b.feed(t2[sl], sim=2)
        b.clock(float(t2[sl][-1]), sim=2)
        if lo == 300:
            b.ack(0.6, 3.0, sim=2)                # the same time as run 1's first hit
    assert [v.outcome for v in b.verdicts] == [OUTCOME_SHIMMY, 0, OUTCOME_SHIMMY]
    return b


def test_each_hit_is_replayed_on_its_run_and_every_field_agrees(tmp_path):
    b = two_runs()
    session_bag(tmp_path / 'two', b)
    rec, hits = analyze_bag(str(tmp_path / 'two'))
    assert [r.index for r in rec.runs] == [1, 2]
    assert [(h.run, h.t_hit_s, h.agree) for h in hits] == [(1, 0.6, True), (1, 2.2, True),
                                                           (2, 0.6, True)]
    assert [h.roller_speed_mps for h in hits] == [0.6, 0.6, 2.5]
    assert hits[2].recomputed_shimmy is True and hits[2].detector_shimmy is True
    r = run_cli('analyze', str(tmp_path / 'two'))
    assert r.returncode == 0, r.stdout + r.stderr
    assert 'hit 3 (run 2): t=0.6000 s' in r.stdout and 'DISAGREE' not in r.stdout
    assert '3 hit(s), 5000 Imu samples in 2 simulator run(s)' in r.stdout


def test_a_verdict_the_engine_does_not_give_is_a_disagreement(tmp_path):
    b = two_runs()
    wrong = list(b.verdicts)
    wrong[2] = dataclasses.replace(wrong[2], amplitude=wrong[2].amplitude * 1.01)
    session_bag(tmp_path / 'bad', b, verdicts=wrong)
    r = run_cli('analyze', str(tmp_path / 'bad'), '--json')
    assert r.returncode == 1, r.stderr
    assert 'DISAGREEMENT at hit 3 (run 2, t=0.6000 s)' in r.stderr
    rows = [json.loads(line) for line in r.stdout.splitlines()]
    assert [h['agree'] for h in rows] == [True, True, False]
    assert rows[2]['differences'][0].startswith('amplitude: recorded')


def test_samples_the_bag_lacks_are_said_and_are_no_disagreement(tmp_path):
    b = two_runs()
    gone = {int(round(t * 1e9)) for t in times(0.9, 0.95)}   # in hits 1 and 3's windows
    session_bag(tmp_path / 'holes', b, drop_imu=gone)
    r = run_cli('analyze', str(tmp_path / 'holes'), '--json')
    assert r.returncode == 0, r.stderr
    rows = [json.loads(line) for line in r.stdout.splitlines()]
    assert [h['agree'] for h in rows] == [None, True, None]
    assert all('the bag misses samples of the window the other has (detector: 0 missing, '
               'bag: 50)' in rows[i]['notes'] for i in (0, 2))
    assert rows[0]['recomputed_outcome'] == 'not judged: Imu samples missing in the window'


def test_a_bag_that_begins_after_the_hit_is_not_judged_decayed(tmp_path):
    b = Bench()
    b.ack(0.5, 1.0, sent=BASE + 0.45)
    b.feed(times(0.6, 2.0), a=np.zeros(1400))    # flat, and only from after the hit
    session_bag(tmp_path / 'late', b, verdicts=[])
    _, (h,) = analyze_bag(str(tmp_path / 'late'))
    assert h.recomputed_outcome == 'not judged: no Imu samples at the hit', h
    assert h.recomputed_shimmy is None and h.agree is None


def test_the_criterion_is_the_detectors_own_unless_given(tmp_path):
    b = Bench(duration=0.3)
    t = times(0.0, 1.0)
    b.feed(t[:100])
    b.ack(0.2, 1.0)
    b.feed(t[100:])
    session_bag(tmp_path / 'short', b, params=(1.0, 0.3, 0.05))
    _, (h,) = analyze_bag(str(tmp_path / 'short'))
    assert h.agree and h.duration_s == 0.3 and h.recomputed_verdict_time_s == pytest.approx(0.5)
    r = run_cli('analyze', str(tmp_path / 'short'), '--duration', '0.6')
    assert r.returncode == 0 and 'not compared' in r.stdout, r.stdout
    r = run_cli('analyze', str(tmp_path / 'short'), '--threshold', '-1')
    assert r.returncode == 2 and 'threshold' in r.stderr
    r = run_cli('analyze', str(tmp_path / 'nothing'))
    assert r.returncode == 2


def acked_bag(path, acks, clock_at=None, skip=()):
    """Write a bag of 1 kHz Imu with sequence numbers and announced hits at t=1 s and t=5 s.

    A sample index i has sequence i + 1; the simulator's acknowledgements ``acks`` (status
    per hit, None: no ack topic) and /clock up to ``clock_at`` [s].
    """
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray
    w = BagWriter(str(path))
    ti = w.add_topic('/caster/imu', 'sensor_msgs/msg/Imu')
    th = w.add_topic('/pendulum/hit', 'std_msgs/msg/Float64MultiArray')
    ta = w.add_topic('/caster_sim/hit_ack', 'std_msgs/msg/Float64MultiArray') \
        if acks is not None else None
    tc = w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    t0 = 1_800_000_000_000_000_000
    n = 8000
    for i in range(n):
        log = t0 + i * 1_000_000
        if i not in skip:
            w.write(ti, log, serialize_message(make_imu(i)), log, i + 1)
        for k, t_hit in enumerate((1.0, 5.0)):
            if i == int(t_hit * 1000) - 100:
                w.write(th, log, serialize_message(Float64MultiArray(
                    data=[t_hit, 0.01, 20.0, 100.0 + k])), log)
                if ta is not None:
                    status = acks[k]
                    applied = t_hit if status in (0, 1) else math.nan
                    w.write(ta, log, serialize_message(Float64MultiArray(
                        data=[100.0 + k, status, applied, 0.01, 20.0, t_hit])), log)
        if i % 10 == 9 and clock_at is not None and i * 1e-3 <= clock_at:
            c = Clock()
            ns = int(round(i * 1e6))
            c.clock.sec, c.clock.nanosec = ns // 10**9, ns % 10**9
            w.write(tc, log, serialize_message(c), log)
    w.close()


def test_only_hits_the_simulator_applied_are_analysed(tmp_path):
    acked_bag(tmp_path / 'b', acks=[0, 3], clock_at=8.0)
    r = run_cli('analyze', str(tmp_path / 'b'), '--json')
    hits = [json.loads(line) for line in r.stdout.splitlines()]
    assert [h['t_hit_s'] for h in hits] == [1.0]
    assert ('not analysed: hit 101 requested at t=5.000000 s was not applied '
            '(status 3: duration out of range)') in r.stderr
    assert 'Imu samples: 0 lost (counted by sequence numbers)' in r.stderr
    # no detector recorded: the engine's own verdict, a flat record decays
    assert hits[0]['recomputed_outcome'] == 'decayed' and hits[0]['agree'] is None


def test_without_acks_the_announced_hits_are_used_and_that_is_said(tmp_path):
    acked_bag(tmp_path / 'b', acks=None)
    r = run_cli('analyze', str(tmp_path / 'b'))
    assert 'hit 1 (run 1): t=1.0000 s' in r.stdout and 'hit 2 (run 1): t=5.0000 s' in r.stdout
    assert 'no /caster_sim/hit_ack in the bag' in r.stdout
    # no /clock after the last sample: the end is unknown, never "0 lost"
    assert 'end unknown' in r.stdout and '0 lost' not in r.stdout


def test_loss_line_counts_start_gaps_and_tail(tmp_path):
    skip = set(range(0, 40)) | {3000, 3001} | set(range(7990, 8000))
    acked_bag(tmp_path / 'b', acks=[0, 1], clock_at=8.0, skip=skip)
    r = run_cli('analyze', str(tmp_path / 'b'))
    assert ('Imu samples: 52 lost (40 before the first received, 2 in 1 gap(s), 10 after '
            'the last received; counted by sequence numbers)') in r.stdout, r.stdout
