"""The recorder process when things go wrong: SIGKILL, bad output paths, a full disk.

Every fault while recording (a full disk, the bag directory made read-only or deleted)
is an ERROR on /diagnostics with the reason within 2 s, metadata.yaml (where it can still
be written) says what is true, and no message promises what will not happen.
"""

from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from caster_bench.bag import metadata as md
from caster_bench.bag.reader import Bag
from tests.bag._helpers import custom_loss, imu_stamps_ns, make_imu, paced, run_cli, wait_until

TS = get_typestore(Stores.ROS2_JAZZY)


def imu_publisher(node):
    # The simulator's own QoS (10,000 kept, transient local): a writer keeping 1,000 volatile
    # samples (0.25 s at 4 kHz) loses what a reader that falls behind for a moment misses,
    # since DDS repairs a reliable stream only from what the writer still keeps.
    from caster_sim.ros.contract import IMU_QOS
    from sensor_msgs.msg import Imu
    return node.create_publisher(Imu, '/caster/imu', IMU_QOS)


def test_sigkill_loses_at_most_the_last_flush_and_recover_repairs(ros_node, start_recorder,
                                                                  tmp_path):
    rec = start_recorder(f'output_dir:={tmp_path}', 'bag_name:=killed',
                         'topics:=[/caster/imu]')
    assert rec.wait_for('recording to', 30), rec.output
    pub = imu_publisher(ros_node)
    try:
        assert wait_until(lambda: pub.get_subscription_count() >= 1, 20), rec.output
        kill_at = 2700          # 2.7 s into the 1 kHz stream
        for i in paced(3000, 1000.0):
            pub.publish(make_imu(i))
            if i == kill_at:
                t_kill = time.time_ns()
                rec.send(signal.SIGKILL)
    finally:
        ros_node.destroy_publisher(pub)
    assert rec.wait(10) == -signal.SIGKILL
    bag = tmp_path / 'killed'
    assert sorted(os.listdir(bag)) == ['killed_0.mcap', 'metadata.yaml']
    meta = md.read(str(bag))   # the last checkpoint
    assert meta['custom_data']['caster_bench.status'] == 'recording'

    # readable as it is, by a streaming reader with CRC checks
    b = Bag(str(bag))
    msgs = list(b.messages())
    assert not b.health[str(bag / 'killed_0.mcap')].finished
    stamps = np.array([TS.deserialize_cdr(m.data, m.type).header.stamp.nanosec // 1_000_000
                       + 1000 * TS.deserialize_cdr(m.data, m.type).header.stamp.sec
                       for m in msgs])
    assert stamps.size and np.array_equal(stamps, np.arange(stamps.size)), 'not a prefix'
    lost = kill_at + 1 - stamps.size
    lost_s = (t_kill - msgs[-1].log_time) / 1e9
    print(f'\nSIGKILL: {lost} of {kill_at + 1} Imu samples lost ({lost / 1000:.3f} s of data; '
          f'last recorded message received {lost_s:.3f} s before the kill)')
    assert 0 <= lost <= 1000 and lost_s <= 1.0, (lost, lost_s)
    info = run_cli('info', str(bag))
    assert info.returncode == 3 and 'the writer did not finish' in info.stdout, info.stdout
    assert 'caster-bench recover' in info.stdout

    r = run_cli('recover', str(bag))
    assert r.returncode == 0, r.stdout + r.stderr
    out = Path(str(bag) + '.recovered')
    assert f"recovered killed_0.mcap -> {out / 'killed.recovered_0.mcap'}: {stamps.size} " \
        'messages' in r.stdout
    meta = md.read(str(out))
    assert meta['custom_data']['caster_bench.status'] == 'recovered'
    assert meta['message_count'] == stamps.size
    assert '/caster/imu' in custom_loss(out)            # the recorder's counts are kept
    with AnyReader([out], default_typestore=TS) as rd:  # now a proper bag for rosbags
        assert {c.topic: c.msgcount for c in rd.connections} == {'/caster/imu': stamps.size}
    assert imu_stamps_ns(out) == [int(s) * 1_000_000 for s in stamps]
    assert run_cli('info', str(out)).returncode == 0


