"""/pendulum and /shimmy_detector as real executables on real DDS (no mocks).

Each node runs alone (resolved through the ament index as ``ros2 run`` does, on simulated
time); the test plays the rest of the bench with real publishers: ``/clock``, a synthetic
``/caster/imu`` stream stamped in simulated time and ``/pendulum/hit``. The detector's
verdicts are compared with :func:`caster_sim.shimmy.judge` on the very same samples, so the
node must agree with the paper's criterion to the sample.
"""

from __future__ import annotations

import math
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool, Float64, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

from caster_sim.shimmy import judge
from tests.integration._harness import NodeProcess, RosHelper, wait_until, tracebacks

HIT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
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

@pytest.fixture
def pendulum(ros_env):
    # lead_time 0.1 s (not the default 0.5 s): the numbers below are written for it
    with NodeProcess('caster_bench', 'pendulum_node',
                     params={'use_sim_time': True, 'lead_time': 0.1},
                     env=ros_env) as node, RosHelper('test_pendulum') as ros:
        ros.wait_for_service(Trigger, '/pendulum/fire')
        wait_until(lambda: ros.node.count_subscribers('/clock') >= 1, 30,
                   'the pendulum to subscribe /clock')
        _first_exchange(ros)
        yield node, ros


def _first_exchange(ros: RosHelper, attempts: int = 3) -> None:
    """One answered call before the test's own: right after discovery the server's reply
    writer may not have matched our reply reader yet, and DDS then drops the answer (a
    known race of ROS 2 services, seen once in CI under load). Before any /clock the
    pendulum refuses to fire, so asking again changes nothing."""
    for _ in range(attempts):
        try:
            ros.call(Trigger, '/pendulum/fire', timeout=5.0)
            return
        except AssertionError:
            continue
    raise AssertionError(f'/pendulum/fire never answered in {attempts} calls')


def set_sim_time(ros: RosHelper, t: float) -> None:
    """Publish /clock = t until the pendulum's clock has certainly taken it."""
    for _ in range(5):
        publish_clock(ros, t)
        time.sleep(0.05)


def test_pendulum_fires_once_per_swing_with_the_configured_pulse(pendulum):
    node, ros = pendulum
    refused = ros.call(Trigger, '/pendulum/fire')
    assert not refused.success and 'no simulated time' in refused.message, refused.message

    set_sim_time(ros, 5.0)
    unheard = ros.call(Trigger, '/pendulum/fire')
    assert not unheard.success and 'nobody subscribes' in unheard.message, unheard.message

    hits = ros.record('/pendulum/hit', Float64MultiArray, qos=HIT_QOS, raw=False)
    status = ros.record('/diagnostics', DiagnosticArray, qos=10, raw=False)
    ros.wait_for_publishers('/pendulum/hit')
    ros.wait_for_publishers('/diagnostics')

    def fire_once_heard():              # until the pendulum's side has matched us, too
        r = ros.call(Trigger, '/pendulum/fire')
        return r if r.success or 'nobody subscribes' not in r.message else None
    first = wait_until(fire_once_heard, 10, 'the pendulum to match the hit subscription')
    assert first.success, first.message
    assert 't_hit=5.100000' in first.message and 'simulated time' in first.message, \
        first.message
    assert 'announced to 1 subscriber(s)' in first.message, first.message
    hits.wait_for_count(1)
    msg = hits.messages()[0]
    assert list(msg.data) == pytest.approx([5.1, 0.010, 20.0], abs=1e-9)
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == \
        [('t_start_s,duration_s,peak_N', 3, 3)]
    swinging = status.wait_for(lambda m: any(st.name == 'pendulum' for st in m.status))
    values = {kv.key: kv.value for kv in swinging.status[0].values}
    assert (values['armed'], values['hits'], values['hit_subscribers']) == ('false', '1', '1')
    assert float(values['t_ready_s']) == pytest.approx(8.1, abs=1e-9), values

    again = ros.call(Trigger, '/pendulum/fire')
    assert not again.success
    assert 't_ready=8.100000' in again.message and 'simulated time' in again.message, \
        again.message
    time.sleep(0.3)
    assert hits.count == 1, 'a refused fire must not announce a hit'

    set_sim_time(ros, 8.05)                     # still within rearm_time (3 s) of 5.1
    assert not ros.call(Trigger, '/pendulum/fire').success

    results = ros.set_parameters('/pendulum', {'peak_force': 35.0, 'direction': -1,
                                               'duration': 0.02, 'lead_time': 0.5})
    assert all(r.successful for r in results), [r.reason for r in results]
    set_sim_time(ros, 8.2)
    second = ros.call(Trigger, '/pendulum/fire')
    assert second.success and 't_hit=8.700000' in second.message, second.message
    hits.wait_for_count(2)
    assert list(hits.messages()[1].data) == pytest.approx([8.7, 0.02, -35.0], abs=1e-9)


def test_pendulum_rejects_bad_parameters_with_a_reason(pendulum):
    _, ros = pendulum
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


