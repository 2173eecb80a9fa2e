"""The recorder's engine (caster_bench.bag.recorder) in this process, without its node.

Its settings are checked (one reason naming the value and the limit), its choice of topics
and QoS follows rosbag2, and a Recorder on a plain rclpy node of this process records a
real DDS stream: every sample in the bag, read back with rosbags, and the loss totals in
metadata.yaml say so; a gap in the stream is counted once and told the same way in every
report.
"""

from __future__ import annotations

import json
import threading
import time

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from caster_bench.bag import metadata as md
from caster_bench.bag.recorder import (ConfigError, LossTotals, RecordedTopic, Recorder,
                                       RecorderConfig, IMU_TYPE)
from tests.bag._helpers import imu_stamps_ns, make_imu, wait_until


def test_config_refuses_bad_values_naming_them(tmp_path):
    cases = [
        (dict(compression='gzip'), "compression='gzip' must be one of zstd, lz4, none"),
        (dict(max_bag_size=1000), 'max_bag_size=1000 bytes must be 0 or >= 65536'),
        (dict(bag_name='a/b'), "bag_name='a/b' must be a plain directory name"),
        (dict(output_dir=str(tmp_path / 'missing')), 'does not exist'),
    ]
    for kw, why in cases:
        kw.setdefault('output_dir', str(tmp_path))
        with pytest.raises(ConfigError) as exc:
            RecorderConfig(**kw).checked()
        assert why in str(exc.value)


def test_config_resolves_names_and_topics(tmp_path):
    c = RecorderConfig(output_dir=str(tmp_path), topics=frozenset({'a', '/b', ''})).checked()
    assert c.topics == {'/a', '/b'}
    assert c.bag_name.startswith('rosbag2_')
    assert c.wanted('/a') and not c.wanted('/c')
    every = RecorderConfig(output_dir=str(tmp_path)).checked()
    assert every.wanted('/caster/imu') and not every.wanted('/_hidden/x')
    hidden = RecorderConfig(output_dir=str(tmp_path), include_hidden_topics=True).checked()
    assert hidden.wanted('/_hidden/x')


def test_reader_qos_is_the_weakest_offered():
    rel_latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
    best_volatile = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                               durability=DurabilityPolicy.VOLATILE)
    c = RecorderConfig(queue_depth=7)
    q = c.reader_qos([rel_latched])
    assert (q.depth, q.reliability, q.durability) == (
        7, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
    q = c.reader_qos([rel_latched, best_volatile])
    assert (q.reliability, q.durability) == (ReliabilityPolicy.BEST_EFFORT,
                                             DurabilityPolicy.VOLATILE)


def test_totals_of_a_gap_are_told_the_same_in_every_report():
    imu = RecordedTopic('/caster/imu', IMU_TYPE, None, 0, None)
    # samples 1..10 and 16..20 of one publisher: 5 missing in a gap, stamps 1 ms apart
    seqs = list(range(1, 11)) + list(range(16, 21))
    imu.runs.feed(seqs, [s * 1_000_000 for s in seqs], [s * 1_000_000 for s in seqs])
    other = RecordedTopic('/x', 'std_msgs/msg/String', None, 1, None)
    other.runs.feed([3, 4], [0, 0], [1, 2])    # two published before the first taken
    t = LossTotals.of([imu, other])
    assert t.received == 17
    assert t.imu_so_far == 5
    assert t.other_missing == 2
    assert not t.imu_complete
    data = t.custom_data('mcap_recorder', None)
    assert json.loads(data['caster_bench.received']) == {'/caster/imu': 15, '/x': 2}
    assert data['caster_bench.imu_loss'] == t.imu_text
    assert int(data['caster_bench.lost_by_sequence']) == t.imu_missing + 2
    assert 'caster_bench.error' not in data
    assert t.imu_text in t.finish_message('/bag')
    assert '17 messages on 2 topics' in t.finish_message('/bag')
    assert LossTotals.of([]).imu_text == 'no Imu topic recorded'


@pytest.fixture
def node(ros_domain_id):
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    n = rclpy.create_node('recorder_engine_test', context=ctx)
    yield n
    n.destroy_node()
    rclpy.try_shutdown(context=ctx)


def test_records_a_stream_on_real_dds(node, tmp_path):
    from sensor_msgs.msg import Imu
    pub = node.create_publisher(Imu, '/engine_test/imu', 1000)
    rec = Recorder(node, RecorderConfig(output_dir=str(tmp_path), bag_name='b',
                                        topics=frozenset({'/engine_test/imu'}),
                                        queue_depth=1000, flush_period=0.05), 'test_rec')
    with pytest.raises(ConfigError):     # a bag is never overwritten
        Recorder(node, RecorderConfig(output_dir=str(tmp_path), bag_name='b'), 'again')
    rec.start()
    stop = threading.Event()

    def poll():
        while not stop.is_set():
            rec.discover()
            time.sleep(0.05)

    poller = threading.Thread(target=poll, daemon=True)
    poller.start()
    try:
        assert wait_until(lambda: pub.get_subscription_count() >= 1, 15.0)
        for i in range(500):
            pub.publish(make_imu(i))
            if i % 50 == 49:
                time.sleep(0.01)
        assert wait_until(lambda: rec.totals.received >= 500, 15.0), rec.totals
    finally:
        stop.set()
        poller.join(timeout=5.0)
    assert rec.finish() == 0
    assert rec.error is None
    stamps = imu_stamps_ns(tmp_path / 'b', '/engine_test/imu')
    assert stamps == [i * 1_000_000 for i in range(500)]
    custom = md.read(str(tmp_path / 'b'))['custom_data']
    assert custom['caster_bench.recorder'] == 'test_rec'
    assert json.loads(custom['caster_bench.received']) == {'/engine_test/imu': 500}
    assert custom['caster_bench.imu_missing'] == '0'
    assert custom['caster_bench.imu_loss'] == rec.totals.imu_text