@pytest.mark.parametrize('case', ['exists', 'missing', 'unwritable', 'bad_param'])
def test_bad_output_is_a_clear_error(case, start_recorder, tmp_path):
    params = [f'output_dir:={tmp_path}', 'bag_name:=b']
    if case == 'exists':
        (tmp_path / 'b').mkdir()
        (tmp_path / 'b' / 'keep.txt').write_text('precious')
        expect = 'already exists'
    elif case == 'missing':
        params[0] = f"output_dir:={tmp_path / 'no' / 'such'}"
        expect = 'does not exist'
    elif case == 'unwritable':
        ro = Path('/sys') if os.geteuid() == 0 else tmp_path / 'ro'
        if ro != Path('/sys'):
            ro.mkdir()
            ro.chmod(0o555)
        params[0] = f'output_dir:={ro}'
        expect = 'not writable' if os.geteuid() != 0 else 'cannot create bag directory'
    else:
        params.append('max_bag_size:=100')
        expect = 'max_bag_size=100'
    rec = start_recorder(*params)
    assert rec.wait(30) == 2, rec.output
    assert expect in rec.output, rec.output
    assert 'Traceback' not in rec.output
    if case == 'exists':
        assert os.listdir(tmp_path / 'b') == ['keep.txt']
        assert (tmp_path / 'b' / 'keep.txt').read_text() == 'precious'
    if case != 'exists':
        assert not (tmp_path / 'b').exists()


class Statuses:
    """The recorder's /diagnostics statuses as (wall time, level, message), in a list."""

    def __init__(self, node):
        from diagnostic_msgs.msg import DiagnosticArray
        self.items: list[tuple[float, int, str]] = []
        self._sub = node.create_subscription(DiagnosticArray, '/diagnostics', self._on, 100)
        self._node = node

    def _on(self, arr) -> None:
        for st in arr.status:
            if st.name == 'mcap_recorder':
                self.items.append((time.monotonic(), int.from_bytes(st.level, 'little')
                                   if isinstance(st.level, bytes) else int(st.level),
                                   st.message))

    def first(self, since: float, text: str, timeout: float = 10.0, level=None):
        """Return the first status after ``since`` whose message holds ``text``, or None."""
        def find():
            return next((it for it in self.items if it[0] >= since and text in it[2]
                         and (level is None or it[1] == level)), None)
        wait_until(find, timeout)
        return find()

    def close(self) -> None:
        self._node.destroy_subscription(self._sub)


class ImuStream:
    """Publishes the bench's Imu at 1 kHz in a thread until stopped."""

    def __init__(self, node):
        self.pub = imu_publisher(node)
        self.node = node
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        for i in paced(10**7, 1000.0):
            if self._stop.is_set():
                return
            self.pub.publish(make_imu(i))
            self.sent = i + 1

    def start(self) -> 'ImuStream':
        assert wait_until(lambda: self.pub.get_subscription_count() >= 1, 20)
        self._thread.start()
        return self

    def stop(self) -> None:
        if not self._stop.is_set():
            self._stop.set()
            self._thread.join(5.0)
            self.node.destroy_publisher(self.pub)


def _attr(path, flag: str) -> None:
    r = subprocess.run(['chattr', flag, str(path)], capture_output=True, text=True)
    if r.returncode:
        pytest.skip(f'cannot make a directory read-only for root here: {r.stderr.strip()}')


@contextmanager
def read_only(path):
    """Make directory ``path`` read-only for the recorder (root: immutable, else mode 555)."""
    root = os.geteuid() == 0
    if root:
        _attr(path, '+i')
    else:
        os.chmod(path, 0o555)
    try:
        yield
    finally:
        if root:
            _attr(path, '-i')
        else:
            os.chmod(path, 0o755)


def _recording(ros_node, start_recorder, tmp_path, name):
    """Start a recorder fed the Imu; it, its statuses, the stream and the bag (checkpointed)."""
    rec = start_recorder(f'output_dir:={tmp_path}', f'bag_name:={name}',
                         'topics:=[/caster/imu]', 'diagnostics_period:=600.0')
    assert rec.wait_for('recording to', 30), rec.output
    statuses = Statuses(ros_node)
    stream = ImuStream(ros_node).start()
    bag = tmp_path / name
    assert wait_until(lambda: md.read(str(bag))['message_count'] > 0, 20), rec.output
    return rec, statuses, stream, bag


