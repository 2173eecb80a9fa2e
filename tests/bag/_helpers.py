"""Helpers of the recorder/bag tests (``from tests.bag._helpers import ...``).

The recorder is started as its own process, resolved through the ament index the way
``ros2 run caster_bench recorder_node`` resolves it (``<prefix>/lib/caster_bench/
recorder_node``) once the workspace is built; before that, from the source tree with
``python -m caster_bench.nodes.recorder_node``. The repository conftest has put this run's
ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST into os.environ.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

SRC = Path(__file__).resolve().parents[2] / 'src'
_SRC_PATHS = [str(SRC / 'caster_sim'), str(SRC / 'caster_bench')]

try:   # the workspace is built and sourced: use it; else the source tree
    import caster_bench  # noqa: F401
    _ADD_SRC = False
except ImportError:
    sys.path[:0] = _SRC_PATHS
    _ADD_SRC = True


def recorder_command() -> list[str]:
    try:
        from ament_index_python.packages import get_package_prefix
        exe = Path(get_package_prefix('caster_bench')) / 'lib' / 'caster_bench' / 'recorder_node'
        if exe.is_file() and os.access(exe, os.X_OK):
            return [str(exe)]
    except Exception:  # noqa: BLE001 - not built yet: run from the source tree
        pass
    return [sys.executable, '-m', 'caster_bench.nodes.recorder_node']


def caster_bench_command() -> list[str]:
    return [sys.executable, '-m', 'caster_bench.cli.main']


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    if _ADD_SRC:
        old = env.get('PYTHONPATH', '')
        env['PYTHONPATH'] = os.pathsep.join(_SRC_PATHS + ([old] if old else []))
    return env


class Recorder:
    """A recorder process; stdout+stderr collected in ``lines``."""

    def __init__(self, *params: str, preexec_fn=None):
        args = []
        for p in params:
            args += ['-p', p]
        self.cmd = recorder_command() + ['--ros-args', *args]
        self.proc = subprocess.Popen(self.cmd, env=child_env(), stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, bufsize=1,
                                     start_new_session=True, preexec_fn=preexec_fn)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip('\n'))

    @property
    def output(self) -> str:
        return '\n'.join(self.lines)

    def wait_for(self, text: str, timeout: float = 20.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if any(text in ln for ln in self.lines):
                return True
            if self.proc.poll() is not None:
                self._reader.join(timeout=2.0)
                return any(text in ln for ln in self.lines)
            time.sleep(0.05)
        return False

    def send(self, sig) -> None:
        if self.proc.poll() is None:
            os.kill(self.proc.pid, sig)

    def stop(self, sig=signal.SIGINT, timeout: float = 20.0) -> int:
        self.send(sig)
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self._reader.join(timeout=2.0)
        return rc

    def wait(self, timeout: float = 20.0) -> int:
        rc = self.proc.wait(timeout=timeout)
        self._reader.join(timeout=2.0)
        return rc


def wait_until(cond, timeout: float = 15.0, period: float = 0.02) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(period)
    return bool(cond())


def run_cli(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(caster_bench_command() + list(args), env=child_env(),
                          capture_output=True, text=True, timeout=timeout)


def assert_matches_typestore(text: str, type_name: str, typestore=None) -> None:
    """Assert every type defined in the ros2msg ``text`` has the Jazzy typestore's definition.

    The same fields and constants, parsed with rosbags' own .msg parser.
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    ts = typestore or get_typestore(Stores.ROS2_JAZZY)
    parsed = get_types_from_msg(text, type_name)
    assert type_name in parsed, f'{type_name} not defined by its schema'
    for name, (consts, fields) in parsed.items():
        want_consts, want_fields = ts.fielddefs[name]
        assert fields == want_fields, f'{name}: fields differ from the Jazzy typestore'
        assert sorted(consts) == sorted(want_consts), f'{name}: constants differ'


def paced(n: int, rate_hz: float):
    """Yield 0..n-1 at ``rate_hz`` (wall clock, catching up after a stall)."""
    t0 = time.perf_counter()
    i = 0
    while i < n:
        due = int((time.perf_counter() - t0) * rate_hz) + 1
        while i < min(due, n):
            yield i
            i += 1
        if i < n:
            time.sleep(0.0003)


