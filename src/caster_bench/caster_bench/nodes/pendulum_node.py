"""`ros2 run caster_bench pendulum_node`: node /pendulum, the bench's disturbance generator.

The paper releases its pendulum from the same position every time, so every hit is the
same lateral force pulse at the swivel axis A (Ioi et al., Sec. II-B). Here a hit is a
half-sine pulse of ``peak_force`` [N] lasting ``duration`` [s] along ``direction`` (+1 = +y).

- service ``/pendulum/fire`` (std_srvs/srv/Trigger): schedules a hit ``lead_time`` after the
  call (node clock: simulated time with ``use_sim_time``), answers with that time
  (``t_hit=<seconds>`` in the message) and announces it on ``/pendulum/hit``. While the
  pendulum still swings (``rearm_time`` after the last hit) a fire is refused with
  ``success: false`` and a message saying when it can fire again (``t_ready=<seconds>``);
  also before the first /clock (with ``use_sim_time``) and while nobody subscribes the
  hits (they would act on nothing).
- topic ``/pendulum/hit`` (std_msgs/msg/Float64MultiArray): data = [t_start_s, duration_s,
  peak_N] with the peak signed along +y (README.md, "ROS interfaces").
- ``/diagnostics``: status ``pendulum`` (armed or swinging, t_ready_s, hit_subscribers, the
  pulse) once per second of the node's clock and after every fire.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

from caster_sim.nodes.ros_params import (Decl, ValidatedParameters, int_descriptor,
                                         spec_descriptor)
from caster_sim.physics.params import ParameterError, ParamSpec
from caster_sim.nodes.spin import run_node

NODE_NAME = 'pendulum'
FIRE_SERVICE = '/pendulum/fire'
HIT_TOPIC = '/pendulum/hit'
HIT_LABEL = 't_start_s,duration_s,peak_N'
DIAGNOSTICS_TOPIC = '/diagnostics'
STATUS_PERIOD_S = 1.0     # node clock (simulated time with use_sim_time)
HIT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)

# Defaults as in the physics core (caster_sim.physics.inputs.HalfSinePulse); the ranges
# match its PULSE_SPECS so that every hit announced here is one the simulator accepts.
FLOAT_PARAMS: dict[str, tuple[float, ParamSpec]] = {
    'peak_force': (20.0, ParamSpec('N', 'peak of the half-sine lateral force pulse at A',
                                   0.0, 1.0e4, low_open=True)),
    'duration': (0.010, ParamSpec('s', 'length of the half-sine force pulse',
                                  0.0, 1.0, low_open=True)),
    'rearm_time': (3.0, ParamSpec('s', 'time after a hit during which a fire is refused '
                                  '(the pendulum still swings)', 0.0, 3600.0)),
    'lead_time': (0.5, ParamSpec('s', 'simulated time between the fire call and the hit '
                                 '(lets the hit reach the simulator before it is due)',
                                 0.0, 60.0)),
}


def check_direction(name: str, value) -> int:
    if value not in (1, -1):
        raise ParameterError(f'{name}={value!r} is not a direction; allowed -1 (-y) or +1 (+y)')
    return int(value)


DECLS = [Decl(name, default, spec_descriptor(spec), check=spec.check)
         for name, (default, spec) in FLOAT_PARAMS.items()] + [
    Decl('direction', 1, int_descriptor('direction of the hit: +1 = along +y (to the left), '
                                        '-1 = along -y', '1', -1, 1), check=check_direction)]


def hit_message(t_start: float, duration: float, peak: float) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=HIT_LABEL, size=3, stride=3)]
    msg.data = [float(t_start), float(duration), float(peak)]
    return msg


class PendulumNode(Node):
    """Node /pendulum: fires the same force pulse on request, refusing while it re-arms."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        # Declared with validation registered first (ros_params): values from a params
        # file or the command line are checked too, and a bad one stops the node.
        self._params = ValidatedParameters(self, DECLS)
        self._last_hit: float | None = None
        self._hits = 0
        self._hit_pub = self.create_publisher(Float64MultiArray, HIT_TOPIC, HIT_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._fire_srv = self.create_service(Trigger, FIRE_SERVICE, self._on_fire)
        self._timer = self.create_timer(STATUS_PERIOD_S, self._publish_status)
        self.get_logger().info(
            f'ready: {FIRE_SERVICE} fires {self._value("peak_force"):g} N for '
            f'{self._value("duration"):g} s along {self._value("direction"):+d} y')

    def _value(self, name: str):
        return self._params[name]

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_fire(self, request, response):
        now = self._now()
        if self.get_parameter('use_sim_time').value and now == 0.0:
            response.success = False
            response.message = ('refused: no simulated time yet (use_sim_time is true and '
                                'no /clock has arrived: is the simulator running?)')
            return response
        rearm = self._value('rearm_time')
        if self._last_hit is not None and now < self._last_hit + rearm:
            t_ready = self._last_hit + rearm
            response.success = False
            response.message = (
                f'refused: the pendulum still swings after the hit at t={self._last_hit:.6f} s; '
                f'it can fire again at t_ready={t_ready:.6f} s (simulated time, '
                f'in {t_ready - now:.3f} s; rearm_time={rearm:g} s)')
            self.get_logger().info(response.message)
            return response
        listeners = self._hit_pub.get_subscription_count()
        if listeners == 0:
            response.success = False
            response.message = (f'refused: nobody subscribes {HIT_TOPIC}, the hit would act '
                                'on nothing (is the simulator running?)')
            self.get_logger().info(response.message)
            return response
        # in whole nanoseconds, like the stamps: t_hit is the double nearest to its decimal
        t_hit = (self.get_clock().now().nanoseconds
                 + round(self._value('lead_time') * 1e9)) / 1e9
        duration = self._value('duration')
        peak = math.copysign(self._value('peak_force'), self._value('direction'))
        self._hit_pub.publish(hit_message(t_hit, duration, peak))
        self._last_hit = t_hit
        self._hits += 1
        response.success = True
        response.message = (f'hit {self._hits} at t_hit={t_hit:.6f} s (simulated time): '
                            f'half-sine {peak:+g} N along y for {duration:g} s, announced '
                            f'to {listeners} subscriber(s) of {HIT_TOPIC}')
        self.get_logger().info(response.message)
        self._publish_status()
        return response

    def _publish_status(self) -> None:
        """Status ``pendulum`` on /diagnostics: armed or swinging, and who hears the hits.

        ``hit_subscribers`` is the number of subscriptions /pendulum/hit is matched with on
        this side (the ones a hit reaches): a client waits for it before its first fire.
        """
        now = self._now()
        t_ready = (self._last_hit + self._value('rearm_time')) if self._last_hit is not None \
            else now
        armed = now >= t_ready and now > 0.0
        listeners = self._hit_pub.get_subscription_count()
        values = {
            'armed': 'true' if armed else 'false',
            't_ready_s': repr(float(t_ready)),
            'last_hit_s': repr(float(self._last_hit)) if self._last_hit is not None else 'nan',
            'hits': str(self._hits),
            'hit_subscribers': str(listeners),
            'peak_force_N': repr(float(self._value('peak_force'))),
            'duration_s': repr(float(self._value('duration'))),
            'direction': str(self._value('direction')),
            'lead_time_s': repr(float(self._value('lead_time'))),
            'rearm_time_s': repr(float(self._value('rearm_time'))),
        }
        level = DiagnosticStatus.OK if listeners else DiagnosticStatus.WARN
        message = ('armed' if armed else f'swinging until t={t_ready:.6f} s') + (
            '' if listeners else f'; nobody subscribes {HIT_TOPIC}')
        msg = DiagnosticArray(status=[DiagnosticStatus(
            level=level, name=NODE_NAME, message=message, hardware_id='caster_bench',
            values=[KeyValue(key=k, value=v) for k, v in values.items()])])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)


def main(args=None) -> int:
    """Entry point (``ros2 run``): spin until Ctrl-C or shutdown; 2 on a bad parameter."""
    return run_node(PendulumNode, NODE_NAME, args)

if __name__ == '__main__':
    raise SystemExit(main())