def test_a_read_only_bag_directory_is_an_error_on_diagnostics_and_loses_nothing(
        ros_node, start_recorder, tmp_path):
    """Read-only while recording: ERROR at once, the data goes on; at the end, exit 1.

    Writable again, the status clears and metadata.yaml is current; read-only at the stop,
    the data file is finished and the message says metadata.yaml is stale and how to
    recover, which then works.
    """
    rec, statuses, stream, bag = _recording(ros_node, start_recorder, tmp_path, 'ro')
    try:
        data = bag / 'ro_0.mcap'
        t0 = time.monotonic()
        with read_only(bag):
            err = statuses.first(t0, 'recording, but ')
            assert err is not None and err[1] == 2, (statuses.items, rec.output)
            assert err[0] - t0 < 2.0, f'reported {err[0] - t0:.2f} s after the fault'
            assert 'not writable' in err[2] or 'cannot be written' in err[2], err
            size = os.path.getsize(data)
            assert wait_until(lambda: os.path.getsize(data) > size, 10), 'recording stopped'
            assert rec.proc.poll() is None
        t1 = time.monotonic()
        back = statuses.first(t1, 'recording')   # the next status: the fault is gone
        assert back is not None and 'recording, but' not in back[2], statuses.items
        assert wait_until(lambda: md.read(str(bag))['message_count'] > stream.sent // 2, 10)
        with read_only(bag):
            assert statuses.first(time.monotonic(), 'recording, but ') is not None
            sent = stream.sent         # what the recorder could have had when told to stop
            rc = rec.stop()
            stream.stop()
            assert md.read(str(bag))['custom_data']['caster_bench.status'] == 'recording'
    finally:
        statuses.close()
        stream.stop()
    assert rc == 1, rec.output
    assert 'data files of' in rec.output and 'are complete, but its metadata.yaml cannot ' \
        'be written' in rec.output and 'recover' in rec.output, rec.output
    assert 'Traceback' not in rec.output
    assert Bag(str(bag)).scan().health[str(bag / 'ro_0.mcap')].finished, 'data file unfinished'
    out = tmp_path / 'saved'
    r = run_cli('recover', str(bag), '-o', str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    stamps = imu_stamps_ns(out)
    assert len(stamps) == len(set(stamps))
    # (a stand-in writer keeping 1,000 volatile samples lost 1724 of 6085 in one fresh-clone
    # run when the recorder fell behind for a moment; the simulator's QoS keeps them)
    assert len(stamps) >= sent - 1000, f'{sent - len(stamps)} of {sent} sent before the stop lost'


def test_a_deleted_bag_directory_is_an_error_on_diagnostics_promising_nothing(
        ros_node, start_recorder, tmp_path):
    rec, statuses, stream, bag = _recording(ros_node, start_recorder, tmp_path, 'gone')
    try:
        t0 = time.monotonic()
        shutil.rmtree(bag)
        err = statuses.first(t0, 'not recording: ')
        assert err is not None and err[1] == 2, (statuses.items, rec.output)
        assert err[0] - t0 < 2.0, f'reported {err[0] - t0:.2f} s after the fault'
        assert 'was deleted or replaced while recording' in err[2], err
        assert 'nothing to recover' in err[2] and 'recover`' not in err[2], err
        assert rec.wait(10) == 1, rec.output
    finally:
        statuses.close()
        stream.stop()
    assert 'Traceback' not in rec.output and 'makes them complete' not in rec.output
    assert not bag.exists(), 'the recorder made a new bag directory'


LIMIT = 1_000_000   # bytes per file: about 1.3 s of this uncompressed 2 kHz Imu stream


def _small_file_limit():
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, LIMIT))


