"""The recorder process on real DDS: a synthetic bench run recorded and read back.

The test process plays the bench: an Imu stream of known content (1 kHz in simulated
time, published at 4 kHz wall clock, i.e. a real-time factor of 4, above the product's
target of 3), two pendulum hits, roller speed, the detector's Bool verdicts (transient
local, the first one published before the recorder starts) and its diagnostics, plus a
topic that only appears half-way through. The recorded bag is then read back with
rosbags and mcap's CRC-checking reader, compared with what was published, and analysed
with `caster-bench analyze`.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import NonSeekingReader, make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from caster_bench.bag import metadata as md
from caster_sim.ros.contract import IMU_QOS
from tests.bag._helpers import (Recorder, assert_matches_typestore, child_env, custom_loss,
                                imu_stamps_ns, make_imu, paced, run_cli, wait_until)

TS = get_typestore(Stores.ROS2_JAZZY)
N_IMU = 15000            # 15 s of simulated time at 1 kHz
RATE_WALL = 4000.0       # published at 4 kHz: real-time factor 4
HITS = (1.0, 13.0)       # t_start of the two hits [s, simulated]
SPEED = 1.5

# A topic that appears while the recording runs, from a node of its own whose participant
# is there before the Imu stream starts. Its start disturbs the delivery between the other
# participants now and then, and Fast DDS repairs a reliable stream only from what the
# writer still keeps, on the writer's heartbeat: piggy-backed once its history is full, else
# every 3 s. The stream is therefore published with the simulator's own QoS (the contract's
# IMU_QOS: 10,000 samples kept, 2.5 s at this rate); with a writer that kept 1000 samples
# (0.25 s) the recorder lost 2 to 529 samples in 3 runs of 53, and said so. The load
# test covers losses.
LATE_PUBLISHER = '''
import sys, time, rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node('late_node')
print('ready', flush=True)
sys.stdin.readline()             # the test says when
pub = node.create_publisher(String, '/late/topic', 10)
end = time.monotonic() + 20
while pub.get_subscription_count() < 1 and time.monotonic() < end:
    time.sleep(0.01)
for i in range(20):
    pub.publish(String(data=f'late {i}'))
    time.sleep(0.01)
time.sleep(0.5)
print('published', i + 1, flush=True)
'''


def lateral(t: float) -> float:
    """Hit 1: a sustained 25 Hz, 2 m/s^2 sine (shimmy); hit 2: 18 Hz decaying at 2 /s."""
    if HITS[0] <= t < 12.5:
        return 2.0 * math.sin(2 * math.pi * 25.0 * (t - HITS[0]))
    if t >= HITS[1]:
        return 3.0 * math.exp(-2.0 * (t - HITS[1])) * math.sin(2 * math.pi * 18.0 * (t - HITS[1]))
    return 0.0


def detector_status(state, t_hit, t_verdict):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    st = DiagnosticStatus(name='shimmy_detector', level=DiagnosticStatus.OK, message=state)
    st.values = [KeyValue(key=k, value=str(v)) for k, v in (
        ('state', state), ('t_hit_s', t_hit), ('verdict_time_s', t_verdict),
        ('amplitude_mps2', 1.0), ('frequency_hz', 20.0), ('roller_speed_mps', SPEED))]
    return DiagnosticArray(status=[st])


def verdict_record(shimmy, t_hit, t_verdict):
    """Return the detector's machine verdict (caster_sim.ros.contract layout) analyze reads.

    Of a detector that does not say where its view began (t_fed nan): analyze compares
    the outcome only.
    """
    from caster_sim.ros.contract import Verdict, encode_verdict
    return encode_verdict(Verdict(hit_id=HITS.index(t_hit), t_hit=t_hit, t_verdict=t_verdict,
                                  outcome=int(shimmy), amplitude=1.0, frequency=20.0,
                                  roller_speed=SPEED, imu_lost=0))


@pytest.fixture(scope='module')
def run(ros_node, tmp_path_factory):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Bool, Float64MultiArray

    out = tmp_path_factory.mktemp('rec')
    node = ros_node
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    verdict_pub = node.create_publisher(Bool, '/shimmy/detected', latched)
    verdict_pub.publish(Bool(data=False))    # before the recorder exists: transient local
    rec = Recorder(f'output_dir:={out}', 'bag_name:=run')
    try:
        assert rec.wait_for('recording to', 30), rec.output
        imu_pub = node.create_publisher(Imu, '/caster/imu', IMU_QOS)   # as the simulator
        hit_pub = node.create_publisher(Float64MultiArray, '/pendulum/hit', 10)
        speed_pub = node.create_publisher(JointState, '/caster/state', 10)
        diag_pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        record_pub = node.create_publisher(Float64MultiArray, '/shimmy/verdict', latched)
        for p in (imu_pub, hit_pub, speed_pub, diag_pub, verdict_pub, record_pub):
            assert wait_until(lambda p=p: p.get_subscription_count() >= 1, 20), \
                f'recorder did not subscribe {p.topic_name}\n{rec.output}'
        sent = {'/caster/imu': 0, '/pendulum/hit': 0, '/caster/state': 0,
                '/shimmy/detected': 1, '/diagnostics': 0, '/shimmy/verdict': 0,
                '/late/topic': 0}
        late = subprocess.Popen([sys.executable, '-c', LATE_PUBLISHER], env=child_env(),
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert late.stdout.readline().strip() == 'ready'
        time.sleep(1.0)   # its participant discovered before the stream starts
        t_wall0 = time.time_ns()
        for i in paced(N_IMU, RATE_WALL):
            t = i * 1e-3
            imu_pub.publish(make_imu(i, ay=lateral(t)))
            sent['/caster/imu'] += 1
            if i % 50 == 0:
                state = JointState(name=['theta', 'y_A', 'beta', 'x_A'], position=[0.0] * 4,
                                   velocity=[0.0, 0.0, 0.0, SPEED], effort=[0.0] * 4)
                state.header.stamp = make_imu(i).header.stamp
                speed_pub.publish(state)
                sent['/caster/state'] += 1
            for t_hit in HITS:
                if i == int(round((t_hit - 0.1) * 1000)):   # announced lead_time before
                    hit_pub.publish(Float64MultiArray(
                        data=[t_hit, 0.01, 20.0, float(HITS.index(t_hit))]))
                    sent['/pendulum/hit'] += 1
            if i == 11050:
                verdict_pub.publish(Bool(data=True))
                diag_pub.publish(detector_status('shimmy', HITS[0], 11.0))
                record_pub.publish(verdict_record(True, HITS[0], 11.0))
                sent['/shimmy/detected'] += 1
                sent['/diagnostics'] += 1
                sent['/shimmy/verdict'] += 1
            if i == 14000:
                verdict_pub.publish(Bool(data=False))
                diag_pub.publish(detector_status('decayed', HITS[1], 13.65))
                record_pub.publish(verdict_record(False, HITS[1], 13.65))
                sent['/shimmy/detected'] += 1
                sent['/diagnostics'] += 1
                sent['/shimmy/verdict'] += 1
            if i == 5000:   # a topic that appears while recording, from another node
                late.stdin.write('go\n')
                late.stdin.flush()
        t_wall1 = time.time_ns()
        late_out = late.communicate(timeout=30)[0]
        assert 'published 20' in late_out, late_out
        sent['/late/topic'] = 20
        time.sleep(0.3)
        rc = rec.stop(signal.SIGINT)
    finally:
        if rec.proc.poll() is None:
            rec.stop(signal.SIGKILL)
    for p in (imu_pub, hit_pub, speed_pub, diag_pub, verdict_pub, record_pub):
        node.destroy_publisher(p)
    return {'bag': out / 'run', 'rc': rc, 'sent': sent, 'rec': rec,
            'window': (t_wall0, t_wall1), 'out': out}


def rosbags_counts(bag):
    counts, mine = {}, 0
    with AnyReader([Path(bag)], default_typestore=TS) as r:
        for c, _t, raw in r.messages():
            msg = r.deserialize(raw, c.msgtype)      # every message deserializes
            counts[c.topic] = counts.get(c.topic, 0) + 1
            if c.topic == '/diagnostics':
                mine += sum(s.name == 'shimmy_detector' for s in msg.status)
    return counts, mine


def test_sigint_finishes_the_bag(run):
    assert run['rc'] == 0, run['rec'].output
    assert 'bag finished' in run['rec'].output
    bag = run['bag']
    assert sorted(os.listdir(bag)) == ['metadata.yaml', 'run_0.mcap']
    meta = md.read(str(bag))
    assert meta['version'] == 9 and meta['custom_data']['caster_bench.status'] == 'finished'


def test_counts_match_what_was_published_and_metadata(run):
    counts, detector_statuses = rosbags_counts(run['bag'])
    sent = run['sent']
    loss = custom_loss(run['bag'])
    # The Imu stream (published with the simulator's QoS) must be complete. A shallow
    # writer (depth 10 here) can lose a sample for good when the middleware drops one
    # (seen rarely, when a participant joins mid-stream): then the recorder must have said
    # so (sequence numbers).
    assert counts.get('/caster/imu') == sent['/caster/imu'], loss['/caster/imu']
    for topic, n in sent.items():
        if topic in ('/diagnostics', '/caster/imu'):
            continue
        lost = loss[topic]['lost_at_least']
        assert counts.get(topic, 0) + lost == n, f'{topic}: {counts.get(topic)} in the ' \
            f'bag + {lost} reported lost != {n} sent'
        assert lost <= max(1, n // 20), f'{topic}: {lost} of {n} lost'
    assert detector_statuses == sent['/diagnostics']
    assert sent['/late/topic'] == 20
    meta = md.read(str(run['bag']))
    in_meta = {t['topic_metadata']['name']: t['message_count']
               for t in meta['topics_with_message_count']}
    assert {k: v for k, v in in_meta.items() if v} == counts
    assert meta['message_count'] == sum(counts.values())
    # the recorder saw no Imu loss, and said so; without /clock it cannot vouch for the end
    imu = loss['/caster/imu']
    assert (imu['at_start'], imu['in_gaps'], imu['at_end'], imu['lost']) == (0, 0, None, None)
    assert meta['custom_data']['caster_bench.imu_missing'] == '0'
    assert 'no sample missing seen, end unknown' in meta['custom_data'][
        'caster_bench.imu_loss']
    # topics with several publishers at once (/diagnostics: the test's and the recorder's
    # own) are not in the exact total
    assert loss['/diagnostics']['publishers_seen'] >= 2
    assert str(sum(v['lost_at_least'] for v in loss.values() if v['publishers_seen'] <= 1)) \
        == meta['custom_data']['caster_bench.lost_by_sequence']
    stamps = np.array(imu_stamps_ns(run['bag']))
    assert np.array_equal(stamps, np.arange(N_IMU) * 1_000_000)


def test_mcap_layout_schemas_qos_and_times(run):
    path = run['bag'] / 'run_0.mcap'
    with open(path, 'rb') as f:   # every CRC checked (chunks, data section, summary)
        n = sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages(
            log_time_order=False))
    assert n == md.read(str(run['bag']))['message_count']
    t0, t1 = run['window']
    with open(path, 'rb') as f:
        r = make_reader(f, validate_crcs=True)
        assert r.get_header().profile == 'ros2'
        summary = r.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        for topic, ch in channels.items():
            sc = summary.schemas[ch.schema_id]
            assert sc.encoding == 'ros2msg' and ch.message_encoding == 'cdr'
            assert_matches_typestore(sc.data.decode(), sc.name, TS)
            assert ch.metadata['topic_type_hash'] == TS.hash_rihs01(sc.name), topic
            qos = yaml.safe_load(ch.metadata['offered_qos_profiles'])
            assert isinstance(qos, list) and qos, topic
        qos = yaml.safe_load(channels['/shimmy/detected'].metadata['offered_qos_profiles'])
        assert qos[0]['durability'] == 'transient_local' and qos[0]['reliability'] == 'reliable'
        qos = yaml.safe_load(channels['/caster/imu'].metadata['offered_qos_profiles'])
        assert qos[0]['durability'] == 'transient_local' and \
            qos[0]['reliability'] == 'reliable'
        imu_id = channels['/caster/imu'].id
        lags = []
        for _s, ch, m in r.iter_messages(topics=['/caster/imu']):
            assert t0 - 10**9 <= m.publish_time <= t1 + 10**9    # the sender's clock
            lags.append(m.log_time - m.publish_time)             # receive - send
        assert len(lags) == N_IMU
        assert min(lags) >= 0 and np.median(lags) < 50e6, (min(lags), np.median(lags))
        assert summary.statistics.channel_message_counts[imu_id] == N_IMU
    meta = md.read(str(run['bag']))
    for t in meta['topics_with_message_count']:
        tm = t['topic_metadata']
        assert tm['serialization_format'] == 'cdr'
        assert tm['type_description_hash'] == TS.hash_rihs01(tm['type'])
        assert isinstance(tm['offered_qos_profiles'], list)


def test_info_lists_topics_and_counts(run):
    r = run_cli('info', str(run['bag']))
    assert r.returncode == 0, r.stdout + r.stderr
    assert 'Topic: /caster/imu' in r.stdout and f'Count: {N_IMU} ' in r.stdout
    assert 'Type: sensor_msgs/msg/Imu' in r.stdout
    assert 'Storage id:        mcap' in r.stdout
    assert 'Imu in the bag:    /caster/imu: no sample missing seen, end unknown' in r.stdout
    assert 'Recorder said:     /caster/imu: no sample missing seen, end unknown' in r.stdout
    js = json.loads(run_cli('info', str(run['bag']), '--json').stdout)
    assert {t['name']: t['count'] for t in js['topics']}['/late/topic'] == 20
    assert not js['damage']
    bad = run_cli('info', str(run['out'] / 'nope'))
    assert bad.returncode == 2 and 'no such bag' in bad.stderr


def test_analyze_recovers_the_constructed_signal(run, tmp_path):
    r = run_cli('analyze', str(run['bag']), '--json', '--plot', str(tmp_path))
    assert r.returncode == 0, r.stdout + r.stderr
    hits = [json.loads(line) for line in r.stdout.splitlines()]
    assert [h['t_hit_s'] for h in hits] == list(HITS)
    h1, h2 = hits
    for h in hits:
        assert h['roller_speed_mps'] == pytest.approx(SPEED)
        assert h['agree'] is True and h['detector_source'] == '/shimmy/verdict'
        assert h['imu_missing'] == 0
    assert h1['detector_shimmy'] is True and h1['recomputed_shimmy'] is True
    assert h1['recomputed_verdict_time_s'] == pytest.approx(11.0, abs=2e-3)
    assert h1['amplitude_mps2'] == pytest.approx(2.0, rel=0.01)
    assert h1['frequency_hz'] == pytest.approx(25.0, rel=0.002)
    assert abs(h1['envelope_rate_per_s']) < 0.02
    assert h2['detector_shimmy'] is False and h2['recomputed_shimmy'] is False
    assert h2['frequency_hz'] == pytest.approx(18.0, rel=0.02)
    assert h2['envelope_rate_per_s'] == pytest.approx(-2.0, rel=0.1)
    assert h2['recomputed_verdict_time_s'] - HITS[1] == pytest.approx(0.65, abs=0.15)
    from caster_bench.outputs import MANIFEST   # which files of the folder are its own
    assert sorted(os.listdir(tmp_path)) == sorted([MANIFEST, 'hit_01.png', 'hit_02.png',
                                                   'spectrum.png'])
    assert all((tmp_path / f).stat().st_size > 10_000 for f in os.listdir(tmp_path)
               if f.endswith('.png'))
    text = run_cli('analyze', str(run['bag']))
    assert text.returncode == 0 and 'agree' in text.stdout and 'DISAGREE' not in text.stdout