def hit_msg(t_start: float) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='t_start_s,duration_s,peak_N', size=3,
                                          stride=3)]
    msg.data = [t_start, 0.010, 20.0]
    return msg


def play(ros: RosHelper, t, a, keep, hits, rate: float = 2000.0, lead: float = 0.1):
    """Publish the stream like the bench does: Imu per sample, /clock every 10 samples,
    each hit ``lead`` seconds ahead, /treadmill/speed every 100 samples; ``rate`` msgs/s."""
    imu_pub = ros.publisher('/caster/imu', Imu, IMU_QOS)
    hit_pub = ros.publisher('/pendulum/hit', Float64MultiArray, HIT_QOS)
    speed_pub = ros.publisher('/treadmill/speed', Float64, 10)
    m = Imu()
    m.header.frame_id = 'swivel_link'
    m.orientation_covariance[0] = -1.0
    m.linear_acceleration.z = 9.80665
    pending = sorted(hits)
    t0 = time.monotonic()
    for k in range(t.size):
        if pending and t[k] >= pending[0] - lead:
            hit_pub.publish(hit_msg(pending.pop(0)))
        if keep[k]:
            m.header.stamp = stamp(float(t[k]))
            m.linear_acceleration.y = float(a[k])
            imu_pub.publish(m)
        if k % 10 == 9:
            publish_clock(ros, float(t[k]))
            if k % 100 == 99:
                speed_pub.publish(Float64(data=2.5))
            ahead = t0 + (k + 1) / rate - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)


@pytest.fixture
def detector(ros_env):
    with NodeProcess('caster_bench', 'detector_node', params={'use_sim_time': True},
                     env=ros_env) as node, RosHelper('test_detector') as ros:
        diags = ros.record('/diagnostics', DiagnosticArray, qos=QoSProfile(
            depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=False)
        detected = ros.record('/shimmy/detected', Bool, qos=LATCHED, raw=False)
        pubs = [ros.publisher('/caster/imu', Imu, IMU_QOS),
                ros.publisher('/pendulum/hit', Float64MultiArray, HIT_QOS),
                ros.publisher('/treadmill/speed', Float64, 10),
                ros.publisher('/clock', Clock, 10)]
        # matched on the writers' side: what a message needs to reach the detector
        wait_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs), 30,
                   'the detector to match the test publishers')
        ros.wait_for_publishers('/shimmy/detected', timeout=30)
        ros.wait_for_publishers('/diagnostics', timeout=30)
        yield node, ros, diags, detected


def test_detector_gives_the_papers_verdict_for_every_hit(detector):
    node, ros, diags, detected = detector
    hits = (1.0, 3.0)
    t, a, keep = synthetic_stream(14.5, hits, gap=(13.6, 5))
    play(ros, t, a, keep, hits)

    def verdicts():
        out = {}
        for msg in diags.messages():
            v = detector_values(msg)
            if v and v['state'] in ('shimmy', 'decayed'):
                out.setdefault(float(v['t_hit_s']), v)
        return out
    try:
        got = wait_until(lambda: (lambda v: v if len(v) == 2 else None)(verdicts()), 20,
                         'verdicts for both hits on /diagnostics')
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
        assert v['state'] == ('shimmy' if exp.shimmy else 'decayed'), v
        assert float(v['verdict_time_s']) == pytest.approx(exp.t_verdict, abs=1e-9), v
        assert float(v['amplitude_mps2']) == pytest.approx(exp.amplitude, rel=1e-9), v
        assert float(v['frequency_hz']) == pytest.approx(exp.frequency, rel=1e-6), v
        assert float(v['roller_speed_mps']) == 2.5, v
        assert REQUIRED_DIAG_KEYS <= set(v), v
    decayed, shimmy = got[hits[0]], got[hits[1]]
    # decayed early: the envelope 10 exp(-t/0.2) falls below 1 m/s^2 after 0.46 s
    assert 0.4 < float(decayed['verdict_time_s']) - hits[0] < 0.8, decayed
    # shimmy exactly ten simulated seconds after the hit (to one 1 ms sample)
    assert 10.0 - 1e-9 <= float(shimmy['verdict_time_s']) - hits[1] <= 10.0 + 1.5 * DT, shimmy
    assert float(shimmy['amplitude_mps2']) == pytest.approx(5.0, rel=0.01)
    assert float(shimmy['frequency_hz']) == pytest.approx(F_HZ, rel=0.01)

    # one Bool per verdict, in order; a late subscriber still gets the last one
    detected.wait_for_count(2)
    assert [m.data for m in detected.messages()] == [False, True]
    late = ros.record('/shimmy/detected', Bool, qos=LATCHED, raw=False)
    late.wait_for_count(1)
    assert late.messages()[0].data is True

    # the periodic status (1 Hz of simulated time) after the end of the stream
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
    assert len(periodic) >= 14 + 4, f'{len(periodic)} statuses for ~15 s of simulated time'
    assert all(REQUIRED_DIAG_KEYS <= set(v) for v in periodic)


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
