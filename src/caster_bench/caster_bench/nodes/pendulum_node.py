"""`ros2 run caster_bench pendulum_node`: node /pendulum, the bench's disturbance generator.

The paper releases its pendulum from the same position every time, so every hit is the
same lateral force pulse at the swivel axis A (Ioi et al., Sec. II-B). Here a hit is a
half-sine pulse of ``peak_force`` [N] lasting ``duration`` [s] along ``direction`` (+1 = +y).

- service ``/pendulum/fire`` (std_srvs/srv/Trigger): announces a hit ``lead_time`` after
  the simulated time on ``/pendulum/hit`` and answers ``success: true`` only once the
  simulator acknowledged it as applied on ``/caster_sim/hit_ack`` (within ``ack_timeout``
  wall seconds). Refused while the pendulum still swings (``rearm_time`` simulated seconds
  after the last applied hit), while no simulator runs, and while a fire awaits its
  acknowledgement (answered at once). Every call is answered, also in a burst: the
  service keeps every request (contract.SERVICE_QOS). The simulated time is always
  the pendulum's own watch of ``/clock`` (caster_sim.ros.sim_watch), whatever
  ``use_sim_time``; a restarted simulator (its clock goes back) re-arms the pendulum.
- ``/pendulum/state`` (machine-readable, caster_sim.ros.contract.PendulumState) and
  ``/diagnostics`` (status ``pendulum``, ERROR while no simulator runs) on a steady
  1 Hz timer and at every change.
"""

from __future__ import annotations

import math
import random

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from caster_sim.physics.inputs import PULSE_SPECS, HalfSinePulse
from caster_sim.physics.params import ParameterError, ParamSpec
from caster_sim.ros.contract import (
    CLOCK_TOPIC, DIAGNOSTICS_QOS, DIAGNOSTICS_TOPIC, FIRE_SERVICE, HIT_ACK_QOS, HIT_ACK_TOPIC,
    HIT_QOS, HIT_TOPIC, PENDULUM_NODE, PENDULUM_STATE_QOS, PENDULUM_STATE_TOPIC,
    SERVICE_QOS, SIM_NODE, Hit, PendulumState, decode_ack, encode_hit, encode_pendulum_state,
    hit_id)
from caster_sim.ros.diagnostics import status_array
from caster_sim.ros.ros_params import (Decl, ValidatedParameters, int_descriptor,
                                       spec_descriptor)
from caster_sim.ros.sim_watch import SimulatorWatch, default_to_sim_time, steady_clock
from caster_sim.ros.spin import run_node

NODE_NAME = PENDULUM_NODE
STATUS_PERIOD_S = 1.0     # steady (wall) clock: keeps coming when /clock stops

# Defaults and ranges of the physics core's pulse (HalfSinePulse, PULSE_SPECS), so that
# every hit announced here is one the simulator accepts; the sign is `direction`'s.
_PEAK = PULSE_SPECS['peak']
FLOAT_PARAMS: dict[str, tuple[float, ParamSpec]] = {
    'peak_force': (HalfSinePulse.peak, ParamSpec(
        _PEAK.unit, 'peak of the half-sine lateral force pulse at A', 0.0, _PEAK.high,
        low_open=True)),
    'duration': (HalfSinePulse.duration, PULSE_SPECS['duration']),
    'rearm_time': (3.0, ParamSpec('s', 'simulated time after a hit during which a fire is '
                                  'refused (the pendulum still swings)', 0.0, 3600.0)),
    'lead_time': (0.5, ParamSpec('s', 'simulated time between the fire call and the hit '
                                 '(lets the hit reach the simulator before it is due)',
                                 0.0, 60.0)),
    'ack_timeout': (1.0, ParamSpec('s', 'wall time a fire waits for the simulator to '
                                   'acknowledge the hit', 0.0, 60.0, low_open=True)),
}


def check_direction(name: str, value) -> int:
    """Check a hit direction: +1 (+y) or -1 (-y)."""
    if value not in (1, -1):
        raise ParameterError(f'{name}={value!r} is not a direction; allowed -1 (-y) or +1 (+y)')
    return int(value)


