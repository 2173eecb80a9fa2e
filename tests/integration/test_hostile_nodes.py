"""Each node against a hostile user, one start of each node per table, many cases per start.

Bad parameters at run time, bad messages, service abuse, SIGSTOP/SIGCONT, a peer restarted.

Every case must end as the project promises: a parameter refused with the reason naming the
value (or the name), a bad message ignored with a warning or answered as rejected, every
service call answered, the node running on (and exiting 0 on SIGINT without a traceback).
Real executables (resolved as ``ros2 run`` does) on real DDS.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from caster_sim.physics.params import value_text
from caster_sim.ros.contract import (
    CLOCK_TOPIC, DETECTOR_STATE_QOS, DETECTOR_STATE_TOPIC, FIRE_SERVICE, HIT_ACK_QOS,
    HIT_ACK_TOPIC, HIT_QOS, HIT_TOPIC, IMU_TOPIC, PENDULUM_STATE_QOS, PENDULUM_STATE_TOPIC,
    RESET_SERVICE, SERVICE_QOS, SPEED_TOPIC, STATE_TOPIC, SWIVEL_TORQUE_QOS,
    SWIVEL_TORQUE_TOPIC, decode_ack, decode_detector_state, decode_pendulum_state)
from tests.integration._harness import (NodeProcess, RosHelper, STARTUP_TIMEOUT_S,
                                        tracebacks, wait_until)
from tests.integration.test_swivel_loop import command

DIAG_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
NOTICE_S = 2.0        # a fault is on /diagnostics within this many wall seconds
SIGINT_S = 5.0        # a node ends this long after SIGINT at the latest

# (parameter, value, text the reason must hold). Every row is refused, nothing changes.
SIM_PARAMS = [
    ('m_C', -1.0, None), ('m_C', math.nan, None), ('m_C', math.inf, None),
    ('m_C', 'heavy', "m_C='heavy'"), ('m_C', [1.0, 2.0], 'm_C=[1.0, 2.0]'), ('m_C', 0.0, None),
    ('I_C', 2.0, None), ('r_a', 0.4, 'r_a=0.4 m must lie inside the eccentric length'),
    ('eccentric_length', 0.0, None), ('W', -57.7, None), ('K_Ay', 1e10, None),
    ('K', 0.0, None), ('mu_S', 6.0, None), ('eps_v', 0.0, None), ('c_A', -0.1, None),
    ('mu_theta', 1.5, None), ('l_N', 11.0, None), ('mu_R', math.nan, None),
    ('case', 8, None), ('case', 0, None), ('case', 1.5, 'case=1.5'), ('case', True, 'case=True'),
    ('imu_rate_hz', 5, None), ('imu_rate_hz', 20000, None),
    ('state_rate_hz', 2000, 'state_rate_hz=2000 Hz must not exceed imu_rate_hz=1000 Hz'),
    ('real_time_factor', 0.0, None), ('real_time_factor', 1e9, None),
    ('real_time_factor', 100.0001, None), ('noise_seed', 2147483648, None),
    ('noise_seed', -1, None), ('accel_noise_std', -1.0, None),
    ('gyro_noise_std', math.inf, None), ('wait_for_subscribers', 1000, None),
    ('delay_s', 1e-9, 'shorter than the shortest delay modelled'), ('delay_s', 0.2, None),
    ('torque_limit_nm', 0.0, None), ('bandwidth_hz', -1.0, None),
    ('command_timeout_s', 0.0, None), ('loop_mode', 'lockstep', 'read-only'),
    ('control_rate_hz', 5, 'read-only'), ('publish_clock', 'yes', "publish_clock='yes'"),
    ('m_c', 1.0, "m_c (not a parameter of /caster_sim; did you mean 'm_C'?)"),
]
BAD_SPEEDS = [math.nan, -math.inf, math.inf, -1.0, 16.0, 1e300, -0.0001]
BAD_TORQUES = [(1e4, 'out of range'), (1e6, 'out of range'), (1e8, 'out of range'),
               (1e300, 'out of range'), (-1e6, 'out of range'), (math.nan, 'non-finite'),
               (-math.inf, 'non-finite')]
BAD_HITS = [[], [1.0], [1.0, 0.01, 20.0], [1.0, 0.01, 20.0, 1.0, 5.0], [math.nan] * 4,
            [1.0, 0.01, 20.0, -1.0], [1.0, 0.01, 20.0, 1.5], [1e300, 0.01, 20.0, 9.0],
            [1.0, 0.0, 20.0, 10.0], [1.0, 2.0, 20.0, 11.0], [1.0, 0.01, 1e5, 12.0],
            [1.0, 0.01, -math.inf, 13.0], [1.0] * 1000]
PENDULUM_PARAMS = [
    ('peak_force', 0.0, None), ('peak_force', -20.0, None), ('peak_force', math.nan, None),
    ('peak_force', 1e5, None), ('duration', 0.0, None), ('duration', 2.0, None),
    ('direction', 0, None), ('direction', 2, None), ('direction', 1.0, 'direction=1.0'),
    ('rearm_time', -1.0, None), ('lead_time', 61.0, None), ('ack_timeout', 0.0, None),
    ('peak', 20.0, "peak (not a parameter of /pendulum; did you mean 'peak_force'?)"),
]
TREADMILL_PARAMS = [
    ('speed', -1.0, None), ('speed', 16.0, None), ('speed', math.nan, None),
    ('speed', 'fast', "speed='fast'"), ('max_speed', 0.0, None), ('acceleration', 0.0, None),
    ('acceleration', math.inf, None), ('publish_rate_hz', 0.0, None),
    ('publish_rate_hz', 2000.0, None), ('sped', 1.0, "did you mean 'speed'?"),
]
DETECTOR_PARAMS = [
    ('threshold', 0.0, None), ('threshold', math.nan, None), ('duration', 0.0, None),
    ('window', 0.001, None), ('window', 20.0, None), ('windw', 0.5, "'window'"),
]
RECORDER_PARAMS = [
    ('output_dir', '/', 'read-only'), ('flush_period', 0.0, 'flush_period'),
    ('queue_depth', 0, 'queue_depth'), ('topics', ['/a'], 'read-only'),
    ('bag_nam', 'x', "did you mean 'bag_name'?"),
]
DAMPER_PARAMS = [
    ('gain', -1.0, None), ('gain', 100.0001, None), ('yaw_gain', math.nan, None),
    ('torque_limit_nm', 0.0, None), ('torque_limit_nm', -math.inf, None),
    ('gian', 1.0, "did you mean 'gain'?"),
]
RIG_PARAMS = [
    ('imu_rate_hz', 0, None), ('real_time_factor', -1.0, None), ('noise_seed', -5, None),
    ('m_P', -1.0, None), ('m_p', 1.0, "did you mean 'm_P'?"),
]


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def statuses(diag, name: str) -> list:
    """Every status ``name`` received so far, oldest first."""
    return [st for arr in diag.messages() for st in arr.status if st.name == name]


def values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def refused(ros: RosHelper, node: str, rows, proc: NodeProcess) -> int:
    """Set every row (each on its own, as ros2 param set); assert each refused, with its reason.

    Returns the rows refused. The node is still running afterwards.
    """
    for name, value, text in rows:
        r = ros.set_parameter(node, name, value)
        assert not r.successful, f'{node}: {name}={value!r} was accepted'
        # the value must be named exactly (as repr or as params.value_text gives it), or the text
        said = [text] if text else [repr(value), value_text(value), str(value)]
        assert any(t in r.reason for t in said), f'{node}: {name}={value!r}: {r.reason!r}'
    assert proc.running, proc.output
    return len(rows)


def stop_clean(proc: NodeProcess) -> float:
    """SIGINT; the wall time to the exit (asserting < SIGINT_S, code 0, no traceback)."""
    t0 = time.monotonic()
    rc = proc.stop(timeout=SIGINT_S)
    took = time.monotonic() - t0
    assert rc == 0, f'{proc.name} exited with {rc} {took:.1f} s after SIGINT\n{proc.output}'
    assert not tracebacks(proc.output), proc.output
    return took


def pause(*procs: NodeProcess, seconds: float = 1.5) -> int:
    """SIGSTOP the nodes for ``seconds``, then SIGCONT; return the cases tried (one per node).

    The stop is the fault itself, longer than the 1 s after which a silent simulator counts
    as gone.
    """
    for proc in procs:
        os.kill(proc.proc.pid, signal.SIGSTOP)
    time.sleep(seconds)
    for proc in procs:
        os.kill(proc.proc.pid, signal.SIGCONT)
    return len(procs)


def test_sim_node_survives_every_hostile_input_and_a_torque_it_cannot_follow(ros_env):
    """Parameters, speeds, hits, torques, resets, SIGSTOP; a runaway ends diverged in 2 s.

    The issue's hang: one torque of 1e6 N m stopped /clock and /diagnostics for good and
    SIGINT was ignored. A command beyond +-1000 N m is now refused (out of range); a
    torque within it that the integrator cannot follow (1000 N m without swivel damping)
    is "diverged" on /diagnostics within 2 s, /clock goes on, and SIGINT ends the node.
    """
    with NodeProcess('caster_sim', 'sim_node', env=ros_env, check_exit=False) as sim, \
            RosHelper('hostile_sim') as ros:
        diag = ros.record('/diagnostics', DiagnosticArray, qos=DIAG_QOS, raw=False)
        imu = ros.record(IMU_TOPIC, Imu)
        acks = ros.record(HIT_ACK_TOPIC, Float64MultiArray, qos=HIT_ACK_QOS, raw=False)
        clock = ros.record(CLOCK_TOPIC, Clock, qos=10, raw=False)
        # the writers first: a message sent before the reader's side matched is lost
        for topic, qos in ((SPEED_TOPIC, 10), (HIT_TOPIC, HIT_QOS)):
            ros.publisher(topic, Float64 if topic == SPEED_TOPIC else Float64MultiArray, qos)
        pub = ros.publisher(SWIVEL_TORQUE_TOPIC, WrenchStamped, SWIVEL_TORQUE_QOS)
        imu.wait_for_count(100, timeout=STARTUP_TIMEOUT_S)
        tried = refused(ros, '/caster_sim', SIM_PARAMS, sim)
        assert ros.get_parameters('/caster_sim', ['m_C'])['m_C'] == 0.709

        # the roller speed: ignored with a warning, never taken
        for v in BAD_SPEEDS:
            ros.publish(SPEED_TOPIC, Float64(data=v))
        tried += len(BAD_SPEEDS)
        sim.wait_for_output(r'ignored roller speed nan m/s on /treadmill/speed', 10)
        n = len(statuses(diag, 'caster_sim'))
        wait_until(lambda: len(statuses(diag, 'caster_sim')) > n, 5, 'a status')
        assert values(statuses(diag, 'caster_sim')[-1])['speed_target_mps'] == '0'

        # hits of every wrong shape: each answered as rejected (malformed, range, horizon)
        for data in BAD_HITS:
            msg = Float64MultiArray()
            msg.data = data
            ros.publish(HIT_TOPIC, msg, qos=HIT_QOS)
        acks.wait_for_count(len(BAD_HITS), timeout=10)    # every one answered
        assert not any(decode_ack(m.data).applied for m in acks.messages())
        tried += len(BAD_HITS)

        # torque commands beyond the model's range or not finite: refused, counted
        wait_until(lambda: pub.get_subscription_count() >= 1, 10, 'the simulator')
        for torque, _ in BAD_TORQUES:
            pub.publish(command(stamp_ns(imu.last()), torque))
        tried += len(BAD_TORQUES)
        want = f'non-finite 2, out of range {len(BAD_TORQUES) - 2}'
        wait_until(lambda: want in values(statuses(diag, 'caster_sim')[-1]).get(
            'commands_ignored_by_reason', ''), 5, f'ignored commands counted: {want}')
        assert 'diverged' not in statuses(diag, 'caster_sim')[-1].message

        # a burst of resets: every call answered
        cli = ros.node.create_client(Trigger, RESET_SERVICE, qos_profile=SERVICE_QOS)
        assert cli.wait_for_service(timeout_sec=10)
        futures = [cli.call_async(Trigger.Request()) for _ in range(50)]
        wait_until(lambda: all(f.done() for f in futures), 20, '50 reset answers')
        assert all(f.result().success for f in futures)
        tried += 50

        # SIGSTOP: it resumes, catches up, no sample lost or doubled
        pause(sim)
        k = imu.count
        imu.wait_for_count(k + 1000, timeout=20)
        stamps = [stamp_ns(m) for m in imu.messages()]
        assert sorted(set(stamps)) == stamps, 'an Imu sample doubled or out of order'
        tried += 1

        # a torque it cannot follow: no swivel damping, 1000 N m -> diverged within 2 s
        assert ros.set_parameter('/caster_sim', 'c_A', 0.0).successful
        t0 = time.monotonic()
        pub.publish(command(stamp_ns(imu.last()), 1000.0))
        wait_until(lambda: 'diverged' in statuses(diag, 'caster_sim')[-1].message,
                   NOTICE_S, 'diverged on /diagnostics')
        took = time.monotonic() - t0
        st = statuses(diag, 'caster_sim')[-1]
        assert 'faster than the model can follow' in st.message, st.message
        assert values(st)['state'] == 'diverged'
        c = clock.count
        clock.wait_for_count(c + 10, timeout=5)      # /clock goes on while diverged
        tried += 1

        # reset: running again
        assert ros.set_parameter('/caster_sim', 'c_A', 0.0139).successful
        pub.publish(command(stamp_ns(imu.last()) + 1, 0.0))
        assert ros.call(Trigger, RESET_SERVICE).success
        k = imu.count
        imu.wait_for_count(k + 100, timeout=10)
        print(f'\nsim_node: {tried} hostile cases handled; a runaway torque diverged '
              f'{took:.2f} s after its command; SIGINT took {stop_clean(sim):.2f} s')


def _pendulum_ready(ros, acks):
    """Call fire until one is applied (the bench coming up refuses at first)."""
    def applied():
        r = ros.call(Trigger, FIRE_SERVICE, timeout=10)
        return r.success
    wait_until(applied, STARTUP_TIMEOUT_S, 'a first applied fire', interval=0.5)


def test_pendulum_answers_a_burst_of_fire_calls_and_survives_hostile_input(ros_env):
    """300 concurrent /pendulum/fire calls: every one answered, exactly one hit applied.

    The issue saw 14 of 50 answered (the request queue held 10, the service waited for
    each fire's acknowledgement). Then bad parameters, malformed acks, SIGSTOP, and a
    simulator restart (the pendulum re-arms).
    """
    pend = NodeProcess('caster_bench', 'pendulum_node', env=ros_env, check_exit=False)
    sim = NodeProcess('caster_sim', 'sim_node', env=ros_env, check_exit=False)
    with pend, sim, RosHelper('hostile_pendulum') as ros:
        acks = ros.record(HIT_ACK_TOPIC, Float64MultiArray, qos=HIT_ACK_QOS, raw=False)
        state = ros.record(PENDULUM_STATE_TOPIC, Float64MultiArray, qos=PENDULUM_STATE_QOS,
                           raw=False)
        state.wait_for_last(lambda m: (lambda p: p.armed and p.hit_subscribers >= 1)(
            decode_pendulum_state(m.data)), timeout=STARTUP_TIMEOUT_S,
            what='the pendulum armed, the simulator subscribed')
        # one hit, then it swings for the rest of the test: exactly one call is applied
        assert ros.set_parameter('/pendulum', 'rearm_time', 600.0).successful
        cli = ros.node.create_client(Trigger, FIRE_SERVICE, qos_profile=SERVICE_QOS)
        assert cli.wait_for_service(timeout_sec=10)
        burst = 300
        futures = [cli.call_async(Trigger.Request()) for _ in range(burst)]
        wait_until(lambda: all(f.done() for f in futures), 60, f'{burst} fire answers')
        answers = [f.result() for f in futures]
        assert len(answers) == burst
        applied = [a for a in answers if a.success]
        assert len(applied) == 1, [a.message for a in answers[:3]]
        assert all(a.success or a.message.startswith('refused') for a in answers)
        tried = burst

        tried += refused(ros, '/pendulum', PENDULUM_PARAMS, pend)

        # malformed acknowledgements: ignored; a fire is still answered
        for data in ([], [math.nan] * 6, [1.0] * 7, [-1.0, 0.0, 1.0, 0.01, 20.0, 1.0]):
            msg = Float64MultiArray()
            msg.data = data
            ros.publish(HIT_ACK_TOPIC, msg, qos=HIT_ACK_QOS)
        tried += 4
        assert ros.call(Trigger, FIRE_SERVICE).message

        # a call of the wrong type: one line naming both types, not a wait for ever
        r = subprocess.run(['ros2', 'service', 'call', FIRE_SERVICE, 'std_srvs/srv/SetBool'],
                           env=ros_env, capture_output=True, text=True, timeout=60,
                           stdin=subprocess.DEVNULL)
        assert (r.returncode, r.stderr.strip()) == (1, f'The service {FIRE_SERVICE} is of '
                                                    'type std_srvs/srv/Trigger, not '
                                                    'std_srvs/srv/SetBool'), r
        tried += 1

        # SIGSTOP: no false restart after it, still answering
        tried += pause(pend)
        assert ros.call(Trigger, FIRE_SERVICE).message     # its watch ran since the resume
        assert 'the simulator restarted' not in pend.output, pend.output

        # the simulator restarted: the pendulum notices and re-arms
        stop_clean(sim)
        sim.start()
        pend.wait_for_output('the simulator restarted; re-armed', STARTUP_TIMEOUT_S)
        _pendulum_ready(ros, acks)
        tried += 1
        print(f'\npendulum: {tried} hostile cases handled ({burst} of {burst} fire calls of '
              f'a burst answered, {len(applied)} applied)')
        stop_clean(pend)


def test_readers_ignore_rogue_speeds_and_survive_hostile_input(ros_env, tmp_path):
    """A rogue roller speed (NaN, -inf, 16 m/s) never reaches the detector's state.

    On /treadmill/speed the simulator ignores it (the detector's speed is the simulator's,
    from /caster/state), on /caster/state the detector does.

    Then the bad parameters of the detector, the treadmill and the recorder, malformed acks
    and roller states, SIGSTOP of each (the recorder then does not call the simulator
    silent, nor do the others take it for restarted), and a simulator restart under them.
    """
    sim = NodeProcess('caster_sim', 'sim_node', env=ros_env, check_exit=False)
    det = NodeProcess('caster_bench', 'detector_node', env=ros_env, check_exit=False)
    tread = NodeProcess('caster_bench', 'treadmill_node', env=ros_env, check_exit=False)
    rec = NodeProcess('caster_bench', 'recorder_node', env=ros_env, check_exit=False,
                      params={'output_dir': str(tmp_path), 'bag_name': 'b',
                              'topics': ['/caster/imu', '/clock']})
    with sim, det, rec, RosHelper('hostile_readers') as ros:
        diag = ros.record('/diagnostics', DiagnosticArray, qos=DIAG_QOS, raw=False)
        state = ros.record(DETECTOR_STATE_TOPIC, Float64MultiArray, qos=DETECTOR_STATE_QOS,
                           raw=False)
        speed = ros.publisher(SPEED_TOPIC, Float64, 10)
        state.wait_for_last(lambda m: decode_detector_state(m.data).ready,
                            timeout=STARTUP_TIMEOUT_S, what='the detector ready')
        wait_until(lambda: speed.get_subscription_count() >= 1, 10, 'the speed reader')

        def heard(v: float) -> bool:
            speed.publish(Float64(data=v))        # its readers are best effort: again
            return decode_detector_state(state.last().data).roller_speed == v
        for v in BAD_SPEEDS:
            speed.publish(Float64(data=v))
        sim.wait_for_output(r'ignored roller speed .* m/s on /treadmill/speed', 10)
        wait_until(lambda: heard(0.5), 10, 'the detector hearing 0.5 m/s', interval=0.2)
        for v in BAD_SPEEDS:
            speed.publish(Float64(data=v))
        n = state.count
        state.wait_for_count(n + 2, timeout=5)       # the next periodic states
        speeds = [decode_detector_state(m.data).roller_speed for m in state.messages()]
        assert all(math.isnan(v) or 0.0 <= v <= 15.0 for v in speeds), speeds
        assert speeds[-1] == 0.5, speeds
        tried = 2 * len(BAD_SPEEDS)
        tried += refused(ros, '/shimmy_detector', DETECTOR_PARAMS, det)
        tried += refused(ros, '/mcap_recorder', RECORDER_PARAMS, rec)
        for data in ([], [math.nan] * 6, [1.0, 0.0, math.nan, 0.01, 20.0, 1.0],
                     [2.0, 0.0, -5.0, 0.01, 20.0, 1.0], [1.0] * 100):
            msg = Float64MultiArray()
            msg.data = data
            ros.publish(HIT_ACK_TOPIC, msg, qos=HIT_ACK_QOS)
        tried += 5
        det.wait_for_output('ignored a malformed acknowledgement', 10)

        with tread:
            tread.wait_for_output(r"roller at .* m/s \(the simulator's speed\)",
                                  STARTUP_TIMEOUT_S)
            tried += refused(ros, '/treadmill', TREADMILL_PARAMS, tread)
            for v in ([], [0.0], [0.0, 0.0, 0.0, math.nan], [0.0, 0.0, 0.0, 16.0]):
                ros.publish(STATE_TOPIC, JointState(velocity=v))
            tried += 4
            det.wait_for_output(r'ignored roller speed .* m/s on /caster/state', 10)
            k = len(statuses(diag, 'mcap_recorder'))
            tried += pause(tread, det, rec)
            wait_until(lambda: len(statuses(diag, 'mcap_recorder')) >= k + 3, 10,
                       'recorder statuses after the resume')
            after = [st.message for st in statuses(diag, 'mcap_recorder')[k:]]
            assert not any('simulator silent' in m for m in after), after
            speeds = ros.record(SPEED_TOPIC, Float64, qos=10, raw=False)
            speeds.wait_for_count(20, timeout=10)
            assert all(0.0 <= m.data <= 15.0 for m in speeds.messages())
            assert 'the simulator restarted' not in tread.output + det.output
            stop_clean(sim)                            # a peer restarted under them
            sim.start()
            tread.wait_for_output('the simulator restarted', STARTUP_TIMEOUT_S)
            tried += 1
            k = speeds.count
            speeds.wait_for_count(k + 20, timeout=STARTUP_TIMEOUT_S)
            stop_clean(tread)
        print(f'\ntreadmill, detector and recorder: {tried} hostile cases handled')
        stop_clean(det)
        stop_clean(rec)


def test_damper_and_rig_survive_hostile_input(ros_env):
    """The damper gives no command for a NaN yaw rate (its theta stayed NaN for good)."""
    damper = NodeProcess('caster_bench', 'swivel_damper_node', env=ros_env,
                         params={'gain': 0.01}, check_exit=False)
    rig = NodeProcess('caster_sim', 'swivel_rig_node', env=ros_env, check_exit=False)
    with damper, rig, RosHelper('hostile_damper') as ros:
        commands = ros.record(SWIVEL_TORQUE_TOPIC, WrenchStamped, qos=SWIVEL_TORQUE_QOS,
                              raw=False)
        pub = ros.publisher(IMU_TOPIC, Imu, 100)
        wait_until(lambda: pub.get_subscription_count() >= 1, STARTUP_TIMEOUT_S,
                   'the damper subscribing the Imu')
        tried = 0
        for i, rate in enumerate([0.1, math.nan, 0.2, math.inf, 0.3, -1e300, 0.4]):
            m = Imu()
            m.header.stamp.nanosec = (i + 1) * 1_000_000
            m.angular_velocity.z = rate
            pub.publish(m)
            tried += 1
        damper.wait_for_output('is not finite', 10)
        commands.wait_for_count(5, timeout=10)
        got = [m.wrench.torque.z for m in commands.messages()]
        assert all(math.isfinite(u) and abs(u) <= 1000.0 for u in got), got
        assert got[-1] == -0.01 * 0.4, got
        tried += refused(ros, '/swivel_damper', DAMPER_PARAMS, damper)

        ros.wait_for_service(Trigger, '/swivel_rig/release')
        tried += refused(ros, '/swivel_rig', RIG_PARAMS, rig)
        cli = ros.node.create_client(Trigger, '/swivel_rig/release', qos_profile=SERVICE_QOS)
        futures = [cli.call_async(Trigger.Request()) for _ in range(50)]
        wait_until(lambda: all(f.done() for f in futures), 20, '50 release answers')
        tried += 50 + pause(rig, damper)
        m = Imu()
        m.header.stamp.nanosec = 100_000_000
        m.angular_velocity.z = 0.5
        k = commands.count
        pub.publish(m)                        # after the resume: commanding again
        commands.wait_for_count(k + 1, timeout=10)
        print(f'\ndamper and rig: {tried} hostile cases handled')
        stop_clean(rig)
        stop_clean(damper)


def test_run_with_a_value_a_node_refuses_at_start_exits_2_without_tracebacks(
        ros_env, tmp_path):
    """A value only the node can judge (r_a beyond the eccentric length, two parameters).

    The simulator refuses it with one line, exit 2; `run` stops the other nodes (SIGTERM:
    also one still importing its modules ends without a KeyboardInterrupt traceback) and
    exits 2.
    """
    import subprocess
    bad = tmp_path / 'cross.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    r_a: 0.03\n')
    r = subprocess.run(['caster-bench', 'run', '--params-file', str(bad), '--no-record',
                        '--duration', '1'], env=ros_env, capture_output=True, text=True,
                       timeout=STARTUP_TIMEOUT_S, cwd=tmp_path)
    out = r.stdout + r.stderr
    assert r.returncode == 2, out
    assert 'caster_sim: invalid parameter: r_a=0.03 m must lie inside the eccentric length' \
        in out, out
    assert not tracebacks(out), out
