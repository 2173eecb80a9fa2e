"""The CDR module against rclpy's own serialization, the lockstep against the actuator line.

No DDS: caster_sim.ros.cdr against rclpy, and the lockstep bookkeeping of
caster_sim.ros.swivel_loop against the plain actuator line.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu

from caster_sim.physics.actuator import Actuator, ActuatorLine
from caster_sim.ros.cdr import (header_stamp_ns, imu_stamp_vectors, imu_template,
                                imu_yaw_rate, torque_command, torque_template)
from caster_sim.ros.swivel_loop import SwivelLoop


@pytest.mark.parametrize('frame_id', ('', 'a', 'swivel_link', 'x' * 13))
def test_decoders_read_what_rclpy_wrote_whatever_the_frame(frame_id):
    imu = Imu()
    imu.header.frame_id = frame_id
    imu.header.stamp.sec, imu.header.stamp.nanosec = 12, 345_678_901
    imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = 0.1, -0.2, 0.3
    imu.linear_acceleration.y = -4.5
    data = serialize_message(imu)
    assert header_stamp_ns(data) == 12_345_678_901
    assert imu_yaw_rate(data) == (12_345_678_901, 0.3)
    t, gyro, acc = imu_stamp_vectors(data)
    assert t == 12 + 345_678_901 * 1e-9 and gyro == (0.1, -0.2, 0.3) and acc[1] == -4.5
    cmd = WrenchStamped()
    cmd.header.frame_id = frame_id
    cmd.header.stamp.sec, cmd.header.stamp.nanosec = 3, 7
    cmd.wrench.force.z, cmd.wrench.torque.z = 9.0, -0.0125
    assert torque_command(serialize_message(cmd)) == (3_000_000_007, -0.0125)


def test_templates_encode_what_rclpy_decodes():
    one = torque_template().encode_one(stamp=(5, 6), torque=(0.0, 0.0, 0.25))
    msg = deserialize_message(one, WrenchStamped)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 6)
    assert msg.wrench.torque.z == 0.25 and msg.header.frame_id == 'swivel_link'
    rows = imu_template(0.01, 0.04).encode(
        2, stamp=[np.array([1, 2]), np.array([10, 20])],
        acc=[np.array([0.5, 0.6]), np.array([0.7, 0.8]), 9.81], gyro=[0.0, 0.0, np.ones(2)])
    second = deserialize_message(rows[1].tobytes(), Imu)
    assert (second.header.stamp.sec, second.header.stamp.nanosec) == (2, 20)
    assert list(second.linear_acceleration_covariance[[0, 4, 8]]) == [0.01] * 3
    assert (second.linear_acceleration.x, second.linear_acceleration.z) == (0.6, 9.81)
    assert second.angular_velocity.z == 1.0 and second.orientation_covariance[0] == -1.0


@pytest.mark.parametrize('actuator, lead', (
    (Actuator(), 0), (Actuator(delay_s=0.001), 1),
    (Actuator(delay_s=0.0037, bandwidth_hz=80.0, torque_limit_nm=0.5), 3)))
def test_lockstep_with_a_lead_applies_the_torques_of_the_plain_line(actuator, lead):
    """Period j of lockstep applies what ActuatorLine(actuator) gives for the commands.

    The commands are c_0 = 0, c_j = command of sample j; the loop runs `lead` periods ahead
    of them.
    """
    rng = np.random.default_rng(3)
    commands = [0.0] + list(rng.uniform(-1.0, 1.0, 60))
    line = ActuatorLine(actuator, 1e-3)
    want = [line.step(c) for c in commands]
    loop = SwivelLoop(actuator, 'lockstep', 1000, 1000, 1.0)
    assert loop.lead == lead
    got, answered = [], 0
    for j in range(len(commands)):
        while not loop.ready():          # the controller answers only when it must
            answered += 1
            stamp = answered * 1_000_000
            assert loop.awaited_ns == stamp
            assert loop.offer(stamp, commands[answered], stamp, 1, 0.0) is None
        got.append(loop.take())
        loop.await_stamp((j + 1) * 1_000_000, 0.0)
        assert j + 1 - answered <= lead + 1     # never further ahead than the delay allows
    assert np.allclose(got, want, rtol=0.0, atol=1e-15)
    assert loop.offer(1_000_000, 0.1, 0, 1, 0.0).startswith('stale')
    assert loop.offer(10**12, 0.1, 0, 1, 0.0).startswith('future')
    assert loop.offer(answered * 1_000_000 + 1_000_000, math.nan, 0, 1, 0.0) \
        .startswith('non-finite')


@pytest.mark.parametrize('imu_rate_hz, samples, period_s', ((1000, 1, 1e-3), (10, 1, 0.1),
                                                            (2500, 2, 8e-4), (10000, 10, 1e-3)))
def test_a_free_running_control_period_is_whole_samples(imu_rate_hz, samples, period_s):
    loop = SwivelLoop(Actuator(delay_s=0.002), 'free_running', 1000, imu_rate_hz, 1.0)
    assert loop.samples_per_period == samples and loop.period_s == pytest.approx(period_s)
    assert loop.lead == 0 and loop.line.actuator.delay_s == 0.002   # free running: no lead
    with pytest.raises(ValueError, match='imu_rate_hz=2000 Hz must equal control_rate_hz'):
        SwivelLoop(Actuator(), 'lockstep', 1000, 2000, 1.0)


@pytest.mark.parametrize('mode', ('free_running', 'lockstep'))
def test_a_command_outside_the_torque_range_is_ignored_naming_value_and_range(mode):
    """1e6 N m once hung the simulator: refused as a fault, the held command stays."""
    loop = SwivelLoop(Actuator(), mode, 1000, 1000, 1.0)
    if mode == 'lockstep':
        loop.take()                      # the first period, then sample 1 awaits its command
    loop.await_stamp(1_000_000, 0.0)
    for bad in (1e4, 1e6, 1e8, 1e300, -1000.0001, -1e6):
        reason = loop.offer(1_000_000, bad, 1_000_000, 1, 0.0)
        assert reason == (f'out of range: torque {bad!r} N m at stamp 0.001000 s outside '
                          '[-1000, 1000] N*m')
    assert loop.ignored['out of range'] == 6 and loop.accepted == 0
    assert loop.command == 0.0 and (mode == 'free_running' or not loop.ready())
    assert loop.offer(1_000_000, -1000.0, 1_000_000, 1, 0.0) is None   # the limit itself
    assert loop.ready() and loop.accepted == 1
