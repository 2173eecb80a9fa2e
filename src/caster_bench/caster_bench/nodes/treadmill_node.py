"""Node ``/treadmill`` (``ros2 run caster_bench treadmill_node``): the roller running machine.

Parameter ``speed`` is the set point [m/s]; ``ros2 param set /treadmill speed 2.5`` changes
it. Like the paper's industrial running machine the roller does not jump: its actual speed
ramps toward the set point at most at ``acceleration`` [m/s^2]. The actual speed is
published on ``/treadmill/speed`` (``std_msgs/Float64``, m/s) every
``1/publish_rate_hz`` seconds of the node's clock: with ``use_sim_time`` the timer and the
ramp follow the simulated time on ``/clock`` (the ramp uses the clock time actually elapsed
between two ticks, so it stays exact when /clock advances in coarse steps).

Bad values (NaN, negative, above ``max_speed``; a ``max_speed`` below the current set point)
are rejected with a reason naming the value and the limit; the node keeps its old values.
"""

from __future__ import annotations

from typing import Any, Mapping

from rclpy.node import Node
from std_msgs.msg import Float64

from caster_sim.nodes.ros_params import (Decl, ValidatedParameters, finite_check,
                                         float_descriptor)
from caster_sim.physics.params import SPEED_MAX_MPS
from caster_sim.nodes.spin import run_node

NODE_NAME = 'treadmill'
SPEED_TOPIC = '/treadmill/speed'


def _declarations() -> list[Decl]:
    return [
        Decl('max_speed', SPEED_MAX_MPS, float_descriptor(
            'highest roller speed the machine accepts as set point', 'm/s', 0.0,
            SPEED_MAX_MPS, low_open=True),
            finite_check(0.0, SPEED_MAX_MPS, unit='m/s', low_open=True)),
        Decl('speed', 0.0, float_descriptor(
            'roller speed set point, at most max_speed', 'm/s', 0.0, SPEED_MAX_MPS),
            finite_check(0.0, SPEED_MAX_MPS, unit='m/s')),
        Decl('acceleration', 2.0, float_descriptor(
            'largest roller acceleration toward the set point', 'm/s^2', 0.0, 100.0,
            low_open=True), finite_check(0.0, 100.0, unit='m/s^2', low_open=True)),
        Decl('publish_rate_hz', 100.0, float_descriptor(
            'rate of /treadmill/speed in the node clock (simulated time with use_sim_time)',
            'Hz', 0.0, 1000.0, low_open=True),
            finite_check(0.0, 1000.0, unit='Hz', low_open=True)),
    ]


def _validate(candidate: Mapping[str, Any], changed: Mapping[str, Any]) -> None:
    if candidate['speed'] > candidate['max_speed']:
        if 'max_speed' in changed and 'speed' not in changed:
            raise ValueError(
                f"max_speed={candidate['max_speed']:g} m/s is below the current set point "
                f"speed={candidate['speed']:g} m/s: lower the speed first")
        raise ValueError(f"speed={candidate['speed']:g} m/s is above "
                         f"max_speed={candidate['max_speed']:g} m/s")


class TreadmillNode(Node):
    """``/treadmill``: bounded-acceleration roller publishing its actual speed."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._params = ValidatedParameters(self, _declarations(), validate=_validate,
                                           on_change=self._on_params)
        self._params.validate_all()
        v = self._params.values
        self._set_point = float(v['speed'])
        self._accel = float(v['acceleration'])
        self._actual = 0.0            # the roller starts at rest
        self._last_ns: int | None = None
        self._pub = self.create_publisher(Float64, SPEED_TOPIC, 10)
        self._timer = self.create_timer(1.0 / v['publish_rate_hz'], self._tick)
        self.get_logger().info(
            f'treadmill: set point {self._set_point:g} m/s, acceleration {self._accel:g} '
            f"m/s^2, {v['publish_rate_hz']:g} Hz on {SPEED_TOPIC}")

    @property
    def actual_speed(self) -> float:
        return self._actual

    def _on_params(self, changed: Mapping[str, Any]) -> None:
        if 'speed' in changed:
            self._set_point = float(changed['speed'])
            self.get_logger().info(f'set point {self._set_point:g} m/s')
        if 'acceleration' in changed:
            self._accel = float(changed['acceleration'])
        if 'publish_rate_hz' in changed:
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / float(changed['publish_rate_hz']), self._tick)

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        if self._last_ns is not None and now > self._last_ns:
            step = self._accel * (now - self._last_ns) * 1e-9
            error = self._set_point - self._actual
            self._actual = self._set_point if abs(error) <= step else \
                self._actual + (step if error > 0 else -step)
        self._last_ns = now             # a clock that jumps back restarts the ramp there
        self._pub.publish(Float64(data=self._actual))


def main(args=None) -> int:
    """Entry point (``ros2 run``): spin until Ctrl-C or shutdown; 2 on a bad parameter."""
    return run_node(TreadmillNode, NODE_NAME, args)

if __name__ == '__main__':
    raise SystemExit(main())
