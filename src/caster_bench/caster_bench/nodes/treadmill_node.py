"""Node ``/treadmill`` (``ros2 run caster_bench treadmill_node``): the roller running machine.

Parameter ``speed`` is the set point [m/s]; ``ros2 param set /treadmill speed 2.5`` changes
it. Like the paper's industrial running machine the roller does not jump: its actual speed
ramps toward the set point at most at ``acceleration`` [m/s^2] of simulated time. The ramp
is driven by the simulator's ``/clock`` (caster_sim.ros.sim_watch, whatever
``use_sim_time``): the speed is published on ``/treadmill/speed`` (``std_msgs/Float64``,
m/s) at the first ``/clock`` at or after each multiple of ``1/publish_rate_hz`` simulated
seconds, with the ramp over the simulated time actually elapsed.

The roller is never stepped. Before it publishes anything the node takes the simulator's
roller speed (``/caster/state`` velocity[3]) as its actual speed; when ``speed`` was not
given at start (``-p``, a parameter file) that speed is also the set point, so a restarted
treadmill keeps the roller where it was. After a simulator restart (``/clock`` goes back,
the new simulator at rest) it takes the new simulator's speed again and ramps from there.
While no simulator runs nothing is published; ``/diagnostics`` (status ``treadmill``, on
the steady clock) says so.

Bad values (NaN, negative, above ``max_speed``; a ``max_speed`` below the current set point)
are rejected with a reason naming the value and the limit; the node keeps its old values.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from caster_sim.physics.params import SPEED_MAX_MPS
from caster_sim.ros.contract import (CLOCK_TOPIC, DIAGNOSTICS_QOS, DIAGNOSTICS_TOPIC,
                                     SPEED_QOS, SPEED_TOPIC, STATE_QOS, STATE_TOPIC,
                                     TREADMILL_NODE, roller_speed)
from caster_sim.ros.diagnostics import status_array
from caster_sim.ros.ros_params import (Decl, ValidatedParameters, finite_check,
                                       float_descriptor)
from caster_sim.ros.sim_watch import SimulatorWatch, default_to_sim_time, steady_clock
from caster_sim.ros.spin import run_node

NODE_NAME = TREADMILL_NODE
STATUS_PERIOD_S = 1.0      # steady clock


def declarations() -> list[Decl]:
    """Return every parameter of the treadmill, in declaration order."""
    return [
        Decl('max_speed', SPEED_MAX_MPS, float_descriptor(
            'highest roller speed the machine accepts as set point', 'm/s', 0.0,
            SPEED_MAX_MPS, low_open=True),
            finite_check(0.0, SPEED_MAX_MPS, unit='m/s', low_open=True)),
        Decl('speed', 0.0, float_descriptor(
            "roller speed set point, at most max_speed (not given: the simulator's speed)",
            'm/s', 0.0, SPEED_MAX_MPS), finite_check(0.0, SPEED_MAX_MPS, unit='m/s')),
        Decl('acceleration', 2.0, float_descriptor(
            'largest roller acceleration toward the set point (simulated time)', 'm/s^2',
            0.0, 100.0, low_open=True), finite_check(0.0, 100.0, unit='m/s^2', low_open=True)),
        Decl('publish_rate_hz', 100.0, float_descriptor(
            'messages on /treadmill/speed per simulated second (at most one per /clock)',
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
        default_to_sim_time(self)
        given = 'speed' in (getattr(self, '_parameter_overrides', {}) or {})
        self._params = ValidatedParameters(self, declarations(), validate=_validate,
                                           on_change=self._on_params)
        self._params.validate_all()
        v = self._params.values
        self._set_point = float(v['speed'])
        self._adopt_set_point = not given     # take the simulator's speed as set point
        self._accel = float(v['acceleration'])
        self._period_ns = round(1e9 / v['publish_rate_hz'])
        self._actual: float | None = None     # unknown until the simulator says
        self._t_ramp_ns: int | None = None     # simulated time of the last ramp step
        self._next_pub_ns = 0
        self._clock_ns: int | None = None          # the last /clock [ns]
        self._clock_step_ns: int | None = None     # the step of /clock before it
        self._pub = self.create_publisher(Float64, SPEED_TOPIC, SPEED_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               DIAGNOSTICS_QOS)
        self.create_subscription(JointState, STATE_TOPIC, self._on_state, STATE_QOS)
        self._watch = SimulatorWatch(self, on_clock=self._on_clock,
                                     on_restart=self._on_restart,
                                     on_alive=lambda alive: self._publish_status())
        self.create_timer(STATUS_PERIOD_S, self._publish_status, clock=steady_clock())
        start = f'{self._set_point:g} m/s' if given else "the simulator's speed"
        self.get_logger().info(
            f'treadmill: set point {start}, acceleration {self._accel:g} m/s^2, '
            f'{v["publish_rate_hz"]:g} Hz on {SPEED_TOPIC}')

    @property
    def actual_speed(self) -> float | None:
        """Return the actual roller speed [m/s], or None until the simulator has told it."""
        return self._actual

    def _on_params(self, changed: Mapping[str, Any]) -> None:
        if 'speed' in changed:
            self._set_point = float(changed['speed'])
            self._adopt_set_point = False
            self.get_logger().info(f'set point {self._set_point:g} m/s')
        if 'acceleration' in changed:
            self._accel = float(changed['acceleration'])
        if 'publish_rate_hz' in changed:
            self._period_ns = round(1e9 / float(changed['publish_rate_hz']))

    def _on_state(self, msg: JointState) -> None:
        if self._actual is not None:
            return
        v = roller_speed(msg)
        if not (math.isfinite(v) and 0.0 <= v <= SPEED_MAX_MPS):
            return
        self._actual = v
        self._t_ramp_ns = None
        if self._adopt_set_point:
            self._adopt_set_point = False
            if v <= self._params['max_speed']:
                # the parameter shows it too (ros2 param get); on_change sets _set_point
                self.set_parameters([Parameter('speed', Parameter.Type.DOUBLE, v)])
        self.get_logger().info(f"roller at {v:g} m/s (the simulator's speed): ramping from "
                               f'there to the set point {self._set_point:g} m/s')

    def _on_restart(self, t_old: float, t_new: float) -> None:
        self.get_logger().warning(
            f'{CLOCK_TOPIC} from t={t_old:.3f} s to t={t_new:.3f} s after silence or going '
            'back: the simulator restarted; waiting for its roller speed before publishing')
        self._actual = None
        self._t_ramp_ns = None
        self._next_pub_ns = 0
        self._clock_step_ns = None

    def _on_clock(self, t: float) -> None:
        now = self._watch.sim_time_ns
        last_step = self._clock_step_ns
        if self._clock_ns is not None and now > self._clock_ns:
            self._clock_step_ns = now - self._clock_ns
        self._clock_ns = now
        if self._actual is None:
            return
        if self._t_ramp_ns is not None and now > self._t_ramp_ns:
            # The simulator takes a new speed over its next tick, about one /clock step:
            # after a stall of this node (several /clock steps missed) the change is still
            # at most 1.5 steps' worth (1.5: the steps' jitter passes), so the roller never
            # sees a jump, at most 1.5 x `acceleration` for one tick.
            dt = now - self._t_ramp_ns
            if last_step is not None:
                dt = min(dt, 3 * last_step // 2)
            step = self._accel * dt * 1e-9
            error = self._set_point - self._actual
            self._actual = self._set_point if abs(error) <= step else \
                self._actual + math.copysign(step, error)
        self._t_ramp_ns = now
        if now >= self._next_pub_ns:
            self._next_pub_ns = (now // self._period_ns + 1) * self._period_ns
            self._pub.publish(Float64(data=self._actual))

    def _publish_status(self) -> None:
        alive = self._watch.alive
        if not alive:
            level, message = DiagnosticStatus.ERROR, self._watch.describe()
        elif self._actual is None:
            level = DiagnosticStatus.WARN
            message = f'waiting for the roller speed on {STATE_TOPIC}'
        else:
            level = DiagnosticStatus.OK
            message = f'roller {self._actual:g} m/s, set point {self._set_point:g} m/s'
        values = {'speed_mps': repr(self._actual if self._actual is not None else math.nan),
                  'set_point_mps': repr(self._set_point),
                  'acceleration_mps2': repr(self._accel),
                  'simulator_alive': 'true' if alive else 'false'}
        self._diag_pub.publish(status_array(self, level, message, values, NODE_NAME,
                                            'caster_bench'))


def main(args=None) -> int:
    """Entry point (``ros2 run``): spin until Ctrl-C or shutdown; 2 on a bad parameter."""
    return run_node(TreadmillNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
