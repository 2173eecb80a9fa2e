"""/pendulum and /shimmy_detector as real executables on real DDS (no mocks).

Each node runs alone (resolved through the ament index as ``ros2 run`` does, on simulated
time); the test plays the rest of the bench with real publishers: ``/clock``, a synthetic
``/caster/imu`` stream stamped in simulated time and ``/pendulum/hit``. The detector's
verdicts are compared with :func:`caster_sim.physics.shimmy.judge` on the very same samples, so the
node must agree with the paper's criterion to the sample.
"""

from __future__ import annotations

import math
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import threading
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import Trigger

from caster_sim.ros.contract import (
    ACK_APPLIED, ACK_PEAK, HIT_ACK_QOS, HIT_ACK_TOPIC, HIT_QOS, HIT_TOPIC, OUTCOME_DECAYED,
    OUTCOME_SHIMMY, PENDULUM_STATE_QOS, PENDULUM_STATE_TOPIC, STATE_QOS,
    VERDICT_QOS, VERDICT_TOPIC, HitAck, PendulumState, decode_hit, decode_pendulum_state,
    decode_verdict, encode_ack)
from caster_sim.physics.shimmy import judge
from tests.integration._harness import NodeProcess, RosHelper, wait_until, tracebacks

IMU_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
REQUIRED_DIAG_KEYS = {'state', 'amplitude_mps2', 'frequency_hz', 'roller_speed_mps',
                      't_hit_s', 'verdict_time_s', 'imu_lost'}


def stamp(t: float) -> Time:
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def publish_clock(ros: RosHelper, t: float) -> None:
    ros.publish('/clock', Clock(clock=stamp(t)))


def detector_values(msg: DiagnosticArray) -> dict | None:
    for st in msg.status:
        if st.name == 'shimmy_detector':
            return {kv.key: kv.value for kv in st.values} | {'_message': st.message,
                                                             '_level': st.level}
    return None


def assert_rejected(ros: RosHelper, node: str, name: str, value, *fragments: str) -> None:
    before = ros.get_parameters(node, [name])[name]
    result = ros.set_parameter(node, name, value)
    assert not result.successful, f'{node} accepted {name}={value!r}'
    for fragment in fragments:
        assert fragment in result.reason, f'reason {result.reason!r} lacks {fragment!r}'
    after = ros.get_parameters(node, [name])[name]
    assert after == before or (math.isnan(after) and math.isnan(before)), \
        f'{name} changed from {before!r} to {after!r} although rejected'


# --- /pendulum -------------------------------------------------------------------------------

class FakeSimulator:
    """The simulator's side of a hit, played by the test on real DDS.

    /clock at 20 Hz wall (a thread), and an acknowledgement for each hit (``status``:
    applied by default; None: no answer).
    """

    def __init__(self, ros: RosHelper):
        self.ros = ros
        self.t = None
        self.status = ACK_APPLIED
        self.hits = ros.record(HIT_TOPIC, Float64MultiArray, qos=HIT_QOS, raw=False)
        self._ack_pub = ros.publisher(HIT_ACK_TOPIC, Float64MultiArray, HIT_ACK_QOS)
        self._clock_pub = ros.publisher('/clock', Clock, 10)
        self._answered = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.05):
            if self.t is not None:
                self._clock_pub.publish(Clock(clock=stamp(self.t)))
            for msg in self.hits.messages(self._answered):
                self._answered += 1
                hit = decode_hit(msg.data)
                if self.status is not None:
                    self._ack_pub.publish(encode_ack(HitAck(
                        hit.hit_id, self.status, hit.t_start if self.status == ACK_APPLIED
                        else math.nan, hit.duration, hit.peak, hit.t_start)))

    def set_time(self, t: float) -> None:
        """Set simulated time t [s] from now on (the pendulum takes it within a few ticks)."""
        self.t = t
        time.sleep(0.3)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)


@pytest.fixture
def pendulum(ros_env):
    # lead_time 0.1 s (not the default 0.5 s): the numbers below are written for it
    with NodeProcess('caster_bench', 'pendulum_node', params={'lead_time': 0.1},
                     env=ros_env) as node, RosHelper('test_pendulum') as ros:
        ros.wait_for_service(Trigger, '/pendulum/fire')
        wait_until(lambda: ros.node.count_subscribers('/clock') >= 1, 30,
                   'the pendulum to subscribe /clock')
        _first_exchange(ros)
        sim = FakeSimulator(ros)
        try:
            yield node, ros, sim
        finally:
            sim.stop()


