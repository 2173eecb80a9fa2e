"""Node ``/caster_sim`` (``ros2 run caster_sim sim_node``): the caster model on ROS 2.

A thin adapter over :class:`caster_sim.physics.simulate.Simulator`; README.md, "ROS
interfaces", is the contract. It paces the simulation at ``real_time_factor``
(caster_sim.ros.pacing.Pacer) and publishes every sample on ``/caster/imu`` and the state
on ``/caster/state`` (caster_sim.ros.sim_output; no sample is ever skipped, a lag is
reported on ``/diagnostics``: caster_sim.ros.sim_status); feeds the latest
``/treadmill/speed`` to the next chunk and each ``/pendulum/hit`` to the Simulator as a
half-sine pulse, answered on ``/caster_sim/hit_ack``; drives the swivel actuator about A
from ``/caster/swivel_torque``, free running or in lockstep with the controller
(caster_sim.ros.swivel_loop, caster_sim.ros.loop_port); publishes ``/clock`` on every tick,
also while holding or diverged (silence means no simulator). Parameters are declared and
validated in caster_sim.ros.sim_params; accepted changes take effect at once. A diverged
state is never published: integration stops until ``/caster_sim/reset``.
"""

from __future__ import annotations

import time
from typing import Any, Mapping

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from caster_sim.physics.inputs import HalfSinePulse
from caster_sim.physics.simulate import SimulationDiverged, Simulator
from caster_sim.ros import sim_params as sp
from caster_sim.ros.cdr import torque_command
from caster_sim.ros.contract import (
    DIAGNOSTICS_QOS, DIAGNOSTICS_TOPIC, HIT_ACK_QOS, HIT_ACK_TOPIC, HIT_QOS,
    HIT_TOPIC, IMU_QOS, IMU_TOPIC, RESET_SERVICE, SERVICE_QOS, SIM_NODE, SPEED_QOS,
    SPEED_TOPIC, STATE_QOS, STATE_TOPIC, encode_ack, judge_hit, speed_problem)
from caster_sim.ros.loop_port import TorquePort
from caster_sim.ros.pacing import TICK_S, ClockPublisher, Pacer, StartHold
from caster_sim.ros.ros_params import ValidatedParameters
from caster_sim.ros.sim_output import SampleWriter
from caster_sim.ros.sim_status import SimStatus
from caster_sim.ros.spin import run_node
from caster_sim.ros.swivel_loop import SwivelLoop

NODE_NAME = SIM_NODE
DIAG_PERIOD_S = 1.0    # wall time between routine /diagnostics
FINISH_ACK_TIMEOUT_S = 2.0   # wall time the exit waits for readers to acknowledge (all)
# A loop that waits for commands does so for at most a tick, then the executor serves what
# came meanwhile (parameters, speed, hits, services) and starts the next tick at once.
LOOP_SLICE_S = TICK_S
CONTROLLER_CHECK_S = 0.1   # wall time between graph queries for a controller (free running)


