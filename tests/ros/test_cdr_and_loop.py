"""The CDR module against rclpy's own serialization, the lockstep against the actuator line.

No DDS: caster_sim.ros.cdr against rclpy, and the swivel loop's bookkeeping
(caster_sim.ros.swivel_loop) against the plain actuator line with the whole delay: a
controller on the loop gets the declared delay whenever its commands arrive.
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


P_NS = 1_000_000          # one control period at 1 kHz [ns]


class Controller:
    """A controller on the loop: answers each published sample k with ``commands[k]``.

    Each answer arrives ``lag(k)`` drives after the sample went out (0: before the next
    plan), as DDS and a loaded machine make it: in any order of lateness but in stamp order.
    """

    def __init__(self, commands, lag):
        self.commands, self.lag, self.inbox, self.last = commands, lag, [], 0

    def sent(self, ends, now):
        for t in ends:
            k = t // P_NS
            if k < len(self.commands):         # one stream: answers keep their order
                self.last = max(self.last, now + self.lag(k))
                self.inbox.append((self.last, t, self.commands[k]))

    def deliver(self, loop, now, t_pub):
        due = [c for c in self.inbox if c[0] <= now]
        self.inbox = [c for c in self.inbox if c[0] > now]
        last = -1
        for _, t, u in sorted(due, key=lambda c: c[1]):
            assert t > last
            last = t
            assert loop.offer(t, u, t_pub, 1, float(now)) is None


def drive(loop, controller, periods, rng, publishers=1):
    """Run ``periods`` periods as sim_node does, owing a random number each time."""
    got, t_pub, now, holds = [], 0, 0, 0
    while len(got) < periods:
        now += 1
        if controller is not None:
            controller.deliver(loop, now, t_pub)
        loop.sources(publishers, t_pub)
        torques = loop.plan(min(int(rng.integers(1, 6)), periods - len(got)), float(now))
        holds += not torques
        ends = [t_pub + (i + 1) * P_NS for i in range(len(torques))]
        if ends:
            t_pub = ends[-1]
            loop.ran(ends, float(now))
            if controller is not None:
                controller.sent(ends, now)
        got += torques
        assert now < 100 * periods, 'the loop stopped'
    return np.array(got), holds


LOOPS = [(Actuator(), 0.0, 0), (Actuator(), 0.001, 1), (Actuator(delay_s=0.001), 0.0, 1),
         (Actuator(delay_s=0.0037, bandwidth_hz=80.0, torque_limit_nm=0.5), 0.001, 4),
         (Actuator(bandwidth_hz=50.0), 0.0025, 2)]


@pytest.mark.parametrize('mode', ('lockstep', 'free_running'))
@pytest.mark.parametrize('actuator, loop_delay, lead', LOOPS)
def test_a_controller_on_the_loop_gets_its_declared_delay_however_late_it_answers(
        mode, actuator, loop_delay, lead):
    """The torques are the plain actuator line's with the whole delay, whatever the lateness.

    Period j applies what ActuatorLine(delay = loop_delay_s + delay_s) gives for the commands
    c_0 = 0, c_j = the command answering sample j (the start of period j); answers come 0
    to 7 drives late, and the loop holds for them, never running ahead of the delay.
    """
    rng = np.random.default_rng(3)
    commands = [0.0] + list(rng.uniform(-1.0, 1.0, 80))
    line = ActuatorLine(Actuator(actuator.torque_limit_nm, actuator.bandwidth_hz,
                                 actuator.delay_s + loop_delay), 1e-3)
    want = [line.step(c) for c in commands]
    loop = SwivelLoop(actuator, mode, 1000, 1000, 1.0, loop_delay)
    assert loop.lead == lead
    if mode == 'free_running':
        loop.sources(1, 0)
        loop.engage(0)
    lags = rng.integers(0, 8, len(commands))
    got, holds = drive(loop, Controller(commands, lambda k: int(lags[k])), len(commands),
                       rng)
    assert np.allclose(got, want, rtol=0.0, atol=1e-15)
    assert holds > 0 and loop.missed == 0 and loop.late == 0
    assert loop.offer(1_000_000, 0.1, 0, 1, 0.0).startswith('stale')
    assert loop.offer(10**12, 0.1, 0, 1, 0.0).startswith('future')
    assert loop.offer(10**12, math.nan, 0, 1, 0.0).startswith('non-finite')


def test_free_running_without_a_controller_never_holds_and_applies_commands_as_they_come():
    """No controller on the loop: every period owed runs; a command acts from the next period.

    It came after its due time (its stamp + the loop delay), so it counts as late.
    """
    rng = np.random.default_rng(5)
    loop = SwivelLoop(Actuator(), 'free_running', 1000, 1000, 1.0)
    got, holds = drive(loop, None, 40, rng)
    assert holds == 0 and not got.any()
    assert loop.offer(30 * P_NS, 0.25, 40 * P_NS, 1, 0.0) is None
    assert loop.plan(3, 0.0) == [0.25] * 3 and loop.late == 1
    assert loop.warning(False, 0.0) is None          # no controller: nothing was promised


def test_a_silent_controller_is_missed_once_then_the_simulation_goes_on():
    """A controller that stops answering (still matched) holds the loop once, for the timeout.

    Then the loop goes on with the command held, without waiting; the controller's next
    command is late, said on /diagnostics, and puts it back on the loop.
    """
    loop = SwivelLoop(Actuator(), 'free_running', 1000, 1000, 0.5, 0.001)
    loop.sources(1, 0)
    loop.engage(0)
    assert loop.plan(5, 0.0) == [0.0, 0.0]          # nothing before the run; then sample 1
    loop.ran([P_NS, 2 * P_NS], 0.0)
    assert loop.awaited_ns == P_NS and loop.plan(5, 0.1) == []
    assert loop.check_timeout(0.4) is None
    text = loop.check_timeout(0.6)
    assert 'no torque command stamped 0.001000 s within command_timeout_s=0.5 s' in text
    assert loop.missed == 1 and loop.controller_state().startswith('silent')
    assert loop.plan(5, 0.6) == [0.0] * 5 and loop.check_timeout(9.0) is None
    loop.ran([k * P_NS for k in range(3, 8)], 0.6)
    assert loop.offer(4 * P_NS, 0.2, 7 * P_NS, 1, 0.7) is None
    assert loop.late == 1 and loop.controller_state() == 'on the loop'
    assert 'later than loop_delay_s=0.001 s' in loop.warning(False, 0.7)
    # the samples published from now on are awaited: 8 ms is the first
    assert loop.plan(5, 0.7) == [0.2, 0.2]
    loop.ran([8 * P_NS, 9 * P_NS], 0.7)
    assert loop.awaited_ns == 8 * P_NS and loop.plan(5, 0.8) == []
    assert loop.warning(False, 0.7 + 5.1) is None    # WARN for 5 s


@pytest.mark.parametrize('after', (0, 2))
def test_a_controller_that_leaves_or_gets_company_leaves_zero_torque_and_no_hold(after):
    """When the single publisher leaves (0) or a second one comes (2), the command is zero.

    The zero acts a loop delay after the last published sample, as any command; nothing is
    awaited any more.
    """
    loop = SwivelLoop(Actuator(), 'free_running', 1000, 1000, 1.0, 0.002)
    loop.sources(1, 0)
    loop.engage(0)
    t_pub = 0
    for k in range(1, 6):
        if k > 1:
            assert loop.offer((k - 1) * P_NS, 0.1 * k, t_pub, 1, 0.0) is None
        torques = loop.plan(1, 0.0)
        assert torques
        t_pub += P_NS
        loop.ran([t_pub], 0.0)
    assert loop.offer(5 * P_NS, 0.6, t_pub, 1, 0.0) is None
    loop.sources(after, t_pub)
    assert loop.controller_state() == 'none' and loop.awaited_ns is None
    assert loop.plan(6, 0.0) == [0.4, 0.5, 0.6, 0.0, 0.0, 0.0]
    if after == 2:
        assert loop.offer(12 * P_NS, 0.3, 12 * P_NS, 2, 0.0).startswith('publishers')


def test_a_reset_starts_a_new_run_from_zero_and_its_old_commands_are_stale():
    loop = SwivelLoop(Actuator(), 'free_running', 1000, 1000, 1.0, 0.001)
    loop.sources(1, 0)
    loop.engage(0)
    loop.plan(2, 0.0)
    loop.ran([P_NS, 2 * P_NS], 0.0)
    assert loop.offer(P_NS, 0.5, 2 * P_NS, 1, 0.0) is None
    loop.reset(2 * P_NS)
    assert loop.offer(2 * P_NS, 0.5, 2 * P_NS, 1, 0.0).startswith('reset')   # in flight
    assert loop.plan(5, 0.0) == [0.0, 0.0]          # the run's first sample is not out yet
    loop.ran([3 * P_NS, 4 * P_NS], 0.0)
    assert loop.awaited_ns == 3 * P_NS               # the controller is still on the loop


@pytest.mark.parametrize('imu_rate_hz, samples, period_s', ((1000, 1, 1e-3), (10, 1, 0.1),
                                                            (2500, 2, 8e-4), (10000, 10, 1e-3)))
def test_a_free_running_control_period_is_whole_samples(imu_rate_hz, samples, period_s):
    loop = SwivelLoop(Actuator(delay_s=0.002), 'free_running', 1000, imu_rate_hz, 1.0)
    assert loop.samples_per_period == samples and loop.period_s == pytest.approx(period_s)
    lead = int(0.003 // period_s + 1e-9)            # the actuator's and the loop's delay
    assert loop.lead == lead
    assert loop.line.actuator.delay_s == pytest.approx(0.003 - lead * period_s, abs=1e-15)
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
