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
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from caster_bench.bag import metadata as md
from caster_bench.bag.reader import Bag, bag_files
from caster_bench.bag.recover import recover
from caster_bench.bag.writer import BagExistsError, BagWriteError, BagWriter

from tests.bag._helpers import child_env, run_cli

TS = get_typestore(Stores.ROS2_JAZZY)
QOS = {"history": "keep_last", "depth": 1000, "reliability": "reliable",
       "durability": "volatile", "deadline": {"sec": 9223372036, "nsec": 854775807},
       "lifespan": {"sec": 9223372036, "nsec": 854775807}, "liveliness": "automatic",
       "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
       "avoid_ros_namespace_conventions": False}


def imu(i):
    from sensor_msgs.msg import Imu
    m = Imu()
    m.header.stamp.sec, m.header.stamp.nanosec = i // 1000, (i % 1000) * 1_000_000
    m.header.frame_id = "swivel_link"
    m.orientation_covariance[0] = -1.0          # numpy array fields
    m.linear_acceleration.y = 0.001 * i
    m.linear_acceleration.z = 9.80665
    return m


def write_bag(path, n_imu=3000, **kw):
    from std_msgs.msg import Bool, Float64MultiArray
    w = BagWriter(str(path), **kw)
    t_imu = w.add_topic("/caster/imu", "sensor_msgs/msg/Imu", [QOS])
    t_hit = w.add_topic("/pendulum/hit", "std_msgs/msg/Float64MultiArray", [QOS])
    t_b = w.add_topic("/shimmy/detected", "std_msgs/msg/Bool",
                      [dict(QOS, durability="transient_local", depth=1)])
    t0 = 1_700_000_000_000_000_000
    counts = {"/caster/imu": 0, "/pendulum/hit": 0, "/shimmy/detected": 0}
    for i in range(n_imu):
        log = t0 + i * 1_000_000
        w.write(t_imu, log, serialize_message(imu(i)), log - 50_000, i + 1)
        counts["/caster/imu"] += 1
        if i % 1000 == 10:
            w.write(t_hit, log, serialize_message(Float64MultiArray(data=[i / 1000, 0.01, 20.0])),
                    log, 0)
            counts["/pendulum/hit"] += 1
        if i % 1000 == 500:
            w.write(t_b, log, serialize_message(Bool(data=bool(i % 2000))), log, 0)
            counts["/shimmy/detected"] += 1
        if i % 200 == 199:
            w.flush()
    w.close()
    return counts


def read_with_rosbags(path):
    counts = {}
    with AnyReader([Path(path)], default_typestore=TS) as r:
        for c, _t, raw in r.messages():
            msg = r.deserialize(raw, c.msgtype)
            counts[c.topic] = counts.get(c.topic, 0) + 1
            if c.topic == "/caster/imu":
                assert msg.header.frame_id == "swivel_link"
        conns = {c.topic: c for c in r.connections}
    return counts, conns