class CasterSimNode(Node):
    """``/caster_sim``: paces the Simulator and publishes its samples (module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._params = ValidatedParameters(self, sp.declarations(), validate=sp.validate,
                                           on_change=self._on_params, expand=sp.expand_case)
        self._params.validate_all()
        v = self._params.values
        self._publish_clock = bool(v['publish_clock'])
        self._sim = Simulator(sp.caster_params_from(v), dt_out=1.0 / v['imu_rate_hz'])
        self._sim.advance(0, 0.0)                  # load/compile the JIT code before pacing
        self._pacer = Pacer(v['real_time_factor'], v['imu_rate_hz'])
        self._loop = SwivelLoop(sp.actuator_from(v), v['loop_mode'], v['control_rate_hz'],
                                v['imu_rate_hz'], v['command_timeout_s'], v['loop_delay_s'])
        self._next_controller_check = 0.0
        self._speed_target = 0.0                   # latest /treadmill/speed
        self._speed_now = 0.0                      # speed at the end of the last chunk
        self._t_pub = self._sim.t                  # time of the last published sample
        self._failure: str | None = None
        self._status = SimStatus(NODE_NAME, self.get_logger())
        self._imu_pub = self.create_publisher(Imu, IMU_TOPIC, IMU_QOS)
        self._state_pub = self.create_publisher(JointState, STATE_TOPIC, STATE_QOS)
        self._out = SampleWriter(self._imu_pub, self._state_pub, v)
        self._sim_clock = ClockPublisher(self)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               DIAGNOSTICS_QOS)
        self._ack_pub = self.create_publisher(Float64MultiArray, HIT_ACK_TOPIC, HIT_ACK_QOS)
        self.create_subscription(Float64, SPEED_TOPIC, self._on_speed, SPEED_QOS)
        self.create_subscription(Float64MultiArray, HIT_TOPIC, self._on_hit, HIT_QOS)
        self._port = TorquePort(self, self._on_torque)
        # RESET_SERVICE under the default node name; '~/' follows a remapped one
        self.create_service(Trigger, '~/reset', self._on_reset, qos_profile=SERVICE_QOS)
        self._hold = StartHold(self, self._imu_pub, IMU_TOPIC, v['wait_for_subscribers'])
        if self._publish_clock:
            self._sim_clock.publish(self._sim.t)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(TICK_S, self._tick, clock=steady)
        self.create_timer(DIAG_PERIOD_S, self._publish_diagnostics, clock=steady)
        self.get_logger().info(
            f'caster_sim: case {v["case"]}, {self._pacer.rate} Hz Imu on {IMU_TOPIC}, '
            f'real_time_factor {self._pacer.rtf:g}, publish_clock {self._publish_clock}, '
            f'loop_mode {self._loop.mode}, loop_delay_s {self._loop.loop_delay_s:g}')

    # -- parameters ---------------------------------------------------------------------
    def _on_params(self, changed: Mapping[str, Any]) -> None:
        v = self._params.values
        if set(changed) & (set(sp.PHYSICAL) | {'case'}):
            self._sim.params = sp.caster_params_from(v)   # from the current time on
            self.get_logger().info(
                'parameters changed: ' + ', '.join(f'{k}={changed[k]}' for k in changed))
        if set(changed) & {'imu_rate_hz', 'state_rate_hz'}:
            self._out.set_rates(int(v['imu_rate_hz']), int(v['state_rate_hz']))
        if 'imu_rate_hz' in changed:
            self._sim.dt_out = 1.0 / v['imu_rate_hz']    # a pulse in progress goes on
            self._pacer.restart(v['imu_rate_hz'])
            self._loop.set_imu_rate(v['imu_rate_hz'])
        self._pacer.rtf = float(v['real_time_factor'])
        self._publish_clock = bool(v['publish_clock'])
        if set(changed) & {'accel_noise_std', 'gyro_noise_std', 'noise_seed'}:
            self._out.set_noise(v, reseed='noise_seed' in changed)
        if set(changed) & set(sp.ACTUATOR_NAMES):
            self._loop.set_actuator(sp.actuator_from(v))
        if 'loop_delay_s' in changed:
            self._loop.set_loop_delay(v['loop_delay_s'])
        self._loop.timeout_s = float(v['command_timeout_s'])

    # -- inputs -------------------------------------------------------------------------
    def _on_speed(self, msg: Float64) -> None:
        problem = speed_problem(msg.data)
        if problem is not None:
            self.get_logger().warning(problem, throttle_duration_sec=5.0)
            return
        self._speed_target = float(msg.data)

    def _on_hit(self, msg: Float64MultiArray) -> None:
        """Schedule the pulse of a hit, or reject it; answer on /caster_sim/hit_ack."""
        ack = judge_hit(msg.data, self._sim.t, running=self._failure is None)
        if ack.applied:     # judge_hit checked it against PULSE_SPECS
            self._sim.schedule_pulse(HalfSinePulse(t_start=ack.t_applied, peak=ack.peak,
                                                   duration=ack.duration))
        self._ack_pub.publish(encode_ack(ack))
        if self._status.hit(ack):
            self._publish_diagnostics()

    def _on_torque(self, raw: bytes) -> None:
        stamp_ns, torque = torque_command(raw)
        reason = self._loop.offer(stamp_ns, torque, _ns(self._t_pub), self._port.publishers(),
                                  time.monotonic())
        if reason is not None and not reason.startswith('reset'):   # those are expected
            self._status.command_ignored()
            self.get_logger().warning(f'ignored swivel torque command ({reason})',
                                      throttle_duration_sec=5.0)

    def _on_reset(self, request, response):
        was = self._failure
        self._sim.reset(t0=self._t_pub)   # straight running, from the last published sample
        self._loop.reset(_ns(self._t_pub))   # zero command, fresh actuator, as at the start
        self._port.rearm()                # (lockstep) and a controller matched first
        self._failure = None
        self._pacer.restart()
        response.success = True
        response.message = (f'reset to straight running at t={self._t_pub:.6f} s'
                            + (f' (cleared: {was})' if was else ''))
        self.get_logger().info(response.message)
        self._status.event(response.message, warn=False)
        self._publish_diagnostics()
        return response

    # -- pacing and publishing ----------------------------------------------------------
    def _tick(self) -> None:
        if self._failure is not None or self._holding():
            self._pacer.hold()
        else:
            self._loop_slice()
        # On every tick, also while holding or diverged: silence means no simulator.
        if self._publish_clock:
            self._sim_clock.publish(self._t_pub)

    def _holding(self) -> bool:
        return self._hold.holding() or (self._loop.lockstep
                                        and self._port.awaiting_controller(self._imu_pub))

    def _watch_controller(self) -> None:
        """Free running: note the torque publishers, and engage a controller that is there."""
        loop, pubs = self._loop, self._port.publishers()
        loop.sources(pubs, _ns(self._t_pub))
        wall = time.monotonic()
        if not (loop.wants_controller and pubs == 1 and wall >= self._next_controller_check):
            return
        self._next_controller_check = wall + CONTROLLER_CHECK_S
        if self._port.controller_present(self._imu_pub):
            loop.engage(_ns(self._t_pub))
            self.get_logger().info(
                f'a controller is on the loop at t={self._t_pub:.6f} s: each torque command '
                f'acts loop_delay_s={loop.loop_delay_s:g} s after its stamp; the simulation '
                f'holds for a due command (at most command_timeout_s={loop.timeout_s:g} s)')

    def _loop_slice(self) -> None:
        """Run the control periods owed, holding for due commands, for at most a tick.

        Without a controller on the loop (free running) that is one chunk, as the pacing
        owes it; with one, the periods run as their commands come (module doc of
        caster_sim.ros.swivel_loop).
        """
        loop, m = self._loop, self._loop.samples_per_period
        self._watch_controller()
        end = time.monotonic() + LOOP_SLICE_S
        held = False
        while self._failure is None:
            owed = self._pacer.chunk() // m                 # whole control periods
            torques = loop.plan(owed, time.monotonic()) if owed else []
            if torques:
                self._run(lambda v0, v1: loop.advance(self._sim, torques, v0, v1),
                          len(torques) * m)
                if loop.waits_for_commands and time.monotonic() < end:
                    continue
                break
            if not owed:                                   # the pacing holds it back
                break
            wall = time.monotonic()
            missed = loop.check_timeout(wall)
            if missed is not None:
                self.get_logger().warning(missed)
                self._publish_diagnostics()
                continue                                   # free running goes on now
            if wall >= end:
                break
            self._port.take(end - wall)
            loop.held_s += time.monotonic() - wall
            held = True
        if held:    # a held loop accumulates no backlog: it would be run in one burst
            self._pacer.cap(self._pacer.rtf * self._pacer.rate * TICK_S + m)

    def _run(self, advance, n: int) -> None:
        """``advance(v0, v1)`` -> (trajectory, torque) of ``n`` samples, published."""
        wall = time.monotonic()
        v0, v1 = self._speed_now, self._speed_target
        try:
            traj, torque = advance(v0, v1)
        except SimulationDiverged as e:
            self._diverged(str(e))
            return
        self._pacer.spent(n)
        k = len(traj)
        good = self._out.publish(traj, torque, self._t_pub) if k else 0
        if good:
            m = self._loop.samples_per_period
            self._loop.ran([_ns(t) for t in traj.t[m - 1:good:m]], time.monotonic())
            self._t_pub = float(traj.t[good - 1])
        if good < k:
            self._diverged(f'non-finite output at t={traj.t[good]:.6f} s')
            return
        if k < n:
            self._diverged(self._sim.failure or f'integration stopped after {k} of {n} samples')
            return
        self._speed_now = v1
        # a loop goes at most at real_time_factor: slower is no lag, it waits for commands
        lag = 0.0 if self._loop.waits_for_commands else \
            self._pacer.lag_s + (time.monotonic() - wall)
        if self._status.lag(lag, self._pacer.rtf):
            self._publish_diagnostics()

    def finish(self) -> None:
        """Publish the node's last words on SIGINT/SIGTERM, after the last tick.

        That is the final /clock (the stamp of the last published Imu sample) and the samples
        delivered before the node goes, so that a recorder can prove its bag's end complete.
        """
        if self._publish_clock:
            self._sim_clock.publish(self._t_pub)
        deadline = time.monotonic() + FINISH_ACK_TIMEOUT_S   # for all of them together
        for pub in (self._imu_pub, self._state_pub, self._sim_clock.publisher):
            left = max(0.0, deadline - time.monotonic())
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))

    def _diverged(self, reason: str) -> None:
        self._failure = reason
        self.get_logger().error(
            f'simulation diverged, integration stopped: {reason}; call {RESET_SERVICE}')
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        case, rate = self._sim.params.case, self._pacer.rate
        self._status.pace(self._t_pub, self._pacer.rtf)
        self._diag_pub.publish(self._status.array(self._failure, self._loop, {
            'sim_time_s': f'{self._t_pub:.6f}', 'speed_mps': f'{self._speed_now:.6g}',
            'speed_target_mps': f'{self._speed_target:.6g}',
            'real_time_factor': f'{self._pacer.rtf:g}', 'imu_rate_hz': str(rate),
            'imu_published': str(self._out.published),
            'pending_pulses': str(len(self._sim.pending_pulses)),
            'case': str(case) if case is not None else 'custom',
            'command_publishers': str(self._port.publishers()),
        }, self.get_clock().now().to_msg()))


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def main(args=None) -> int:
    """Run the node (``ros2 run``): spin until Ctrl-C or shutdown, then send the final /clock.

    Return 0, or 2 on a bad parameter.
    """
    return run_node(CasterSimNode, NODE_NAME, args, finish=True)


if __name__ == '__main__':
    raise SystemExit(main())