def make_imu(index: int, period_s: float = 1e-3, ay: float = 0.0):
    """Return an Imu sample of the bench's kind with stamp ``index * period_s``."""
    from sensor_msgs.msg import Imu
    m = Imu()
    ns = int(round(index * period_s * 1e9))
    m.header.stamp.sec, m.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    m.header.frame_id = 'swivel_link'
    m.orientation_covariance[0] = -1.0
    m.linear_acceleration.y = float(ay)
    m.linear_acceleration.z = 9.80665
    return m


def imu_stamps_ns(bag_dir, topic='/caster/imu'):
    """Header stamps [ns] of every Imu message in a bag (read with rosbags)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    out = []
    with AnyReader([Path(bag_dir)], default_typestore=ts) as r:
        conns = [c for c in r.connections if c.topic == topic]
        for c, _t, raw in r.messages(connections=conns):
            h = r.deserialize(raw, c.msgtype).header.stamp
            out.append(h.sec * 1_000_000_000 + h.nanosec)
    return out


def custom_loss(bag_dir) -> dict:
    import json

    from caster_bench.bag import metadata as md
    return json.loads(md.read(str(bag_dir))['custom_data']['caster_bench.loss'])


QOS = {'history': 'keep_last', 'depth': 1000, 'reliability': 'reliable',
       'durability': 'volatile', 'deadline': {'sec': 9223372036, 'nsec': 854775807},
       'lifespan': {'sec': 9223372036, 'nsec': 854775807}, 'liveliness': 'automatic',
       'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
       'avoid_ros_namespace_conventions': False}


def imu(i):
    """Return the i-th Imu sample of write_bag (1 kHz stamps)."""
    from sensor_msgs.msg import Imu
    m = Imu()
    m.header.stamp.sec, m.header.stamp.nanosec = i // 1000, (i % 1000) * 1_000_000
    m.header.frame_id = 'swivel_link'
    m.orientation_covariance[0] = -1.0          # numpy array fields
    m.linear_acceleration.y = 0.001 * i
    m.linear_acceleration.z = 9.80665
    return m


def write_bag(path, n_imu=3000, **kw):
    """Write a finished bag of Imu, hits and verdicts with the project's writer; return counts.

    The counts are per topic.
    """
    from std_msgs.msg import Bool, Float64MultiArray

    from caster_bench.bag.writer import BagWriter
    w = BagWriter(str(path), **kw)
    t_imu = w.add_topic('/caster/imu', 'sensor_msgs/msg/Imu', [QOS])
    t_hit = w.add_topic('/pendulum/hit', 'std_msgs/msg/Float64MultiArray', [QOS])
    t_b = w.add_topic('/shimmy/detected', 'std_msgs/msg/Bool',
                      [dict(QOS, durability='transient_local', depth=1)])
    t0 = 1_700_000_000_000_000_000
    counts = {'/caster/imu': 0, '/pendulum/hit': 0, '/shimmy/detected': 0}
    for i in range(n_imu):
        log = t0 + i * 1_000_000
        w.write(t_imu, log, _ser(imu(i)), log - 50_000, i + 1)
        counts['/caster/imu'] += 1
        if i % 1000 == 10:
            w.write(t_hit, log, _ser(Float64MultiArray(data=[i / 1000, 0.01, 20.0])),
                    log, 0)
            counts['/pendulum/hit'] += 1
        if i % 1000 == 500:
            w.write(t_b, log, _ser(Bool(data=bool(i % 2000))), log, 0)
            counts['/shimmy/detected'] += 1
        if i % 200 == 199:
            w.flush()
    w.close()
    return counts


def one_hit_bag(path, n: int, log_step_ns: int, record_topic: tuple[str, str],
                records: dict, ay=lambda t: 0.0, with_speed: bool = True) -> None:
    """Write a bag (the project's writer, no DDS) of 1 kHz Imu and a hit at 1 s.

    The hit is announced at 0.9 s on /pendulum/hit; ``ay(t)`` is the Imu's
    linear_acceleration.y at ``t`` s (None: no sample then); /treadmill/speed says 2.5 m/s
    every 0.1 s if ``with_speed``; ``record_topic`` (name, type) is the detector's record,
    there even when ``records`` ({sample index: message}) is empty. Log times advance
    ``log_step_ns`` a sample.
    """
    from std_msgs.msg import Float64, Float64MultiArray

    from caster_bench.bag.writer import BagWriter
    w = BagWriter(str(path))
    ti = w.add_topic('/caster/imu', 'sensor_msgs/msg/Imu')
    th = w.add_topic('/pendulum/hit', 'std_msgs/msg/Float64MultiArray')
    ts = w.add_topic('/treadmill/speed', 'std_msgs/msg/Float64')
    tv = w.add_topic(*record_topic)
    t0 = 1_800_000_000_000_000_000
    for i in range(n):
        log = t0 + i * log_step_ns
        a = ay(i * 1e-3)
        if a is not None:
            w.write(ti, log, _ser(make_imu(i, ay=a)), log)
        if i == 900:
            w.write(th, log, _ser(Float64MultiArray(data=[1.0, 0.01, 20.0])), log)
        if with_speed and i % 100 == 0:
            w.write(ts, log, _ser(Float64(data=2.5)), log)
        if i in records:
            w.write(tv, log, _ser(records[i]), log)
    w.close()


def _ser(msg) -> bytes:
    from rclpy.serialization import serialize_message
    return serialize_message(msg)


def session_bag(path, bench, params=(1.0, 0.5, 0.05), verdicts=None, drop_imu=()) -> None:
    """Write what a recorder beside ``bench`` (tests.detection._bench.Bench) would hold.

    Its Imu, /caster/state, /clock and acknowledgements as fed, its verdicts (``verdicts``:
    others instead) and the detector's criterion ``params`` on /diagnostics; log time =
    publication time. ``drop_imu``: stamps [ns] of Imu samples to leave out.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from caster_bench.bag.writer import BagWriter
    from caster_sim.ros.contract import encode_verdict
    w = BagWriter(str(path))
    ti = w.add_topic('/caster/imu', 'sensor_msgs/msg/Imu')
    ts = w.add_topic('/caster/state', 'sensor_msgs/msg/JointState')
    tc = w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    ta = w.add_topic('/caster_sim/hit_ack', 'std_msgs/msg/Float64MultiArray')
    tv = w.add_topic('/shimmy/verdict', 'std_msgs/msg/Float64MultiArray')
    td = w.add_topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')
    first_pub = min(p if isinstance(p, int) else int(np.asarray(p).min())
                    for _, _, p in bench.log_msgs)
    diag = DiagnosticArray(status=[DiagnosticStatus(name='shimmy_detector', values=[
        KeyValue(key=k, value=repr(float(v))) for k, v in
        zip(('threshold_mps2', 'duration_s', 'window_s'), params)])])
    w.write(td, first_pub - 1, _ser(diag), first_pub - 1)
    drop = set(drop_imu)
    for kind, data, pub in bench.log_msgs:
        if kind == 'imu':
            seq, ns, a, pubs = data
            for s, n, ay, p in zip(np.asarray(seq).tolist(), np.asarray(ns).tolist(),
                                   np.asarray(a).tolist(), np.asarray(pubs).tolist()):
                if n in drop:
                    continue
                w.write(ti, p, _ser(make_imu(n / 1e6, ay=ay)), p, s)
        elif kind == 'state':
            seq, ns, speed, pubs = data
            for s, n, v, p in zip(seq.tolist(), ns.tolist(), np.asarray(speed).tolist(),
                                  pubs.tolist()):
                m = JointState()
                m.header.stamp.sec, m.header.stamp.nanosec = n // 10**9, n % 10**9
                m.name = ['theta', 'y_A', 'beta', 'x_A']
                m.position = [0.0] * 4
                m.velocity = [0.0, 0.0, float('nan'), v]
                m.effort = [0.0] * 4
                w.write(ts, p, _ser(m), p, s)
        elif kind == 'clock':
            seq, ns, pubs = data
            c = Clock()
            c.clock.sec, c.clock.nanosec = ns[0] // 10**9, ns[0] % 10**9
            w.write(tc, pubs[0], _ser(c), pubs[0], int(np.asarray(seq)[0]))
        else:
            hid, t = data
            w.write(ta, pub, _ser(Float64MultiArray(data=[hid, 0.0, t, 0.01, 20.0, t])), pub)
    for i, v in enumerate(bench.verdicts if verdicts is None else verdicts):
        p = first_pub + 10**12 + i          # after everything: their order is what counts
        w.write(tv, p, _ser(encode_verdict(v)), p, i + 1)
    w.close()
