"""The analysis on bags written without DDS: CDR fast path, disagreement, missing data."""

from __future__ import annotations

import json
import math

import pytest
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_typestore

from caster_bench.analysis.hits import analyze_bag, imu_stamp_accel
from caster_bench.bag.writer import BagWriter
from tests.bag._helpers import make_imu, one_hit_bag, run_cli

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


def synthetic_bag(path, verdict: bool | None, n=12500, with_speed=True):
    """1 kHz Imu, a sustained 20 Hz 1.5 m/s^2 sine after a hit at t=1 s."""
    from std_msgs.msg import Bool

    def ay(t):
        return 1.5 * math.sin(2 * math.pi * 20.0 * (t - 1.0)) if t >= 1.0 else 0.0
    one_hit_bag(path, n, 500_000,                # recorded at a real-time factor of 2
                ('/shimmy/detected', 'std_msgs/msg/Bool'),
                {} if verdict is None else {11100: Bool(data=verdict)}, ay=ay,
                with_speed=with_speed)


def test_agreement_and_values(tmp_path):
    synthetic_bag(tmp_path / 'ok', verdict=True)
    rec, hits = analyze_bag(str(tmp_path / 'ok'))
    (h,) = hits
    assert h.detector_shimmy is True and h.detector_source == '/shimmy/detected'
    assert h.recomputed_shimmy is True and h.agree is True
    assert h.roller_speed_mps == 2.5
    assert h.amplitude_mps2 == pytest.approx(1.5, rel=0.01)
    assert h.frequency_hz == pytest.approx(20.0, rel=0.002)
    assert rec.log_to_sim(rec.sim_to_log(5.0)) == pytest.approx(5.0)


def test_disagreement_is_loud(tmp_path):
    synthetic_bag(tmp_path / 'bad', verdict=False)     # the detector got it wrong
    r = run_cli('analyze', str(tmp_path / 'bad'), '--json')
    assert r.returncode == 1
    assert 'DISAGREEMENT at hit 1' in r.stderr
    (h,) = [json.loads(line) for line in r.stdout.splitlines()]
    assert h['agree'] is False and h['detector_shimmy'] is False and h['recomputed_shimmy']


def test_missing_verdict_and_short_record(tmp_path):
    synthetic_bag(tmp_path / 'short', verdict=None, n=6000, with_speed=False)
    r = run_cli('analyze', str(tmp_path / 'short'))
    assert r.returncode == 0, r.stderr
    assert 'no detector verdict' in r.stdout and "ends before the criterion's verdict" in r.stdout
    assert 'no roller speed' in r.stdout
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
            '(status 3: duration out of range)') \
        in r.stderr
    assert 'Imu samples: 0 lost (counted by sequence numbers)' in r.stderr


def test_without_acks_the_announced_hits_are_used_and_that_is_said(tmp_path):
    acked_bag(tmp_path / 'b', acks=None)
    r = run_cli('analyze', str(tmp_path / 'b'))
    assert 'hit 1: t=1.0000 s' in r.stdout and 'hit 2: t=5.0000 s' in r.stdout
    assert 'no /caster_sim/hit_ack in the bag' in r.stdout
    # no /clock after the last sample: completeness unknown, never "0 lost"
    assert 'completeness unknown' in r.stdout and '0 lost' not in r.stdout


def test_loss_line_counts_start_gaps_and_tail(tmp_path):
    skip = set(range(0, 40)) | {3000, 3001} | set(range(7990, 8000))
    acked_bag(tmp_path / 'b', acks=[0, 1], clock_at=8.0, skip=skip)
    r = run_cli('analyze', str(tmp_path / 'b'))
    assert ('Imu samples: 52 lost (40 before the first received, 2 in 1 gap(s), 10 after '
            'the last received; counted by sequence numbers)') in r.stdout, r.stdout