DECLS = [Decl(name, default, spec_descriptor(spec), check=spec.check)
         for name, (default, spec) in FLOAT_PARAMS.items()] + [
    Decl('direction', 1, int_descriptor('direction of the hit: +1 = along +y (to the left), '
                                        '-1 = along -y', '1', -1, 1), check=check_direction)]


def declarations() -> list[Decl]:
    """Return every parameter of the pendulum, in declaration order."""
    return list(DECLS)


class PendulumNode(Node):
    """Node /pendulum: fires the same force pulse on request, refusing while it re-arms."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        default_to_sim_time(self)
        # Declared with validation registered first (ros_params): values from a params
        # file or the command line are checked too, and a bad one stops the node.
        self._params = ValidatedParameters(self, declarations())
        self._source = random.SystemRandom().randrange(1, 2**32)
        self._counter = 0
        self._last_hit: float | None = None     # simulated time of the last applied hit
        self._last_hit_id = math.nan
        self._hits = 0
        self._refused = 0                        # fire calls refused (every one is answered)
        self._firing = False
        self._pending: dict[float, Future] = {}
        self._hit_pub = self.create_publisher(Float64MultiArray, HIT_TOPIC, HIT_QOS)
        self._state_pub = self.create_publisher(Float64MultiArray, PENDULUM_STATE_TOPIC,
                                                PENDULUM_STATE_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               DIAGNOSTICS_QOS)
        # transient local: the ack of a first fire that beats discovery still arrives
        self.create_subscription(Float64MultiArray, HIT_ACK_TOPIC, self._on_ack, HIT_ACK_QOS)
        self._watch = SimulatorWatch(self, on_restart=self._on_restart,
                                     on_alive=lambda alive: self._publish_status())
        # Reentrant: while a fire awaits its acknowledgement, the calls that come meanwhile
        # are taken and answered at once (refused: a fire is waiting), and the ack
        # subscription and the timers (default group) still run; every request is queued
        # until taken (SERVICE_QOS), so a burst of calls all get their answer.
        self._fire_srv = self.create_service(Trigger, FIRE_SERVICE, self._on_fire,
                                             qos_profile=SERVICE_QOS,
                                             callback_group=ReentrantCallbackGroup())
        self._timer = self.create_timer(STATUS_PERIOD_S, self._publish_status,
                                        clock=steady_clock())
        self.get_logger().info(
            f'ready: {FIRE_SERVICE} fires {self._params["peak_force"]:g} N for '
            f'{self._params["duration"]:g} s along {self._params["direction"]:+d} y')

    # -- state --------------------------------------------------------------------------
    def _t_ready(self) -> float:
        return -math.inf if self._last_hit is None else \
            self._last_hit + self._params['rearm_time']

    def _state(self) -> PendulumState:
        now = self._watch.sim_time
        alive = self._watch.alive
        t_ready = self._t_ready()
        armed = alive and not self._firing and now is not None and now >= t_ready
        return PendulumState(armed, t_ready if self._last_hit is not None else math.nan,
                             self._hits, self._last_hit_id,
                             self._last_hit if self._last_hit is not None else math.nan,
                             alive, now if now is not None else math.nan,
                             self._hit_pub.get_subscription_count())

    def _on_restart(self, t_old: float, t_new: float) -> None:
        self.get_logger().warning(
            f'{CLOCK_TOPIC} from t={t_old:.3f} s to t={t_new:.3f} s after silence or going '
            'back: the simulator restarted; re-armed')
        self._last_hit = None
        self._publish_status()

    def _on_ack(self, msg: Float64MultiArray) -> None:
        try:
            ack = decode_ack(msg.data)
        except ValueError:
            return
        future = self._pending.get(ack.hit_id)
        if future is not None and not future.done():
            future.set_result(ack)

    # -- the service --------------------------------------------------------------------
    def _refusal(self) -> str | None:
        if not self._watch.alive:
            return f'refused: {self._watch.describe()}' + (
                '' if self._watch.conflict else ': is the simulator running?')
        if self._firing:
            return 'refused: a fire is waiting for its acknowledgement'
        now = self._watch.sim_time
        t_ready = self._t_ready()
        if now < t_ready:
            return (f'refused: the pendulum still swings after the hit at '
                    f't={self._last_hit:.6f} s; it can fire again at t={t_ready:.6f} s '
                    f'(simulated time, in {t_ready - now:.3f} s; rearm_time='
                    f'{self._params["rearm_time"]:g} s)')
        if self._hit_pub.get_subscription_count() == 0:
            return (f'refused: nobody subscribes {HIT_TOPIC}, the hit would act on nothing '
                    '(is the simulator running?)')
        return None

    async def _on_fire(self, request, response):
        refusal = self._refusal()
        if refusal is not None:
            response.success, response.message = False, refusal
            self._refused += 1
            # a burst of calls is answered one by one: the log says it once a second
            self.get_logger().info(refusal, throttle_duration_sec=1.0)
            return response
        # in whole nanoseconds, like the stamps: t_hit is the double nearest to its decimal
        t_hit = (self._watch.sim_time_ns + round(self._params['lead_time'] * 1e9)) / 1e9
        self._counter += 1
        hit = Hit(t_hit, self._params['duration'],
                  math.copysign(self._params['peak_force'], self._params['direction']),
                  hit_id(self._source, self._counter))
        ack = await self._announce(hit)
        if ack is None:
            response.success = False
            response.message = (f'no acknowledgement from /{SIM_NODE} within '
                                f'{self._params["ack_timeout"]:g} s: is the simulator running?')
        elif not ack.applied:
            response.success, response.message = False, ack.reason
        else:
            self._last_hit, self._last_hit_id = ack.t_applied, ack.hit_id
            self._hits += 1
            response.success = True
            response.message = (f'{ack.reason}: half-sine {hit.peak:+g} N along y for '
                                f'{hit.duration:g} s')
        self.get_logger().info(response.message)
        self._publish_status()
        return response

    async def _announce(self, hit: Hit):
        """Publish ``hit`` and wait (wall clock) for its acknowledgement; None if none."""
        future = Future()
        self._pending[hit.hit_id] = future
        self._firing = True

        def expire():
            if not future.done():
                future.set_result(None)
        timer = self.create_timer(self._params['ack_timeout'], expire, clock=steady_clock())
        try:
            self._hit_pub.publish(encode_hit(hit))
            return await future
        finally:
            self.destroy_timer(timer)
            del self._pending[hit.hit_id]
            self._firing = False

    # -- status -------------------------------------------------------------------------
    def _publish_status(self) -> None:
        """``/pendulum/state`` and status ``pendulum`` on /diagnostics."""
        state = self._state()
        self._state_pub.publish(encode_pendulum_state(state))
        values = {
            'armed': 'true' if state.armed else 'false',
            't_ready_s': repr(state.t_ready),
            'last_hit_s': repr(state.last_t_hit),
            'hits': str(self._hits),
            'fires_refused': str(self._refused),
            'hit_subscribers': str(state.hit_subscribers),
            'simulator_alive': 'true' if state.simulator_alive else 'false',
            'sim_time_s': repr(state.sim_time),
            'peak_force_N': repr(float(self._params['peak_force'])),
            'duration_s': repr(float(self._params['duration'])),
            'direction': str(self._params['direction']),
            'lead_time_s': repr(float(self._params['lead_time'])),
            'rearm_time_s': repr(float(self._params['rearm_time'])),
        }
        if not state.simulator_alive:
            level, message = DiagnosticStatus.ERROR, self._watch.describe()
        elif not state.hit_subscribers:
            level, message = DiagnosticStatus.WARN, f'nobody subscribes {HIT_TOPIC}'
        else:
            level = DiagnosticStatus.OK
            message = 'armed' if state.armed else f'swinging until t={state.t_ready:.6f} s'
        self._diag_pub.publish(status_array(self, level, message, values, NODE_NAME,
                                            'caster_bench'))


def main(args=None) -> int:
    """Entry point (``ros2 run``): spin until Ctrl-C or shutdown; 2 on a bad parameter."""
    return run_node(PendulumNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
