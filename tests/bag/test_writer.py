"""The bag writer, reader and recovery without DDS: files read back by independent readers."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import NonSeekingReader, make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from caster_bench.bag import metadata as md
from caster_bench.bag.reader import Bag, mcap_files
from caster_bench.bag.writer import BagExistsError, BagWriteError, BagWriter

from tests.bag._helpers import child_env, run_cli, write_bag

TS = get_typestore(Stores.ROS2_JAZZY)


def read_with_rosbags(path):
    counts = {}
    with AnyReader([Path(path)], default_typestore=TS) as r:
        for c, _t, raw in r.messages():
            msg = r.deserialize(raw, c.msgtype)
            counts[c.topic] = counts.get(c.topic, 0) + 1
            if c.topic == '/caster/imu':
                assert msg.header.frame_id == 'swivel_link'
        conns = {c.topic: c for c in r.connections}
    return counts, conns


def test_bag_reads_back_with_rosbags_and_mcap_crc(tmp_path):
    bag = tmp_path / 'b'
    written = write_bag(bag)
    meta = md.read(str(bag))
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['ros_distro'] == 'jazzy'
    assert meta['relative_file_paths'] == ['b_0.mcap']
    assert meta['custom_data']['caster_bench.status'] == 'finished'
    in_meta = {t['topic_metadata']['name']: t['message_count']
               for t in meta['topics_with_message_count']}
    assert in_meta == written
    assert meta['message_count'] == sum(written.values()) == meta['files'][0]['message_count']
    counts, conns = read_with_rosbags(bag)
    assert counts == written
    assert conns['/shimmy/detected'].ext.offered_qos_profiles[0].durability.name == \
        'TRANSIENT_LOCAL'
    # mcap's own reader, every CRC (chunks, data section, summary) checked
    with open(bag / 'b_0.mcap', 'rb') as f:
        n = sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages(
            log_time_order=False))
    assert n == sum(written.values())
    with open(bag / 'b_0.mcap', 'rb') as f:
        r = make_reader(f, validate_crcs=True)
        assert r.get_header().profile == 'ros2'
        summary = r.get_summary()
        for ch in summary.channels.values():
            assert ch.message_encoding == 'cdr'
            assert set(ch.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
            assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
            assert yaml.safe_load(ch.metadata['offered_qos_profiles'])[0]['reliability'] == \
                'reliable'
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        recs = [m for m in r.iter_metadata() if m.name == 'rosbag2']
        assert len(recs) == 1
        inner = yaml.safe_load(recs[0].metadata['serialized_metadata'])
        assert inner['version'] == 9


def test_split_by_duration(tmp_path):
    bag = tmp_path / 'split'
    written = write_bag(bag, n_imu=3500, max_duration_ns=1_000_000_000)
    files = mcap_files(str(bag))
    # the split is checked at every flush (here every 0.2 s of log time): files of 1.2 s
    assert [os.path.basename(f) for f in files] == [f'split_{i}.mcap' for i in range(3)]
    meta = md.read(str(bag))
    assert meta['relative_file_paths'] == [os.path.basename(f) for f in files]
    assert sum(f['message_count'] for f in meta['files']) == sum(written.values())
    assert all(f['duration']['nanoseconds'] < 1_300_000_000 for f in meta['files'])
    counts, _ = read_with_rosbags(bag)
    assert counts == written


def test_existing_bag_is_never_overwritten(tmp_path):
    bag = tmp_path / 'b'
    bag.mkdir()
    (bag / 'precious.txt').write_text('keep me')
    with pytest.raises(BagExistsError, match='already exists'):
        BagWriter(str(bag))
    assert os.listdir(bag) == ['precious.txt']
    with pytest.raises(BagWriteError, match='does not exist'):
        BagWriter(str(tmp_path / 'no' / 'such' / 'b'))


FULL_DISK = textwrap.dedent('''
    import resource, sys
    sys.path[:0] = {paths!r}
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu
    from caster_bench.bag.writer import BagWriter, BagWriteError
    resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))   # 'disk full' at 200 kB
    w = BagWriter({bag!r}, chunk_size=8192, compression='none')
    t = w.add_topic('/caster/imu', 'sensor_msgs/msg/Imu', [])
    m = Imu()
    m.header.frame_id = 'swivel_link'
    i = 0
    try:
        while True:
            m.header.stamp.sec, m.header.stamp.nanosec = i // 1000, (i % 1000) * 1000000
            m.linear_acceleration.y = 0.001 * i
            w.write(t, 1_000_000 * (i + 1), serialize_message(m), 1_000_000 * (i + 1), i)
            i += 1
            if i % 100 == 0:
                w.flush()
                if i % 300 == 0:
                    w.checkpoint()
    except BagWriteError as exc:
        print('FAILED', i, exc)
''')


def test_full_disk_keeps_what_was_recorded(tmp_path):
    """A write that fails (file size limit standing in for a full disk) is a clear error.

    What was flushed before stays readable and recoverable.
    """
    bag = tmp_path / 'full_disk'
    code = FULL_DISK.format(paths=list(sys.path), bag=str(bag))
    r = subprocess.run([sys.executable, '-c', code], env=child_env(), capture_output=True,
                       text=True, timeout=60)
    assert 'FAILED' in r.stdout, r.stdout + r.stderr
    assert 'File too large' in r.stdout and 'caster-bench recover' in r.stdout
    meta = md.read(str(bag))
    assert meta['custom_data']['caster_bench.status'] == 'failed'
    assert 'File too large' in meta['custom_data']['caster_bench.error']
    flushed = meta['message_count']
    assert flushed > 0 and flushed % 100 == 0
    size = os.path.getsize(bag / 'full_disk_0.mcap')
    assert size <= 200_000
    # readable as it is, by a streaming reader, without any error: cut at a flush boundary
    b = Bag(str(bag))
    n = sum(1 for _ in b.messages())
    assert n == flushed
    out = tmp_path / 'recovered'
    rep = run_cli('recover', str(bag), '-o', str(out))
    assert rep.returncode == 0, rep.stdout + rep.stderr
    counts, _ = read_with_rosbags(out)
    assert counts == {'/caster/imu': flushed}
    stamps = []
    with AnyReader([out], default_typestore=TS) as rd:
        for c, _t, raw in rd.messages():
            stamps.append(rd.deserialize(raw, c.msgtype).linear_acceleration.y)
    assert np.allclose(np.diff(stamps), 0.001)