def test_full_disk_stops_with_a_clear_error_and_keeps_the_data(ros_node, start_recorder,
                                                               tmp_path):
    """A file size limit stands in for a full disk: writes fail with EFBIG as with ENOSPC."""
    # flushes every 50 ms: data is flushed long before the limit (with the default 0.5 s, a
    # fast machine filled the 1 MB before the first flush once: nothing to keep, 0 > 0)
    rec = start_recorder(f'output_dir:={tmp_path}', 'bag_name:=full', 'compression:=none',
                         'topics:=[/caster/imu]', 'flush_period:=0.05',
                         preexec_fn=_small_file_limit)
    assert rec.wait_for('recording to', 30), rec.output
    statuses = Statuses(ros_node)
    pub = imu_publisher(ros_node)
    try:
        assert wait_until(lambda: pub.get_subscription_count() >= 1, 20), rec.output
        # until the recorder stops (about 1.3 s of data fill the limit), at most 30 s: a
        # loaded machine delays the failing write, it does not prevent it
        for i in paced(60000, 2000.0):
            pub.publish(make_imu(i))
            if rec.proc.poll() is not None:
                break
    finally:
        ros_node.destroy_publisher(pub)
    try:
        rc = rec.wait(30)
    except subprocess.TimeoutExpired:
        rc = None
    statuses.close()
    assert rc == 1, rec.output
    assert 'File too large' in rec.output and 'caster-bench recover' in rec.output, rec.output
    # the ERROR is delivered before the recorder leaves (it waits for the acknowledgement)
    err = statuses.first(0.0, 'not recording: ', timeout=0.0)
    assert err is not None and err[1] == 2 and 'File too large' in err[2], statuses.items
    bag = tmp_path / 'full'
    meta = md.read(str(bag))
    assert meta['custom_data']['caster_bench.status'] == 'failed'
    # no total claimed for a bag cut at its last flush (the issue saw a stale '0 lost')
    said = meta['custom_data']
    assert said['caster_bench.imu_loss'].startswith('not counted to the end: the recording '
                                                    'failed'), said
    assert said['caster_bench.imu_missing'] == said['caster_bench.lost_by_sequence'] == 'unknown'
    assert 'File too large' in said['caster_bench.error']
    assert os.path.getsize(bag / 'full_0.mcap') <= LIMIT
    kept = meta['message_count']   # what was flushed before the failing write
    assert kept > 0
    # what was flushed before the failure reads without error
    b = Bag(str(bag))
    assert sum(1 for _ in b.messages()) == kept
    assert not any('CRC' in str(d) for d in b.health[str(bag / 'full_0.mcap')].damage)
    out = tmp_path / 'elsewhere'
    r = run_cli('recover', str(bag), '-o', str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    stamps = imu_stamps_ns(out)
    assert len(stamps) == kept and stamps == sorted(stamps)
    assert run_cli('recover', str(bag), '-o', str(out)).returncode == 2   # never overwritten


# Every bad parameter: one line naming the value and the limit, exit 2, nothing written.
BAD_PARAMS = [
    ('flush_period:=0.0', 'flush_period'), ('flush_period:=.nan', 'flush_period'),
    ('flush_period:=-1.0', 'flush_period'), ('queue_depth:=0', 'queue_depth'),
    ('queue_depth:=abc', 'queue_depth'), ('chunk_size:=10', 'chunk_size'),
    ('compression:=gzip', "compression='gzip'"), ('max_bag_size:=100', 'max_bag_size=100'),
    ('max_bag_duration:=-5.0', 'max_bag_duration'), ('max_bag_duration:=.inf', 'max_bag_duration'),
    ('checkpoint_period:=0.0', 'checkpoint_period'), ('discovery_period:=1e9', 'discovery_period'),
    ('diagnostics_period:=.nan', 'diagnostics_period'), ('bag_name:=a/b', "bag_name='a/b'"),
    ('include_hidden_topics:=7', 'include_hidden_topics'), ('topics:=5', 'topics'),
]


@pytest.mark.parametrize('param,named', BAD_PARAMS, ids=[p for p, _ in BAD_PARAMS])
def test_bad_parameter_is_one_line_exit_2(param, named, start_recorder, tmp_path):
    rec = start_recorder(f'output_dir:={tmp_path}', 'bag_name:=b', param)
    assert rec.wait(30) == 2, rec.output
    lines = [ln for ln in rec.lines if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith('mcap_recorder: error: '), rec.output
    assert named in lines[0] and 'Traceback' not in rec.output
    assert os.listdir(tmp_path) == []