def _first_exchange(ros: RosHelper, attempts: int = 3) -> None:
    """Make one answered call before the test's own.

    Right after discovery the server's reply writer may not have matched our reply reader
    yet, and DDS then drops the answer (a known race of ROS 2 services, seen once in CI
    under load). Before any /clock the pendulum refuses to fire, so asking again changes
    nothing.
    """
    for _ in range(attempts):
        try:
            ros.call(Trigger, '/pendulum/fire', timeout=5.0)
            return
        except AssertionError:
            continue
    raise AssertionError(f'/pendulum/fire never answered in {attempts} calls')


def pendulum_state(rec) -> PendulumState:
    return decode_pendulum_state(rec.last().data)


def test_pendulum_fires_once_per_swing_with_the_configured_pulse(pendulum):
    node, ros, sim = pendulum
    refused = ros.call(Trigger, '/pendulum/fire')
    assert not refused.success and 'no simulator' in refused.message, refused.message

    state = ros.record(PENDULUM_STATE_TOPIC, Float64MultiArray, qos=PENDULUM_STATE_QOS,
                       raw=False)
    status = ros.record('/diagnostics', DiagnosticArray, qos=10, raw=False)
    ros.wait_for_publishers('/diagnostics')
    sim.set_time(5.0)
    wait_until(lambda: ros.node.count_subscribers(HIT_ACK_TOPIC) >= 1, 10, 'ack subscriber')

    def fire_once_heard():              # until the pendulum's side has matched us, too
        r = ros.call(Trigger, '/pendulum/fire')
        return r if r.success or 'nobody subscribes' not in r.message else None
    first = wait_until(fire_once_heard, 10, 'the pendulum to match the hit subscription')
    assert first.success, first.message
    assert 'applied at t=5.100000 s' in first.message and 'simulated time' in first.message, \
        first.message
    sim.hits.wait_for_count(1)
    hit = decode_hit(sim.hits.messages()[0].data)
    assert (hit.t_start, hit.duration, hit.peak) == pytest.approx((5.1, 0.010, 20.0), abs=1e-9)
    assert hit.hit_id == math.floor(hit.hit_id) and hit.hit_id > 0
    assert [(d.label, d.size, d.stride) for d in sim.hits.messages()[0].layout.dim] == \
        [('t_start_s,duration_s,peak_N,hit_id', 4, 4)]
    swinging = state.wait_for(lambda m: decode_pendulum_state(m.data).hits == 1)
    s = decode_pendulum_state(swinging.data)
    assert not s.armed and s.last_hit_id == hit.hit_id and s.simulator_alive, s
    assert s.hit_subscribers == 1, s          # the test's own /pendulum/hit subscription
    assert s.t_ready == pytest.approx(8.1, abs=1e-9) and s.last_t_hit == hit.t_start, s
    diag = status.wait_for(lambda m: any(st.name == 'pendulum' and st.message.startswith(
        'swinging') for st in m.status))
    values = {kv.key: kv.value for kv in diag.status[0].values}
    assert (values['armed'], values['hits'], values['hit_subscribers']) == ('false', '1', '1')

    again = ros.call(Trigger, '/pendulum/fire')
    assert not again.success
    assert 'can fire again at t=8.100000 s' in again.message, again.message
    time.sleep(0.3)
    assert sim.hits.count == 1, 'a refused fire must not announce a hit'

    sim.set_time(8.05)                          # still within rearm_time (3 s) of 5.1
    assert not ros.call(Trigger, '/pendulum/fire').success

    results = ros.set_parameters('/pendulum', {'peak_force': 35.0, 'direction': -1,
                                               'duration': 0.02, 'lead_time': 0.5})
    assert all(r.successful for r in results), [r.reason for r in results]
    sim.set_time(8.2)
    second = ros.call(Trigger, '/pendulum/fire')
    assert second.success and 'applied at t=8.700000 s' in second.message, second.message
    sim.hits.wait_for_count(2)
    second_hit = decode_hit(sim.hits.messages()[1].data)
    assert (second_hit.t_start, second_hit.duration, second_hit.peak) == \
        pytest.approx((8.7, 0.02, -35.0), abs=1e-9)
    assert second_hit.hit_id == hit.hit_id + 1