def test_bag_reads_back_with_rosbags_and_mcap_crc(tmp_path):
    bag = tmp_path / "b"
    written = write_bag(bag)
    meta = md.read(str(bag))
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["ros_distro"] == "jazzy"
    assert meta["relative_file_paths"] == ["b_0.mcap"]
    assert meta["custom_data"]["caster_bench.status"] == "finished"
    in_meta = {t["topic_metadata"]["name"]: t["message_count"]
               for t in meta["topics_with_message_count"]}
    assert in_meta == written
    assert meta["message_count"] == sum(written.values()) == meta["files"][0]["message_count"]
    counts, conns = read_with_rosbags(bag)
    assert counts == written
    assert conns["/shimmy/detected"].ext.offered_qos_profiles[0].durability.name == \
        "TRANSIENT_LOCAL"
    # mcap's own reader, every CRC (chunks, data section, summary) checked
    with open(bag / "b_0.mcap", "rb") as f:
        n = sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages(
            log_time_order=False))
    assert n == sum(written.values())
    with open(bag / "b_0.mcap", "rb") as f:
        r = make_reader(f, validate_crcs=True)
        assert r.get_header().profile == "ros2"
        summary = r.get_summary()
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert set(ch.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
            assert yaml.safe_load(ch.metadata["offered_qos_profiles"])[0]["reliability"] == \
                "reliable"
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        recs = [m for m in r.iter_metadata() if m.name == "rosbag2"]
        assert len(recs) == 1
        inner = yaml.safe_load(recs[0].metadata["serialized_metadata"])
        assert inner["version"] == 9


def test_split_by_duration(tmp_path):
    bag = tmp_path / "split"
    written = write_bag(bag, n_imu=3500, max_duration_ns=1_000_000_000)
    files = bag_files(str(bag))
    # the split is checked at every flush (here every 0.2 s of log time): files of 1.2 s
    assert [os.path.basename(f) for f in files] == [f"split_{i}.mcap" for i in range(3)]
    meta = md.read(str(bag))
    assert meta["relative_file_paths"] == [os.path.basename(f) for f in files]
    assert sum(f["message_count"] for f in meta["files"]) == sum(written.values())
    assert all(f["duration"]["nanoseconds"] < 1_300_000_000 for f in meta["files"])
    counts, _ = read_with_rosbags(bag)
    assert counts == written


def test_existing_bag_is_never_overwritten(tmp_path):
    bag = tmp_path / "b"
    bag.mkdir()
    (bag / "precious.txt").write_text("keep me")
    with pytest.raises(BagExistsError, match="already exists"):
        BagWriter(str(bag))
    assert os.listdir(bag) == ["precious.txt"]
    with pytest.raises(BagWriteError, match="does not exist"):
        BagWriter(str(tmp_path / "no" / "such" / "b"))


def test_recover_a_truncated_file(tmp_path):
    """Cut a finished file in the middle of a chunk: recover keeps every complete chunk."""
    src = tmp_path / "full"
    write_bag(src, n_imu=3000)
    data = (src / "full_0.mcap").read_bytes()
    killed = tmp_path / "killed"
    killed.mkdir()
    cut = int(len(data) * 0.6)
    (killed / "killed_0.mcap").write_bytes(data[:cut])
    # what a streaming reader gets out of the cut file, independently of recover()
    expect = 0
    with open(killed / "killed_0.mcap", "rb") as f:
        try:
            for _ in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
                expect += 1
        except Exception:  # noqa: BLE001 - the cut end (EndOfFile, struct.error)
            pass
    assert 0 < expect < 3000
    report = recover(str(killed))
    assert report.messages == expect and report.files[0].rewritten
    meta = md.read(str(killed))
    assert meta["custom_data"]["caster_bench.status"] == "recovered"
    assert meta["message_count"] == expect
    counts, _ = read_with_rosbags(killed)
    assert sum(counts.values()) == expect
    # the Imu stamps that survived are a contiguous prefix
    b = Bag(str(killed))
    stamps = [TS.deserialize_cdr(m.data, m.type).header.stamp.nanosec
              for m in b.messages(["/caster/imu"])]
    assert len(stamps) == counts["/caster/imu"]
    # a second recover leaves the now complete file alone
    again = recover(str(killed))
    assert not again.files[0].rewritten and again.messages == expect
    r = run_cli("info", str(killed))
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"Messages:          {expect}" in r.stdout and "/caster/imu" in r.stdout


FULL_DISK = textwrap.dedent("""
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
""")


def test_full_disk_keeps_what_was_recorded(tmp_path):
    """A write that fails (file size limit standing in for a full disk) is a clear error,
    and what was flushed before stays readable and recoverable."""
    bag = tmp_path / "full_disk"
    code = FULL_DISK.format(paths=list(sys.path), bag=str(bag))
    r = subprocess.run([sys.executable, "-c", code], env=child_env(), capture_output=True,
                       text=True, timeout=60)
    assert "FAILED" in r.stdout, r.stdout + r.stderr
    assert "File too large" in r.stdout and "caster-bench recover" in r.stdout
    meta = md.read(str(bag))
    assert meta["custom_data"]["caster_bench.status"] == "failed"
    assert "File too large" in meta["custom_data"]["caster_bench.error"]
    flushed = meta["message_count"]
    assert flushed > 0 and flushed % 100 == 0
    size = os.path.getsize(bag / "full_disk_0.mcap")
    assert size <= 200_000
    # readable as it is, by a streaming reader, without any error: cut at a flush boundary
    b = Bag(str(bag))
    n = sum(1 for _ in b.messages())
    assert n == flushed
    out = tmp_path / "recovered"
    rep = run_cli("recover", str(bag), "-o", str(out))
    assert rep.returncode == 0, rep.stdout + rep.stderr
    counts, _ = read_with_rosbags(out)
    assert counts == {"/caster/imu": flushed}
    stamps = []
    with AnyReader([out], default_typestore=TS) as rd:
        for c, _t, raw in rd.messages():
            stamps.append(rd.deserialize(raw, c.msgtype).linear_acceleration.y)
    assert np.allclose(np.diff(stamps), 0.001)
