"""Node ``/swivel_damper`` (``ros2 run caster_bench swivel_damper_node``): a shimmy damper.

The controller proposed at the end of the paper, as an ordinary ROS node: it reads the
yaw rate theta_dot [rad/s] from ``/caster/imu`` ``angular_velocity.z`` and commands the
swivel torque (caster_sim.physics.actuator.DamperGains, eq. (1) ``+ T``)

    u = -gain theta_dot - yaw_gain theta,    |u| <= torque_limit_nm

on ``/caster/swivel_torque`` (``geometry_msgs/WrenchStamped``, torque.z, frame
``swivel_link``), one command per Imu sample stamped with that sample's stamp, as the
simulator's lockstep loop awaits it. theta is integrated from the yaw rate (trapezoidal
rule over the Imu stamps; the Imu measures no orientation, REP-145); with the default
``yaw_gain`` 0 the node is the pure velocity-feedback damper. A sample that goes back in
time (a simulator restart) restarts the yaw integral at zero. A sample whose yaw rate is
not finite gets no command (a throttled warning; it would make theta NaN for good), and
the command never leaves the simulator's torque range (TORQUE_SPEC, +-1000 N m), which
it would refuse.

Each command is the round trip of a lockstep period, so the Imu is taken as CDR bytes
straight from its subscription most of the time (caster_sim.ros.loop_port.DirectTake)
and the command is a patched CDR template (caster_sim.ros.cdr); the executor serves the
parameters (and the Imu) in between.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu

from caster_sim.physics.actuator import SPECS, TORQUE_SPEC, DamperGains
from caster_sim.ros.cdr import imu_yaw_rate, torque_template
from caster_sim.ros.contract import IMU_LIVE_QOS, IMU_TOPIC, SWIVEL_TORQUE_QOS, \
    SWIVEL_TORQUE_TOPIC
from caster_sim.ros.loop_port import DirectTake
from caster_sim.ros.ros_params import Decl, ValidatedParameters, float_descriptor
from caster_sim.ros.spin import run_node

NODE_NAME = 'swivel_damper'
# The Imu is taken directly for this long [s], then the executor serves the parameters
# (a full spin per message would cost a good part of a lockstep period) and the next
# round starts at once.
SERVE_S = 0.05


def _spec_check(name: str, value: Any) -> None:
    DamperGains(**{name: value})         # ParameterError names the value and the limit


def _limit_check(name: str, value: Any) -> None:
    if not (value > 0.0):                # also refuses nan; inf means no limit
        raise ValueError(f'{name}={value} N m must be > 0 (inf: no limit)')


def declarations() -> list[Decl]:
    """Return every parameter of the damper, in declaration order."""
    decls = [Decl(name, 0.0, float_descriptor(SPECS[name].description, SPECS[name].unit,
                                              SPECS[name].low, SPECS[name].high),
                  _spec_check) for name in ('gain', 'yaw_gain')]
    return decls + [Decl('torque_limit_nm', math.inf, float_descriptor(
        'saturation of the command, the actuator limit (inf: none; never beyond the '
        "simulator's +-1000 N m)", 'N*m'), _limit_check)]


class SwivelDamperNode(Node):
    """``/swivel_damper``: velocity (and yaw) feedback from the Imu (module doc)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._params = ValidatedParameters(self, declarations(), on_change=self._on_params)
        self._params.validate_all()
        self._on_params(self._params.values)
        self._yaw = 0.0
        self._last: tuple[int, float] | None = None      # (stamp [ns], theta_dot)
        self._tpl = torque_template()
        self._pub = self.create_publisher(WrenchStamped, SWIVEL_TORQUE_TOPIC,
                                          SWIVEL_TORQUE_QOS)
        sub = self.create_subscription(Imu, IMU_TOPIC, self._on_imu, IMU_LIVE_QOS, raw=True)
        self._take = DirectTake(self, sub, self._on_imu)
        self.create_timer(SERVE_S, lambda: self._take.serve(SERVE_S),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'swivel_damper: gain {self._gains.gain:g} N m s/rad, yaw_gain '
            f'{self._gains.yaw_gain:g} N m/rad, limit {self._limit:g} N m')

    def _on_params(self, changed: Mapping[str, Any]) -> None:
        v = self._params.values
        self._gains = DamperGains(gain=v['gain'], yaw_gain=v['yaw_gain'])
        self._limit = min(float(v['torque_limit_nm']), TORQUE_SPEC.high)

    def _on_imu(self, raw: bytes) -> None:
        t_ns, rate = imu_yaw_rate(raw)
        if not math.isfinite(rate):
            self.get_logger().warning(
                f'no command for the Imu sample stamped {t_ns * 1e-9:.6f} s: its yaw rate '
                f'{rate!r} rad/s is not finite', throttle_duration_sec=5.0)
            return
        if self._last is None or t_ns <= self._last[0]:
            self._yaw = 0.0                              # first sample, or a restart
        else:
            self._yaw += 0.5 * (rate + self._last[1]) * (t_ns - self._last[0]) * 1e-9
        self._last = (t_ns, rate)
        u = self._gains.command(self._yaw, rate, self._limit)
        self._pub.publish(self._tpl.encode_one(stamp=divmod(t_ns, 1_000_000_000),
                                               torque=(0.0, 0.0, u)))


def main(args=None) -> int:
    """Entry point (``ros2 run``): spin until Ctrl-C or shutdown; 2 on a bad parameter."""
    return run_node(SwivelDamperNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