def test_pendulum_answers_only_for_applied_hits_and_follows_the_simulator(pendulum):
    node, ros, sim = pendulum
    diags = ros.record('/diagnostics', DiagnosticArray, qos=QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=False)
    sim.set_time(20.0)
    wait_until(lambda: ros.node.count_subscribers(HIT_ACK_TOPIC) >= 1, 10, 'ack subscriber')
    wait_until(lambda: ros.call(Trigger, '/pendulum/fire').success, 10,
               'a first applied fire (the hit subscription matched)')
    # that fire was applied (20.1 s); a restarted simulator (clock back) re-arms at once
    sim.set_time(1.0)
    sim.status = None                            # a simulator that does not answer
    t0 = time.monotonic()
    r = ros.call(Trigger, '/pendulum/fire')
    assert not r.success and r.message == (
        'no acknowledgement from /caster_sim within 1 s: is the simulator running?'), r.message
    assert 0.9 <= time.monotonic() - t0 < 5.0
    sim.status = ACK_PEAK                        # one that rejects the hit
    r = ros.call(Trigger, '/pendulum/fire')
    assert not r.success and 'rejected: peak=20 N is outside [-10000, 10000] N' in r.message, \
        r.message
    sim.status = ACK_APPLIED
    r = ros.call(Trigger, '/pendulum/fire')
    assert r.success and 'applied at t=1.100000 s' in r.message, r.message

    # the simulator falls silent: refused within 2 s, ERROR on /diagnostics naming it
    sim.t = None
    t_dead = time.monotonic()
    time.sleep(2.0)
    r = ros.call(Trigger, '/pendulum/fire')
    assert not r.success and 'simulator silent' in r.message and '/caster_sim' in r.message
    errors = [t for t, arr in diags.items() if t > t_dead for st in arr.status
              if st.name == 'pendulum' and st.level == DiagnosticStatus.ERROR
              and '/caster_sim' in st.message]
    assert errors and errors[0] - t_dead <= 2.0, errors


def test_pendulum_rejects_bad_parameters_with_a_reason(pendulum):
    _, ros, _ = pendulum
    assert_rejected(ros, '/pendulum', 'ack_timeout', 0.0, 'ack_timeout=0', '(0, 60]')
    assert_rejected(ros, '/pendulum', 'peak_force', -5.0, '-5', '10000')
    assert_rejected(ros, '/pendulum', 'peak_force', 0.0, 'peak_force=0', '(0, 10000]')
    assert_rejected(ros, '/pendulum', 'duration', math.nan, 'duration', 'nan')
    assert_rejected(ros, '/pendulum', 'duration', 2.0, '2.0', '1.0')
    assert_rejected(ros, '/pendulum', 'direction', 0, 'direction=0', '-1', '+1')
    assert_rejected(ros, '/pendulum', 'rearm_time', -1.0, '-1', '3600')
    assert_rejected(ros, '/pendulum', 'lead_time', 100.0, '100', '60')
    assert_rejected(ros, '/pendulum', 'peak_force', 'strong', 'Wrong parameter type')


def test_pendulum_refuses_to_start_on_a_bad_parameter_file(ros_env, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/pendulum:\n  ros__parameters:\n    peak_force: -20.0\n')
    node = NodeProcess('caster_bench', 'pendulum_node', params_files=[str(bad)],
                       env=ros_env, check_exit=False).start()
    rc = node.wait_exit(60)
    assert rc == 2, node.output
    assert 'peak_force' in node.output and '-20' in node.output, node.output
    assert not tracebacks(node.output), node.output


# --- /shimmy_detector ------------------------------------------------------------------------

DT = 1e-3
F_HZ = 25.0


def synthetic_stream(t_end: float, hits, gap: tuple[float, int] | None = None):
    """Lateral acceleration: 0, a decaying sine after hits[0], a sustained one after hits[1].

    ``gap`` = (t, n): n samples from t on are never published (lost in transport).
    """
    t = np.round(np.arange(1, int(round(t_end / DT)) + 1) * DT, 9)
    a = np.zeros_like(t)
    h1, h2 = hits
    m1 = (t >= h1) & (t < h2)
    a[m1] = 10.0 * np.exp(-(t[m1] - h1) / 0.2) * np.sin(2 * np.pi * F_HZ * (t[m1] - h1))
    m2 = t >= h2
    a[m2] = 5.0 * np.sin(2 * np.pi * F_HZ * (t[m2] - h2))
    keep = np.ones(t.size, bool)
    if gap is not None:
        i = int(np.searchsorted(t, gap[0]))
        keep[i:i + gap[1]] = False
    return t, a, keep


def ack_msg(t_start: float, status: int = ACK_APPLIED) -> Float64MultiArray:
    """Return the simulator's acknowledgement of a hit at t_start (its id: t_start in ms)."""
    applied = t_start if status == ACK_APPLIED else math.nan
    return encode_ack(HitAck(round(t_start * 1e3), status, applied, 0.010, 20.0, t_start))


def play(ros: RosHelper, t, a, keep, hits, rate: float = 2000.0, lead: float = 0.1,
         rejected=()):
    """Publish the stream like the bench does, at ``rate`` msgs/s.

    Imu per sample, /clock every 10 samples, each hit's acknowledgement ``lead`` seconds
    ahead (``rejected``: acknowledged as rejected), /caster/state (roller 2.5 m/s) every 10
    samples, before its /clock (as the simulator does).
    """
    imu_pub = ros.publisher('/caster/imu', Imu, IMU_QOS)
    hit_pub = ros.publisher(HIT_ACK_TOPIC, Float64MultiArray, HIT_ACK_QOS)
    state_pub = ros.publisher('/caster/state', JointState, STATE_QOS)
    state = JointState(name=['theta', 'y_A', 'beta', 'x_A'], position=[0.0] * 4,
                       velocity=[0.0, 0.0, math.nan, 2.5], effort=[0.0] * 4)
    m = Imu()
    m.header.frame_id = 'swivel_link'
    m.orientation_covariance[0] = -1.0
    m.linear_acceleration.z = 9.80665
    pending = sorted([*hits, *rejected])
    t0 = time.monotonic()
    for k in range(t.size):
        if pending and t[k] >= pending[0] - lead:
            t_hit = pending.pop(0)
            hit_pub.publish(ack_msg(t_hit, ACK_PEAK if t_hit in rejected else ACK_APPLIED))
        if keep[k]:
            m.header.stamp = stamp(float(t[k]))
            m.linear_acceleration.y = float(a[k])
            imu_pub.publish(m)
        if k % 10 == 9:
            state.header.stamp = stamp(float(t[k]))
            state_pub.publish(state)
            publish_clock(ros, float(t[k]))
            ahead = t0 + (k + 1) / rate - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)


