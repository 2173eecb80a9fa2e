"""The swivel actuator and a controller in the loop, on real DDS with the real executables.

1. Lockstep: sim_node and swivel_damper_node close the loop over DDS; the published
   response is, sample for sample, the offline closed loop (Simulator + ActuatorLine +
   DamperGains, one control period at a time, each period's command computed from the
   sample at its start): lockstep makes the result independent of the machine's load.
2. Lockstep holds, never skips: without a controller the simulator publishes one sample
   and waits; a missed command is reported on /diagnostics; NaN, stale, future commands
   and a second publisher are ignored and counted; the right command releases one period.
3. Free running: the loop latency through DDS is measured and reported.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from caster_sim.physics.actuator import Actuator, ActuatorLine, DamperGains
from caster_sim.physics.inputs import HalfSinePulse
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import Simulator
from caster_sim.ros.contract import (HIT_ACK_QOS, HIT_ACK_TOPIC, SWIVEL_TORQUE_QOS,
                                     SWIVEL_TORQUE_TOPIC, TORQUE_EFFORT_INDEX, Hit,
                                     decode_ack, encode_hit)
from tests.integration._harness import NodeProcess, RosHelper, STARTUP_TIMEOUT_S, wait_until

DIAG_QOS = 100


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def sim_diag(diag):
    """(level, values) of the latest /caster_sim status on /diagnostics."""
    for arr in reversed(diag.messages()):
        for st in arr.status:
            if st.name == 'caster_sim':
                return st.level, {kv.key: kv.value for kv in st.values}
    return None, {}


def command(t_ns: int, torque: float) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    msg.header.frame_id = 'swivel_link'
    msg.wrench.torque.z = torque
    return msg


def offline_loop(params, actuator, gains, limit, speed, pulse, n):
    """Run the closed loop one 1 ms period at a time, as lockstep does; return (theta_dot, T).

    ``actuator`` carries the whole delay, the simulator's loop delay included.
    """
    sim = Simulator(params, dt_out=1e-3)
    sim.schedule_pulse(pulse)
    line = ActuatorLine(actuator, 1e-3)
    u, yaw, last = 0.0, 0.0, None
    rates, torques = [], []
    for k in range(n):
        sim.torque = line.step(u)
        traj = sim.advance(1, 0.0 if k == 0 else speed, speed)
        rate, t_ns = float(traj.theta_dot[-1]), int(np.rint(traj.t[-1] * 1e9))
        if last is not None:                        # as swivel_damper_node integrates
            yaw += 0.5 * (rate + last[1]) * (t_ns - last[0]) * 1e-9
        last = (t_ns, rate)
        u = gains.command(yaw, rate, limit)
        rates.append(rate)
        torques.append(sim.torque)
    return np.array(rates), np.array(torques)


@pytest.mark.parametrize('actuator, loop_delay', (
    (Actuator(), 0.0),                              # ideal: a strict round trip per period
    (Actuator(bandwidth_hz=100.0, delay_s=0.0025), None),   # + 1 ms loop delay, a lag
), ids=('ideal', 'lag-and-delay'))
def test_lockstep_loop_is_the_offline_closed_loop(ros_env, actuator, loop_delay):
    """The published response is the offline closed loop, sample for sample.

    Whether each period waits for the command of its own start (no loop delay) or (the
    default loop delay of 1 ms and the actuator's 2.5 ms: three periods in flight) an older
    one.
    """
    speed, n = 1.5, 1200
    gains = DamperGains(gain=0.004, yaw_gain=0.02)
    limit = 0.012                                   # the damper saturates on the hit
    pulse = HalfSinePulse(t_start=0.05, peak=20.0, duration=0.01)
    sim_params = {'loop_mode': 'lockstep', 'wait_for_subscribers': 2, 'real_time_factor': 5.0,
                  'bandwidth_hz': actuator.bandwidth_hz, 'delay_s': actuator.delay_s,
                  'command_timeout_s': 10.0}
    if loop_delay is not None:
        sim_params['loop_delay_s'] = loop_delay
    whole = Actuator(bandwidth_hz=actuator.bandwidth_hz,
                     delay_s=actuator.delay_s + (0.001 if loop_delay is None else loop_delay))
    with NodeProcess('caster_sim', 'sim_node', env=ros_env, params=sim_params), \
            NodeProcess('caster_bench', 'swivel_damper_node', env=ros_env, params={
                'gain': gains.gain, 'yaw_gain': gains.yaw_gain,
                'torque_limit_nm': limit}), \
            RosHelper('test_lockstep') as ros:
        acks = ros.record(HIT_ACK_TOPIC, Float64MultiArray, qos=HIT_ACK_QOS, raw=False)
        ros.wait_for_subscribers('/caster/imu', 1, timeout=STARTUP_TIMEOUT_S)  # the damper
        ros.publish('/treadmill/speed', Float64(data=speed), timeout=STARTUP_TIMEOUT_S)
        ros.publish('/pendulum/hit',
                    encode_hit(Hit(pulse.t_start, pulse.duration, pulse.peak, 1.0)))
        acks.wait_for_count(1, timeout=10.0)
        assert decode_ack(acks.messages()[0].data).status == 0      # applied as requested
        time.sleep(0.5)                   # the speed (another topic) is in as well
        state = ros.record('/caster/state', JointState)
        imu = ros.record('/caster/imu', Imu)                   # second subscriber: start
        imu.wait_for_count(n, timeout=60.0)
        msgs = imu.messages()[:n]
        states = state.messages()
    stamps = np.array([stamp_ns(m) for m in msgs])
    assert (np.diff(stamps) == 1_000_000).all(), 'lost or doubled samples'
    assert states[0].velocity[3] == speed, 'the roller speed was not in before the start'
    rates, torques = offline_loop(CasterParams.from_case(1), whole, gains, limit, speed,
                                  pulse, n)
    got = np.array([m.angular_velocity.z for m in msgs])
    assert np.max(np.abs(rates)) > 0.5                          # a real response
    assert np.allclose(got, rates, rtol=1e-9, atol=1e-12), np.max(np.abs(got - rates))
    # the applied torque on /caster/state effort[0], at its stamps
    k = np.array([stamp_ns(s) // 1_000_000 - 1 for s in states if stamp_ns(s) <= stamps[-1]])
    effort = np.array([s.effort[TORQUE_EFFORT_INDEX] for s in states])[:k.size]
    assert np.max(np.abs(torques)) == pytest.approx(limit, rel=0.05)   # saturated
    assert np.allclose(effort, torques[k], rtol=1e-12, atol=1e-15)


def test_lockstep_holds_and_counts_bad_commands(ros_env):
    params = {'loop_mode': 'lockstep', 'command_timeout_s': 0.3, 'loop_delay_s': 0.0}
    with NodeProcess('caster_sim', 'sim_node', env=ros_env, params=params) as sim, \
            RosHelper('test_hold') as ros:
        diag = ros.record('/diagnostics', DiagnosticArray, qos=DIAG_QOS, raw=False)
        wait_until(lambda: sim_diag(diag)[0] is not None, STARTUP_TIMEOUT_S, 'the simulator')
        time.sleep(1.0)
        assert sim_diag(diag)[1]['imu_published'] == '0', 'started without a controller'
        # this test is the controller: it publishes commands and subscribes the Imu
        pub = ros.publisher(SWIVEL_TORQUE_TOPIC, WrenchStamped, SWIVEL_TORQUE_QOS)
        wait_until(lambda: pub.get_subscription_count() >= 1, 10.0, 'the simulator')
        imu = ros.record('/caster/imu', Imu)
        imu.wait_for_count(1, timeout=STARTUP_TIMEOUT_S)
        wait_until(lambda: sim_diag(diag)[1].get('commands_missed', '0') != '0', 10.0,
                   'a missed command on /diagnostics')
        level, values = sim_diag(diag)
        assert level == DiagnosticStatus.WARN and values['awaited_stamp_s'] == '0.001000'
        assert imu.count == 1, 'the simulator skipped a period'
        # matched on the simulator's side too: a reader that has not matched the writer yet
        # misses what the writer sends (volatile)
        wait_until(lambda: sim_diag(diag)[1].get('command_publishers') == '1', 10.0,
                   'the simulator matched the publisher')
        for t_ns, torque in ((1_000_000, math.nan), (1_000_000, -math.inf), (0, 0.01),
                             (5_000_000, 0.01), (1_000_000, 0.01), (1_000_000, 0.02)):
            pub.publish(command(t_ns, torque))
        imu.wait_for_count(2, timeout=10.0)
        second = ros.node.create_publisher(WrenchStamped, SWIVEL_TORQUE_TOPIC,
                                           SWIVEL_TORQUE_QOS)
        wait_until(lambda: sim_diag(diag)[1].get('command_publishers') == '2', 10.0,
                   'the simulator matched two publishers')
        pub.publish(command(2_000_000, 0.01))
        wait_until(lambda: 'publishers 1' in sim_diag(diag)[1].get(
            'commands_ignored_by_reason', ''), 10.0, 'the second publisher counted')
        time.sleep(0.3)
        assert imu.count == 2
        ros.node.destroy_publisher(second)
        _, values = sim_diag(diag)
    assert values['commands_accepted'] == '1'
    assert values['commands_ignored_by_reason'] == \
        'future 1, non-finite 2, publishers 1, stale 2'
    assert 'ignored swivel torque command (non-finite: torque nan' in sim.output
    assert int(values['commands_missed']) >= 1


def test_a_new_controller_picks_the_lockstep_loop_up_after_a_reset(ros_env):
    """A controller that goes away leaves lockstep holding; a new one picks the loop up.

    After /caster_sim/reset a new controller closes the loop again, from straight running at
    the last sample.
    """
    sim_params = {'loop_mode': 'lockstep', 'wait_for_subscribers': 2,
                  'command_timeout_s': 0.2}
    damper = {'gain': 0.01}
    with NodeProcess('caster_sim', 'sim_node', env=ros_env, params=sim_params), \
            RosHelper('test_restart') as ros:
        diag = ros.record('/diagnostics', DiagnosticArray, qos=DIAG_QOS, raw=False)
        imu = ros.record('/caster/imu', Imu)
        with NodeProcess('caster_bench', 'swivel_damper_node', env=ros_env, params=damper):
            imu.wait_for_count(500, timeout=STARTUP_TIMEOUT_S)
        wait_until(lambda: sim_diag(diag)[1].get('commands_missed', '0') != '0', 10.0,
                   'the loop holding without its controller')
        held = imu.count
        time.sleep(0.5)
        assert imu.count == held, 'the simulator ran without commands'
        with NodeProcess('caster_bench', 'swivel_damper_node', env=ros_env, params=damper):
            assert ros.call(Trigger, '/caster_sim/reset').success   # before it is matched
            imu.wait_for_count(held + 500, timeout=30.0)
    stamps = np.array([stamp_ns(m) for m in imu.messages()])
    assert (np.diff(stamps) == 1_000_000).all(), 'a sample lost, doubled or skipped'


@pytest.mark.parametrize('package, exe, params, words', (
    ('caster_sim', 'sim_node', {'delay_s': 0.5}, ('delay_s', '0.5', 'Max: 0.1')),
    ('caster_sim', 'sim_node', {'loop_delay_s': -0.001}, ('loop_delay_s', '-0.001', 'Min: 0')),
    ('caster_sim', 'sim_node', {'bandwidth_hz': -3.0}, ('bandwidth_hz=-3', '(0,')),
    ('caster_sim', 'sim_node', {'loop_mode': 'lockstep', 'imu_rate_hz': 2000},
     ('imu_rate_hz=2000', 'control_rate_hz=1000')),
    ('caster_sim', 'sim_node', {'loop_mode': 'fast'}, ("loop_mode='fast'", 'lockstep')),
    ('caster_bench', 'swivel_damper_node', {'gain': -0.5}, ('gain', '-0.5', 'Min: 0.0')),
    ('caster_bench', 'swivel_damper_node', {'torque_limit_nm': 0.0},
     ('torque_limit_nm=0.0', '> 0')),
))
def test_bad_loop_parameters_stop_the_node_with_value_and_limit(ros_env, package, exe,
                                                                params, words):
    proc = NodeProcess(package, exe, env=ros_env, params=params, check_exit=False).start()
    rc = proc.wait_exit(timeout=STARTUP_TIMEOUT_S)
    out = proc.output
    assert rc == 2, out
    lines = [ln for ln in out.splitlines() if 'invalid parameter' in ln]
    assert len(lines) == 1 and all(w in lines[0] for w in words), out
    assert 'Traceback' not in out


def test_loop_benchmark_runs_all_three_loops_without_loss(ros_env):
    """The loop benchmark, as a user starts it, closes all three loops with every sample."""
    import json
    import subprocess
    import sys
    r = subprocess.run([sys.executable, '-m', 'caster_bench.perf.loop_bench', '--duration',
                        '0.5', '--json'], env=ros_env, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    runs = json.loads(r.stdout)['runs']
    assert [(x['loop_mode'], x['loop_delay_s'], x['controller']) for x in runs] == [
        ('lockstep', 0.0, True), ('free_running', 1e-3, True), ('free_running', 1e-3, False)]
    for x in runs:
        assert x['samples_received'] == x['samples_expected'] > 0, x
        assert x['samples_lost'] == 0 and x['commands_missed'] == 0, x
