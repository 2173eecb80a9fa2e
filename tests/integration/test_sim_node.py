"""/caster_sim on real DDS: the real `sim_node` executable, driven and checked with rclpy.

Every test starts the executable resolved through the ament index exactly as
`ros2 run caster_sim sim_node` does (tests/integration/_harness.py), on this run's isolated
ROS_DOMAIN_ID, and stops it with SIGINT expecting a clean exit. Nothing is mocked: the
Imu stream, /clock, the parameter services and the hit response are observed as any ROS
node would observe them. real_time_factor 3 keeps the tests fast and is also the factor
at which no Imu sample may be lost.
"""

from __future__ import annotations

import math
import os

from ament_index_python.packages import get_package_prefix, get_package_share_directory
import numpy as np
import pytest
from rcl_interfaces.srv import DescribeParameters
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from caster_sim.physics.inputs import HalfSinePulse
from caster_sim.physics.params import GRAVITY_MPS2, CasterParams, TABLE_II
from caster_sim.physics.simulate import Simulator, Trajectory, simulate
from caster_sim.ros.contract import (ACK_APPLIED, ACK_APPLIED_LATE, HIT_ACK_QOS, HIT_ACK_TOPIC,
                                     Hit, decode_ack, encode_hit)
from tests.integration._harness import (NodeProcess, RosHelper, STARTUP_TIMEOUT_S, tracebacks,
                                        wait_until)

RTF = 3.0
RATE = 1000
DT_NS = 1_000_000_000 // RATE
NODE = '/caster_sim'


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def start_sim(ros_env, **params) -> NodeProcess:
    return NodeProcess('caster_sim', 'sim_node', env=ros_env,
                       params={'real_time_factor': RTF, **params})


def diag_values(arr: DiagnosticArray, name: str = 'caster_sim'):
    for st in arr.status:
        if st.name == name:
            return st, {kv.key: kv.value for kv in st.values}
    return None, {}


