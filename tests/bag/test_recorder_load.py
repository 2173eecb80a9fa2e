"""Load: an Imu stream at 10 kHz, ten times the bench's rate, for three seconds.

Whatever the recorder loses must be reported, never silent: the test knows every stamp it
published (and never publishes a block of 100, which is no loss), counts what is in the
bag, and checks that the recorder's own loss counts (sequence numbers; metadata.yaml,
/diagnostics, log) account for every published sample missing from the bag. The bag is
also split by duration on the way (max_bag_duration 1 s) and read back as one.
"""

from __future__ import annotations

import json
import os
import signal
import time

import numpy as np
import pytest

from caster_bench.bag import metadata as md
from tests.bag._helpers import custom_loss, imu_stamps_ns, make_imu, paced, wait_until

RATE = 10_000.0
N = 30_000
SKIP = range(12_000, 12_100)      # never published: a gap the recorder must see


@pytest.mark.parametrize('queue_depth', [5000, 1], ids=['default_queue', 'queue_of_1'])
def test_load_losses_are_counted_and_reported(queue_depth, ros_node, start_recorder, tmp_path):
    """queue_of_1: a recorder whose subscriptions keep one message loses for sure."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu

    statuses = []
    diag_sub = ros_node.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda m: statuses.extend(s for s in m.status if s.name == 'mcap_recorder'), 50)
    rec = start_recorder(f'output_dir:={tmp_path}', 'bag_name:=load', 'max_bag_duration:=1.0',
                         'diagnostics_period:=0.25', f'queue_depth:={queue_depth}')
    assert rec.wait_for('recording to', 30), rec.output
    pub = ros_node.create_publisher(Imu, '/caster/imu', QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    try:
        assert wait_until(lambda: pub.get_subscription_count() >= 1, 20), rec.output
        t0 = time.perf_counter()
        published = 0
        for i in paced(N, RATE):
            if i in SKIP:
                continue
            pub.publish(make_imu(i, period_s=1e-4))
            published += 1
        wall = time.perf_counter() - t0
        time.sleep(1.0)       # let the diagnostics of the end arrive
        # SIGTERM finishes the bag as SIGINT does
        assert rec.stop(signal.SIGTERM if queue_depth == 1 else signal.SIGINT) == 0, rec.output
    finally:
        ros_node.destroy_publisher(pub)
        ros_node.destroy_subscription(diag_sub)

    bag = tmp_path / 'load'
    meta = md.read(str(bag))
    assert meta['custom_data']['caster_bench.status'] == 'finished'
    files = meta['relative_file_paths']
    assert len(files) >= 2 and sorted(os.listdir(bag)) == sorted(files + ['metadata.yaml'])
    stamps = np.array(imu_stamps_ns(bag)) // 100_000          # back to the publish index
    assert np.all(np.diff(stamps) > 0), 'duplicated or reordered samples'
    first, last = int(stamps[0]), int(stamps[-1])
    in_span = last - first + 1 - stamps.size                   # missing inside the span
    skipped = len([i for i in SKIP if first < i < last])
    loss = custom_loss(bag)['/caster/imu']
    print(f'\nload (queue_depth {queue_depth}): {published} Imu published at '
          f'{published / wall:.0f}/s; {stamps.size} in the bag ({len(files)} files); missing '
          f'inside the recorded span: {in_span} ({skipped} never published on purpose); '
          f'before the first: {first}, after the last: {N - 1 - last}; recorder reports: '
          f"{loss['at_start']} before the first, {loss['in_gaps']} in gaps")
    assert skipped == len(SKIP) or queue_depth == 1
    # every sample published and missing inside the span is reported, exactly; those never
    # published (the skipped block) are not losses: the sequence numbers go on
    assert loss['in_gaps'] == in_span - skipped
    assert loss['at_start'] == first - len([i for i in SKIP if i < first])
    assert int(meta['custom_data']['caster_bench.imu_missing']) == \
        loss['at_start'] + loss['in_gaps']
    if queue_depth == 1:
        assert in_span > skipped, 'a queue of 1 at 10 kHz lost nothing?'
        warn = [s for s in statuses if s.level in (1, b'\x01') and 'LOST' in s.message]
        assert warn, [s.message for s in statuses]
        values = {kv.key: kv.value for kv in warn[-1].values}
        assert int(values['missing /caster/imu']) > 0
        assert 'messages missing (sequence numbers' in rec.output
        return
    # nothing is lost unseen at the ends either (subscribed before the first, drained at SIGINT)
    assert first == 0 and last == N - 1
    assert stamps.size + in_span == N
    in_meta = {t['topic_metadata']['name']: t['message_count']
               for t in meta['topics_with_message_count']}
    assert in_meta['/caster/imu'] == stamps.size == loss['received']
    # ... and said on /diagnostics and in the log
    ok = [s for s in statuses if 'no Imu sample missing' in s.message]
    assert (loss['in_gaps'] == 0) == (len(ok) == len(statuses)), [s.message for s in statuses]
    assert 'bag finished' in rec.output and 'Imu: /caster/imu: ' in rec.output
    assert json.loads(meta['custom_data']['caster_bench.received'])['/caster/imu'] == stamps.size