def link_detector(ros: RosHelper):
    """Record the detector's /diagnostics and /shimmy/detected; publish what it reads.

    Returns the two recorders once the detector has matched every test publisher
    (/caster/imu, the hit acknowledgements, /caster/state, /clock).
    """
    diags = ros.record('/diagnostics', DiagnosticArray, qos=QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=False)
    detected = ros.record('/shimmy/detected', Bool, qos=LATCHED, raw=False)
    pubs = [ros.publisher('/caster/imu', Imu, IMU_QOS),
            ros.publisher(HIT_ACK_TOPIC, Float64MultiArray, HIT_ACK_QOS),
            ros.publisher('/caster/state', JointState, STATE_QOS),
            ros.publisher('/clock', Clock, 10)]
    # matched on the writers' side: what a message needs to reach the detector
    wait_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs), 30,
               'the detector to match the test publishers')
    return diags, detected


@pytest.fixture
def detector(ros_env):
    with NodeProcess('caster_bench', 'detector_node', env=ros_env) as node, \
            RosHelper('test_detector') as ros:
        diags, detected = link_detector(ros)
        ros.wait_for_publishers('/shimmy/detected', timeout=30)
        ros.wait_for_publishers('/diagnostics', timeout=30)
        yield node, ros, diags, detected