def contiguous(stamps: list[int]) -> None:
    """Strictly increasing, exactly one sample period apart: nothing lost, nothing doubled."""
    d = np.diff(np.asarray(stamps, dtype=np.int64))
    assert d.size and (d > 0).all(), 'stamps not strictly increasing'
    bad = np.nonzero(np.abs(d - DT_NS) > 1)[0]
    assert not bad.size, (f'{bad.size} gaps in the Imu stream, first at stamp '
                          f'{stamps[bad[0]]} ns: step {d[bad[0]]} ns instead of {DT_NS} ns')
    assert len(stamps) == (stamps[-1] - stamps[0] + DT_NS // 2) // DT_NS + 1


def test_process_is_the_ament_index_executable(ros_env):
    """The started process is <prefix of caster_sim>/lib/caster_sim/sim_node (`ros2 run`).

    And it is the real node: /caster_sim appears in the ROS graph.
    """
    expected = os.path.join(get_package_prefix('caster_sim'), 'lib', 'caster_sim', 'sim_node')
    with start_sim(ros_env) as sim, RosHelper('test_resolve') as ros:
        assert sim.path == expected
        with open(f'/proc/{sim.proc.pid}/cmdline', 'rb') as f:
            argv = f.read().split(b'\0')
        assert expected.encode() in argv, argv
        wait_until(lambda: 'caster_sim' in ros.node.get_node_names(), STARTUP_TIMEOUT_S,
                   'node /caster_sim in the graph')


def _record_outputs(ros, clock_depth):
    """Record the simulator's four output topics; returns once the first Imu arrived."""
    imu = ros.record('/caster/imu', Imu)
    clock = ros.record('/clock', Clock, qos=clock_depth, raw=False)
    state = ros.record('/caster/state', JointState, qos=100)
    diag = ros.record('/diagnostics', DiagnosticArray, qos=10, raw=False)
    imu.wait_for_count(1, STARTUP_TIMEOUT_S)
    return imu, clock, state, diag


def test_imu_stream_rate_frame_rep145_and_no_loss(ros_env):
    with start_sim(ros_env) as sim, RosHelper('test_imu') as ros:
        imu, clock, state, diag = _record_outputs(ros, clock_depth=10)
        imu.wait_for_count(3 * RATE + 200, timeout=20.0)     # > 3 simulated seconds
        items = imu.items()
        msgs = [m for _, m in items]
        stamps = [stamp_ns(m) for m in msgs]

        # no sample lost or repeated at real_time_factor 3, stamps 1/imu_rate_hz apart
        contiguous(stamps)
        # count per simulated second == imu_rate_hz (every whole second in the record)
        secs = np.asarray(stamps) // 1_000_000_000
        whole = [s for s in np.unique(secs)[1:-1]]
        assert whole, 'the record holds no whole simulated second'
        for s in whole:
            assert (secs == s).sum() == RATE, f'{(secs == s).sum()} samples in second {s}'
        # paced at real_time_factor: simulated span over wall span of arrival
        wall = items[-1][0] - items[0][0]
        rtf = (stamps[-1] - stamps[0]) * 1e-9 / wall
        assert 0.75 * RTF < rtf < 1.25 * RTF, f'paced at {rtf:.2f}, not {RTF}'

        # frame and REP-145 fields; at rest (speed 0, no hit) only gravity, on +z
        for m in msgs:
            assert m.header.frame_id == 'swivel_link'
            assert m.orientation_covariance[0] == -1.0
        m = msgs[-1]
        assert list(m.orientation_covariance[1:]) == [0.0] * 8
        assert list(m.linear_acceleration_covariance) == [0.0] * 9     # unknown (no noise)
        assert list(m.angular_velocity_covariance) == [0.0] * 9
        assert all((x.linear_acceleration.x, x.linear_acceleration.y, x.linear_acceleration.z)
                   == (0.0, 0.0, GRAVITY_MPS2) for x in msgs)
        assert all((x.angular_velocity.x, x.angular_velocity.y, x.angular_velocity.z)
                   == (0.0, 0.0, 0.0) for x in msgs)

        # /clock advances, and each value is the time of a published sample (end of a chunk)
        clocks = [c.clock.sec * 1_000_000_000 + c.clock.nanosec for c in clock.messages()]
        assert len(clocks) > 10 and all(b >= a for a, b in zip(clocks, clocks[1:]))
        assert clocks[-1] - clocks[0] > 1_000_000_000
        inside = [c for c in clocks if stamps[0] <= c <= stamps[-1]]
        assert inside and set(inside) <= set(stamps)

        # /caster/state: at state_rate_hz (100) on multiples of 10 ms, contract layout
        st = state.messages()
        assert len(st) > 100
        st_ns = np.array([stamp_ns(s) for s in st])
        assert (np.diff(st_ns) == 10_000_000).all()
        assert (st_ns % 10_000_000 == 0).all()
        assert list(st[-1].name) == ['theta', 'y_A', 'beta', 'x_A']
        assert math.isnan(st[-1].velocity[2]) and st[-1].velocity[3] == 0.0

        # routine diagnostics: running, OK
        arr = diag.wait_for(lambda a: diag_values(a)[0] is not None, timeout=5.0)
        status, values = diag_values(arr)
        assert status.level == b'\x00', status
        assert values['state'] == 'running' and float(values['real_time_factor']) == RTF
    assert not tracebacks(sim.output), sim.output


def test_parameters_validated_and_applied(ros_env):
    """Startup: a case file plus an explicit r_a (explicit wins); run time: checked values.

    Bad values are rejected with a reason naming the value, nothing changed; good values
    applied.
    """
    case4 = os.path.join(get_package_share_directory('caster_sim'), 'config', 'case4.yaml')
    e4, r4, i4 = TABLE_II[4]
    with NodeProcess('caster_sim', 'sim_node', env=ros_env, params_files=[case4],
                     params={'real_time_factor': RTF, 'r_a': 0.012}) as sim, \
            RosHelper('test_params') as ros:
        names = ['case', 'eccentric_length', 'r_a', 'I_C', 'm_C', 'K_Ay']
        ros.wait_for_service(DescribeParameters, f'{NODE}/describe_parameters')
        before = ros.get_parameters(NODE, names)
        assert before == {'case': 4, 'eccentric_length': e4, 'r_a': 0.012, 'I_C': i4,
                          'm_C': 0.709, 'K_Ay': 32400.0}

        bad = [('m_C', math.nan, 'nan'), ('m_C', -1.0, '-1'), ('m_C', 0.0, 'm_C=0'),
               ('r_a', 0.04, '0.04'), ('r_a', 0.04, 'eccentric'), ('case', 8, '8'),
               ('imu_rate_hz', 0, '0'), ('state_rate_hz', 5000, '5000'),
               ('real_time_factor', 0.0, '0')]
        for name, value, must_say in bad:
            r = ros.set_parameter(NODE, name, value)
            assert not r.successful, f'{name}={value} was accepted'
            assert must_say in r.reason and name in r.reason, (name, value, r.reason)
        assert ros.get_parameters(NODE, names) == before

        # descriptors: unit in the description, range from SPECS
        d = ros.call(DescribeParameters, f'{NODE}/describe_parameters',
                     DescribeParameters.Request(names=['K_Ay', 'case'])).descriptors
        assert '[N/m]' in d[0].description and d[0].floating_point_range[0].to_value == 1e9
        assert (d[1].integer_range[0].from_value, d[1].integer_range[0].to_value) == (1, 7)

        # good values: accepted, visible, and in effect (the simulator's case on /diagnostics)
        assert ros.set_parameter(NODE, 'm_C', 0.8).successful
        assert ros.set_parameter(NODE, 'W', 60).successful      # an integer, as ros2 param set
        assert ros.get_parameters(NODE, ['m_C', 'W']) == {'m_C': 0.8, 'W': 60.0}
        diag = ros.record('/diagnostics', DiagnosticArray, qos=10, raw=False)
        r = ros.set_parameter(NODE, 'case', 7)
        assert r.successful, r.reason
        e7, r7, i7 = TABLE_II[7]
        assert ros.get_parameters(NODE, ['case', 'eccentric_length', 'r_a', 'I_C']) == \
            {'case': 7, 'eccentric_length': e7, 'r_a': r7, 'I_C': i7}
        diag.wait_for(lambda a: diag_values(a)[1].get('case') == '7', timeout=5.0,
                      what='/diagnostics reporting case 7')
    assert 'parameters changed: case=7' in sim.output


def test_bad_startup_parameter_stops_the_node(ros_env):
    proc = NodeProcess('caster_sim', 'sim_node', env=ros_env, params={'r_a': 0.05},
                       check_exit=False).start()
    rc = proc.wait_exit()
    assert rc == 2, proc.output
    assert 'r_a=0.05' in proc.output and 'eccentric_length=0.02' in proc.output
    assert not tracebacks(proc.output), proc.output


def hit_message(t_start: float, duration: float, peak: float,
                hit_id: float = 1.0) -> Float64MultiArray:
    return encode_hit(Hit(t_start, duration, peak, hit_id))


def test_hit_response_starts_exactly_at_t_start_and_matches_offline_physics(ros_env):
    """A hit on /pendulum/hit acts from its exact t_start, and the response is the physics core's.

    t_start is off the sample grid here; the published response is the offline Simulator
    advanced in the same chunks (the chunk ends are the /clock values), and close to a
    one-shot simulate() with the same pulse.
    """
    speed, peak, duration = 1.0, 20.0, 0.010
    with start_sim(ros_env) as sim, RosHelper('test_hit') as ros:
        imu, clock, state, diag = _record_outputs(ros, clock_depth=100)
        ros.publish('/treadmill/speed', Float64(data=-1.0))       # rejected, logged
        ros.publish('/treadmill/speed', Float64(data=speed))
        s = state.wait_for(lambda m: m.velocity[3] == speed, timeout=10.0,
                           what='the roller speed reaching the simulator')
        t_speed = stamp_ns(s) * 1e-9
        # off the sample grid on purpose: 0.4 of a sample after a sample time
        t_start = math.floor(t_speed) + 1.5 + 0.4 / RATE
        acks = ros.record(HIT_ACK_TOPIC, Float64MultiArray, qos=HIT_ACK_QOS, raw=False)
        acks.wait_for_publishers()
        ros.publish('/pendulum/hit', hit_message(t_start, duration, peak))
        acks.wait_for_count(1)
        assert decode_ack(acks.messages()[0].data) == \
            decode_ack([1.0, ACK_APPLIED, t_start, duration, peak, t_start])
        t_end = t_start + 0.6
        imu.wait_for_last(lambda m: stamp_ns(m) * 1e-9 >= t_end, timeout=10.0,
                          what=f'Imu samples up to t={t_end:.3f} s')
        msgs = imu.messages()
        stamps = np.array([stamp_ns(m) for m in msgs])
        contiguous(list(stamps))
        t = stamps * 1e-9
        acc = np.array([[m.linear_acceleration.x, m.linear_acceleration.y] for m in msgs])

        # nothing before t_start; the first sample after t_start already responds
        before = t < t_start
        assert before.sum() > RATE // 2 and (acc[before] == 0.0).all()
        first = int(np.argmax(~before))
        assert t[first] - t_start == pytest.approx(0.6 / RATE, abs=1e-9)
        assert acc[first, 1] != 0.0 and abs(acc[first:first + 20, 1]).max() > 1.0

        # replay offline: same Simulator, same chunks, from a chunk end before the hit
        # (the state is exactly zero there: nothing but the hit moves the caster sideways)
        ends = np.array([c.clock.sec * 1_000_000_000 + c.clock.nanosec
                         for c in clock.messages()])
        ends = ends[ends <= stamps[-1]]
        k0 = int(np.nonzero(ends < t_start * 1e9)[0][-1])
        assert ends[k0] * 1e-9 > t_speed + 0.1
        sim_off = Simulator(CasterParams(), t0=ends[k0] * 1e-9)
        sim_off.schedule_pulse(HalfSinePulse(t_start=t_start, peak=peak, duration=duration))
        parts = [sim_off.advance(int(round((b - a) / DT_NS)), speed, speed)
                 for a, b in zip(ends[k0:], ends[k0 + 1:])]
        replay = Trajectory.concatenate(parts)
        i0 = int(np.searchsorted(stamps, ends[k0])) + 1
        mine = acc[i0:i0 + len(replay)]
        assert len(mine) == len(replay) > 400
        np.testing.assert_array_equal(np.rint(replay.t * 1e9).astype(np.int64),
                                      stamps[i0:i0 + len(replay)])
        # equal up to the Newton tolerance: the node's chunk start times are sums of
        # sample periods, the replay's come from integer nanoseconds (1e-16 s apart)
        np.testing.assert_allclose(mine, replay.a_caster, rtol=1e-6,
                                   atol=1e-6 * abs(replay.a_caster).max())

        # and the one-shot simulate() from t = 0 with the same pulse agrees over the first
        # 50 ms of the response (later the physics core's result depends on where its steps
        # break, and the chunk ends are breakpoints: see the report on the integrator)
        ref = simulate(CasterParams(), speed=speed, duration=round(t[-1], 6),
                       pulses=[HalfSinePulse(t_start=t_start, peak=peak, duration=duration)])
        ref_ns = np.rint(ref.t * 1e9).astype(np.int64)
        idx = np.searchsorted(ref_ns, stamps)
        assert (ref_ns[idx] == stamps).all()
        early = (t < t_start + 0.05)
        scale = abs(ref.a_caster[idx][early]).max()
        np.testing.assert_allclose(acc[early], ref.a_caster[idx][early], rtol=0,
                                   atol=0.01 * scale)

        # a hit already in the simulated past: applied now, with a warning on /diagnostics
        ros.publish('/pendulum/hit', hit_message(0.5, duration, peak, hit_id=2.0))
        arr = diag.wait_for(lambda a: diag_values(a)[1].get('late_hits') == '1', timeout=5.0,
                            what='/diagnostics reporting the late hit')
        status, values = diag_values(arr)
        assert status.level == b'\x01' and 'applied late' in status.message
        sim.wait_for_output(r'hit 2 applied late at t=.* its t_start=0\.500000 s had passed',
                            timeout=5.0)
        acks.wait_for_count(2)
        late = decode_ack(acks.messages()[1].data)
        assert (late.hit_id, late.status, late.t_requested) == (2.0, ACK_APPLIED_LATE, 0.5)
        assert late.t_applied > t_end, late

        # reset: back to straight running, the stream goes on without a gap in time
        r = ros.call(Trigger, f'{NODE}/reset')
        assert r.success and 'reset' in r.message
        n = imu.count
        imu.wait_for_count(n + 500, timeout=10.0)
        contiguous([stamp_ns(m) for m in imu.messages()])
    assert 'ignored roller speed -1.0 m/s' in sim.output


def test_noise_is_seeded_and_reported_in_the_covariances(ros_env):
    """accel/gyro noise std > 0: covariance diagonals = std^2, and the noise has that std.

    Two nodes with the same seed publish the same noise on the same samples (two nodes at
    once, the second one remapped).
    """
    noise = {'accel_noise_std': 0.1, 'gyro_noise_std': 0.01, 'noise_seed': 42,
             'real_time_factor': 1.0}
    other = ['-r', '__node:=caster_sim_b', '-r', '/caster/imu:=/b/imu', '-r', '/clock:=/b/clock',
             '-r', '/caster/state:=/b/state', '-r', '/diagnostics:=/b/diagnostics']
    with NodeProcess('caster_sim', 'sim_node', env=ros_env, params=noise), \
            NodeProcess('caster_sim', 'sim_node', env=ros_env, params=noise, args=other), \
            RosHelper('test_noise') as ros:
        a, b = ros.record('/caster/imu', Imu), ros.record('/b/imu', Imu)
        a.wait_for_count(1, STARTUP_TIMEOUT_S)
        b.wait_for_count(1, STARTUP_TIMEOUT_S)
        a.wait_for_count(a.count + 1500, timeout=10.0)
        b.wait_for_count(b.count + 1500, timeout=10.0)
        runs = []
        for rec in (a, b):
            msgs = rec.messages()
            contiguous([stamp_ns(m) for m in msgs])
            runs.append({stamp_ns(m): m for m in msgs})
        m = msgs[-1]
        assert list(m.linear_acceleration_covariance) == pytest.approx(
            [0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.01], abs=1e-15)
        assert list(m.angular_velocity_covariance) == pytest.approx(
            [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4], abs=1e-15)
        acc = np.array([[x.linear_acceleration.x, x.linear_acceleration.y,
                         x.linear_acceleration.z - GRAVITY_MPS2] for x in msgs])
        gyro = np.array([[x.angular_velocity.x, x.angular_velocity.y, x.angular_velocity.z]
                         for x in msgs])
        assert acc.std(axis=0) == pytest.approx([0.1] * 3, rel=0.15)
        assert gyro.std(axis=0) == pytest.approx([0.01] * 3, rel=0.15)
        common = sorted(set(runs[0]) & set(runs[1]))
        assert len(common) > 500
        for k in common:
            assert runs[0][k].linear_acceleration == runs[1][k].linear_acceleration
            assert runs[0][k].angular_velocity == runs[1][k].angular_velocity


def test_state_history_spans_the_imu_history():
    """/caster/state keeps (and its readers take) at least the Imu history's simulated seconds.

    At every state_rate_hz <= imu_rate_hz the node accepts: a catch-up burst that the Imu
    history absorbs loses no state either.
    """
    from caster_sim.ros.sim_params import declarations as _declarations
    from caster_sim.ros.contract import IMU_QOS, STATE_QOS
    ranges = {d.name: d.descriptor.integer_range[0] for d in _declarations()
              if d.name in ('imu_rate_hz', 'state_rate_hz')}
    for imu_rate in (ranges['imu_rate_hz'].from_value, 1000, ranges['imu_rate_hz'].to_value):
        for state_rate in (ranges['state_rate_hz'].from_value, 100, imu_rate):
            if state_rate > imu_rate:
                continue
            assert STATE_QOS.depth / state_rate >= IMU_QOS.depth / imu_rate, \
                (imu_rate, state_rate)


def test_a_rate_change_during_a_pulse_keeps_the_pulse_and_the_simulation_going(ros_env):
    """imu_rate_hz 1000 -> 100 while a 1 s pulse acts: it acts on, /clock goes on.

    The response after the change is the offline physics with the whole pulse, read at the
    new 10 ms samples (before the hit the caster runs exactly straight, so an offline run
    from any earlier time is the same).
    """
    # at real time, so that the parameter call surely lands inside the pulse under load
    speed, peak, duration = 1.0, 20.0, 1.0
    with start_sim(ros_env, real_time_factor=1.0) as sim, \
            RosHelper('test_rate_change') as ros:
        imu, clock, state, diag = _record_outputs(ros, clock_depth=100)
        ros.publish('/treadmill/speed', Float64(data=speed))
        s = state.wait_for(lambda m: m.velocity[3] == speed, timeout=10.0,
                           what='the roller speed reaching the simulator')
        t_start = math.ceil(stamp_ns(s) * 1e-6 + 1000.0) * 1e-3
        acks = ros.record(HIT_ACK_TOPIC, Float64MultiArray, qos=HIT_ACK_QOS, raw=False)
        acks.wait_for_publishers()
        ros.publish('/pendulum/hit', hit_message(t_start, duration, peak))
        acks.wait_for_count(1)
        assert decode_ack(acks.messages()[0].data).status == ACK_APPLIED
        imu.wait_for_last(lambda m: stamp_ns(m) * 1e-9 >= t_start + 0.1, timeout=10.0,
                          what='Imu samples inside the pulse')
        r = ros.set_parameters(NODE, {'imu_rate_hz': 100})
        assert r[0].successful, r[0].reason
        t_end = t_start + duration + 0.3
        imu.wait_for_last(lambda m: stamp_ns(m) * 1e-9 >= t_end, timeout=20.0,
                          what=f'Imu samples up to t={t_end:.3f} s after the change')
        msgs = imu.messages()
        t = np.array([stamp_ns(m) for m in msgs]) * 1e-9
        a_y = np.array([m.linear_acceleration.y for m in msgs])
        steps = np.round(np.diff(t) * 1e3, 6)
        coarse = np.nonzero(steps == 10.0)[0]
        assert coarse.size > 20 and set(steps[coarse[0]:]) == {10.0}, set(steps)
        t_change = t[coarse[0]]
        assert t_start + 0.1 <= t_change < t_start + duration, t_change
        late = (t > t_change) & (t <= t_end)
        ref = Simulator(CasterParams(), t0=t_start - 0.1)
        ref.schedule_pulse(HalfSinePulse(t_start=t_start, peak=peak, duration=duration))
        off = ref.advance(int(round((t_end - t_start + 0.1) / 1e-3)), speed)
        want = np.interp(t[late], off.t, off.y_A_ddot)
        assert np.abs(a_y[late] - want).max() <= 1e-3 * np.abs(off.y_A_ddot).max()
        # its status after the pulse: not ERROR (a stuck or failed simulator)
        st = diag_values(diag.wait_for_last(
            lambda m: float(diag_values(m)[1].get('sim_time_s', '-inf')) >= t_end,
            timeout=10.0, what='a /diagnostics status after the pulse'))[0]
        level = st.level if isinstance(st.level, int) else int.from_bytes(st.level, 'little')
        assert level < 2, st
    assert 'Traceback' not in sim.output and 'lies before' not in sim.output, sim.output