def test_detector_gives_the_papers_verdict_for_every_hit(detector):
    node, ros, diags, detected = detector
    verdict_rec = ros.record(VERDICT_TOPIC, Float64MultiArray, qos=VERDICT_QOS, raw=False)
    hits = (1.0, 3.0)
    t, a, keep = synthetic_stream(14.5, hits, gap=(13.6, 5))
    # a rejected hit in between is never watched (it would supersede the second one)
    play(ros, t, a, keep, hits, rejected=(5.0,))

    def verdicts():
        return {v.t_hit: v for v in (decode_verdict(m.data) for m in verdict_rec.messages())}
    try:
        got = wait_until(lambda: (lambda v: v if len(v) == 2 else None)(verdicts()), 20,
                         f'verdicts for both hits on {VERDICT_TOPIC}')
    except AssertionError as e:
        last = diags.last()
        raise AssertionError(f'{e}: got {verdicts()}; last status '
                             f'{detector_values(last) if last else None}\n{node.output}')

    # The same criterion, offline, on the same samples (up to the next hit for the first).
    sel = t < hits[1]
    expected = [judge(t[sel], a[sel], hits[0]), judge(t[keep], a[keep], hits[1])]
    assert expected[0] is not None and not expected[0].shimmy
    assert expected[1] is not None and expected[1].shimmy
    for exp in expected:
        v = got[exp.t_hit]
        assert v.outcome == (OUTCOME_SHIMMY if exp.shimmy else OUTCOME_DECAYED), v
        assert v.hit_id == round(exp.t_hit * 1e3), v
        assert v.t_verdict == pytest.approx(exp.t_verdict, abs=1e-9), v
        assert v.amplitude == pytest.approx(exp.amplitude, rel=1e-9), v
        assert v.frequency == pytest.approx(exp.frequency, rel=1e-6), v
        assert v.roller_speed == 2.5, v
    decayed, shimmy = got[hits[0]], got[hits[1]]
    # decayed early: the envelope 10 exp(-t/0.2) falls below 1 m/s^2 after 0.46 s
    assert 0.4 < decayed.delay < 0.8, decayed
    # shimmy exactly ten simulated seconds after the hit (to one 1 ms sample)
    assert 10.0 - 1e-9 <= shimmy.delay <= 10.0 + 1.5 * DT, shimmy
    assert shimmy.amplitude == pytest.approx(5.0, rel=0.01)
    assert shimmy.frequency == pytest.approx(F_HZ, rel=0.01)
    assert shimmy.imu_lost == 0, shimmy     # the 5 samples left out come at 13.6 s

    # one Bool per verdict, in order; a late subscriber still gets the last one
    detected.wait_for_count(2)
    assert [m.data for m in detected.messages()] == [False, True]
    late = ros.record('/shimmy/detected', Bool, qos=LATCHED, raw=False)
    late.wait_for_count(1)
    assert late.messages()[0].data is True

    # the periodic status (1 Hz of wall time) after the end of the stream
    publish_clock(ros, 16.0)
    last = wait_until(lambda: next((v for v in map(detector_values, reversed(diags.messages()))
                                    if v and float(v['last_imu_stamp_s']) >= 14.5 - 1e-9),
                                   None), 10, 'a status after the end of the stream')
    # every sample from the first one the detector got (discovery may cost the first few)
    first = float(last['first_imu_stamp_s'])
    # by sequence numbers: the 5 never published are no loss
    assert last['imu_lost'] == '0', last
    assert first < 0.5, last
    assert int(last['imu_received']) == int((keep & (t >= first - 1e-9)).sum()), last
    periodic = [v for v in map(detector_values, diags.messages()) if v]
    assert len(periodic) >= 5 + 4, f'{len(periodic)} statuses for ~7 s of wall time'
    assert all(REQUIRED_DIAG_KEYS <= set(v) for v in periodic)
    assert last['hits'] == '2', last            # the rejected hit was not watched


def test_detector_window_shorter_than_the_stream_interval_is_an_error_not_a_crash(detector):
    node, ros, diags, _ = detector
    verdict_rec = ros.record(VERDICT_TOPIC, Float64MultiArray, qos=VERDICT_QOS, raw=False)
    assert ros.set_parameter('/shimmy_detector', 'window', 0.02).successful
    # a 40 ms stream (25 Hz): a 20 ms window holds one sample, no peak-to-peak
    t = np.round(np.arange(1, 151) * 0.04, 9)
    a = 5.0 * np.sin(2 * np.pi * 3.0 * t)
    play(ros, t, a, np.ones(t.size, bool), (2.0,), rate=200.0)
    err = diags.wait_for(lambda m: (lambda v: v is not None and v['_level'] == b'\x02'
                                    and 'window' in v['_message'])(detector_values(m)),
                         timeout=10, what='an ERROR status of the detector on the window')
    assert 'window=0.02 s holds fewer than 2 samples' in detector_values(err)['_message']
    time.sleep(1.0)
    assert verdict_rec.count == 0 and node.running, node.output


def test_detector_refuses_a_window_below_a_50_hz_period_at_start(ros_env):
    proc = NodeProcess('caster_bench', 'detector_node', params={'window': 0.0005},
                       env=ros_env, check_exit=False).start()
    assert proc.wait_exit() == 2, proc.output
    assert 'window' in proc.output and '0.0005' in proc.output and '0.02' in proc.output
    assert not tracebacks(proc.output), proc.output


def test_detector_rejects_bad_parameters_with_a_reason(detector):
    _, ros, _, _ = detector
    assert_rejected(ros, '/shimmy_detector', 'threshold', -1.0, '-1', '10000')
    assert_rejected(ros, '/shimmy_detector', 'threshold', 0.0, 'threshold=0', '(0, 10000]')
    assert_rejected(ros, '/shimmy_detector', 'duration', math.nan, 'duration', 'nan')
    assert_rejected(ros, '/shimmy_detector', 'window', 12.0, '12', '10')
    assert_rejected(ros, '/shimmy_detector', 'window', 10.0, 'window=10',
                    'shorter than duration=10')
    results = ros.set_parameters('/shimmy_detector', {'duration': 4.0})
    assert results[0].successful, results[0].reason
    assert_rejected(ros, '/shimmy_detector', 'window', 4.5, 'window=4.5', 'duration=4')
