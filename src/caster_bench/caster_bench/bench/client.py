"""An rclpy client that drives a running bench the way a ROS user does.

:class:`BenchClient` owns one node in a private rclpy Context (no signal handlers are
installed, so the caller keeps its own Ctrl-C handling), spun by an executor in a
background thread. It only uses the bench's public interfaces (README.md, "ROS interfaces"):

- parameters through the nodes' ``set_parameters`` services (``ros2 param set``):
  :meth:`set_parameters`, :meth:`set_speed`;
- ``/treadmill/speed`` and the roller speed in ``/caster/state``: :attr:`roller_speed`,
  :attr:`sim_speed`, :meth:`wait_speed_settled`;
- ``/pendulum/fire``: :meth:`fire` (the simulated time of the hit, from the simulator's
  acknowledgement on ``/caster_sim/hit_ack``), :meth:`call_fire`; ``/pendulum/state`` says
  when a refused fire can be tried again (:attr:`FireRefused.t_ready`);
- ``/shimmy/verdict`` and ``/shimmy/detected`` of ``/shimmy_detector``: :meth:`wait_verdict`,
  :attr:`verdicts`, :attr:`outcomes`; ``/shimmy_detector/state``: whether the detector
  would judge a hit now and has heard the roller speed (:meth:`missing`);
- ``/clock`` (``use_sim_time``): :meth:`now`, :meth:`wait_sim_time`.

Every value read here comes from a machine message of caster_sim.ros.contract, never
from the text of a reply or of /diagnostics.

All timeouts are wall-clock seconds. Example (an occurrence-speed sweep does this per
speed)::

    with BenchClient() as bench:
        bench.wait_ready(timeout=30)
        bench.set_speed(2.5)
        bench.wait_speed_settled(2.5, tol=0.01)
        t_hit = bench.fire()
        verdict = bench.wait_verdict(t_hit, timeout=60)
        print(verdict.shimmy, verdict.t_verdict - verdict.t_hit)
"""

from __future__ import annotations

import math
import os
import threading
import time
from typing import Any, Callable

from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray
from std_srvs.srv import Trigger

from caster_sim.ros.contract import (
    CLOCK_TOPIC, DETECTED_QOS, DETECTED_TOPIC, DETECTOR_NODE, DETECTOR_STATE_QOS,
    DETECTOR_STATE_TOPIC, FIRE_SERVICE, HIT_ACK_QOS, HIT_ACK_TOPIC, HIT_TOPIC, IMU_TOPIC,
    OUTCOME_SUPERSEDED, PENDULUM_NODE, PENDULUM_STATE_QOS, PENDULUM_STATE_TOPIC,
    RESET_SERVICE, SERVICE_QOS, SIM_NODE, SPEED_READER_QOS, SPEED_TOPIC, STATE_QOS, STATE_TOPIC,
    SWIVEL_TORQUE_TOPIC, TREADMILL_NODE, VERDICT_QOS, VERDICT_TOPIC, DetectorState, HitAck,
    PendulumState, Verdict, decode_ack, decode_detector_state, decode_pendulum_state,
    decode_verdict, roller_speed, speed_problem)

from .definition import DAMPER_NODE
from .processes import BenchError

SAME_HIT_S = 1e-9        # the same double: t_hit comes from the ack, the verdict repeats it
# The connections a hit needs (README.md, "ROS interfaces"): (topic, 'pub' or 'sub', node name).
# /pendulum/hit and the detector's acks are volatile: a hit published before the simulator
# and the detector have matched is lost for them, so wait_ready() waits for the whole graph.
REQUIRED_ENDPOINTS: tuple[tuple[str, str, str], ...] = (
    (HIT_TOPIC, 'pub', PENDULUM_NODE),
    (HIT_TOPIC, 'sub', SIM_NODE),
    (HIT_ACK_TOPIC, 'pub', SIM_NODE),
    (HIT_ACK_TOPIC, 'sub', PENDULUM_NODE),
    (HIT_ACK_TOPIC, 'sub', DETECTOR_NODE),
    (IMU_TOPIC, 'pub', SIM_NODE),
    (IMU_TOPIC, 'sub', DETECTOR_NODE),
    (SPEED_TOPIC, 'pub', TREADMILL_NODE),
    (SPEED_TOPIC, 'sub', SIM_NODE),
    (SPEED_TOPIC, 'sub', DETECTOR_NODE),
    (VERDICT_TOPIC, 'pub', DETECTOR_NODE),
    (DETECTOR_STATE_TOPIC, 'pub', DETECTOR_NODE),
)
# ... and with the swivel damper on the bench (caster_bench.bench.definition.DAMPER): the
# loop closed, so that a hit finds the controller on it.
DAMPER_ENDPOINTS: tuple[tuple[str, str, str], ...] = (
    (SWIVEL_TORQUE_TOPIC, 'pub', DAMPER_NODE),
    (SWIVEL_TORQUE_TOPIC, 'sub', SIM_NODE),
    (IMU_TOPIC, 'sub', DAMPER_NODE),
)

_POLL_S = 0.01
DETECTOR_STATE_FRESH_S = 2.5   # wall s; the detector publishes its state every second


class BenchTimeout(BenchError, TimeoutError):
    """A wait ran out of (wall-clock) time."""


class FireRefused(BenchError):
    """The pendulum refused to fire.

    ``t_ready``: when it re-arms (simulated time [s], from /pendulum/state), None if it does
    not refuse for swinging.
    """

    def __init__(self, message: str, t_ready: float | None = None):
        super().__init__(message)
        self.message = message
        self.t_ready = t_ready


class ParameterRejected(BenchError):
    """A node rejected a parameter value (``reason`` is the node's)."""

    def __init__(self, node: str, name: str, value: Any, reason: str):
        super().__init__(f'/{node} rejected {name}={value!r}: {reason}')
        self.node, self.name, self.value, self.reason = node, name, value, reason


class HitSuperseded(BenchError):
    """A later hit came before this hit's verdict, so it gets none (ShimmyCriterion)."""


class HitNotJudged(BenchError):
    """The detector did not judge the hit: its Imu samples do not cover the window.

    ``verdict`` is the detector's record, its ``state`` the reason.
    """

    def __init__(self, verdict: Verdict):
        super().__init__(f'the hit at t={verdict.t_hit:.6f} s was not judged by '
                         f'/{DETECTOR_NODE}: {verdict.state}')
        self.verdict = verdict


class BenchClient:
    """Drives a running bench (see the module doc). Use as a context manager or close().

    Args:
        node_name: name of the client node (default ``caster_bench_client_<pid>``).
        use_sim_time: measure :meth:`now` on ``/clock`` (the bench's simulated time).
        domain_id: ROS domain (default: ``ROS_DOMAIN_ID`` of the environment).
        on_verdict: called (from the spin thread) with every new :class:`Verdict`, also
            the outcomes that are no verdict (superseded, abandoned, not judged).
        required_endpoints: (topic, 'pub'/'sub', node) that :meth:`wait_ready` waits for
            (default :data:`REQUIRED_ENDPOINTS`, the whole bench).
    """

    def __init__(self, node_name: str | None = None, *, use_sim_time: bool = True,
                 domain_id: int | None = None,
                 on_verdict: Callable[[Verdict], None] | None = None,
                 required_endpoints=REQUIRED_ENDPOINTS):
        self._required_endpoints = tuple(required_endpoints)
        self._context = Context()
        rclpy.init(context=self._context, domain_id=domain_id)
        self._cond = threading.Condition()
        self._verdicts: dict[float, Verdict] = {}     # by hit_id, every outcome
        self._verdict_order: list[Verdict] = []       # judged ones, in arrival order
        self._outcome_order: list[Verdict] = []       # every outcome, in arrival order
        self._detector_state: DetectorState | None = None
        self._detector_state_wall = -math.inf         # steady time it arrived
        self._pendulum_state: PendulumState | None = None
        self._detected: list[bool] = []
        self._acks: dict[float, HitAck] = {}
        self._ack_order: list[HitAck] = []
        self._speed = math.nan
        self._sim_speed = math.nan
        self._on_verdict = on_verdict
        self._param_clients: dict[tuple[str, type], Any] = {}
        try:
            self.node = Node(node_name or f'caster_bench_client_{os.getpid()}',
                             context=self._context, start_parameter_services=False,
                             parameter_overrides=[Parameter('use_sim_time',
                                                            value=bool(use_sim_time))])
            n = self.node
            n.create_subscription(Float64MultiArray, DETECTOR_STATE_TOPIC,
                                  self._on_detector_state, DETECTOR_STATE_QOS)
            n.create_subscription(Bool, DETECTED_TOPIC, self._on_detected, DETECTED_QOS)
            n.create_subscription(Float64MultiArray, VERDICT_TOPIC, self._on_verdict_msg,
                                  VERDICT_QOS)
            n.create_subscription(Float64MultiArray, HIT_ACK_TOPIC, self._on_ack,
                                  HIT_ACK_QOS)
            n.create_subscription(Float64MultiArray, PENDULUM_STATE_TOPIC,
                                  self._on_pendulum_state, PENDULUM_STATE_QOS)
            n.create_subscription(Float64, SPEED_TOPIC, self._on_speed, SPEED_READER_QOS)
            n.create_subscription(JointState, STATE_TOPIC, self._on_state, STATE_QOS)
            self._fire_client = n.create_client(Trigger, FIRE_SERVICE, qos_profile=SERVICE_QOS)
            self._reset_client = n.create_client(Trigger, RESET_SERVICE,
                                                 qos_profile=SERVICE_QOS)
            self._executor = SingleThreadedExecutor(context=self._context)
            self._executor.add_node(n)
        except BaseException:
            self._context.try_shutdown()
            raise
        self._thread = threading.Thread(target=self._spin, name='bench-client-spin',
                                        daemon=True)
        self._thread.start()
        self._closed = False

    # ---- life cycle -----------------------------------------------------------------------
    def _spin(self) -> None:
        try:
            self._executor.spin()
        except (ExternalShutdownException, KeyboardInterrupt):
            pass

    def close(self) -> None:
        """Stop the client's executor and thread, destroy its node and shut its context down.

        A second call does nothing.
        """
        if self._closed:
            return
        self._closed = True
        self._executor.shutdown(timeout_sec=2.0)
        self._thread.join(timeout=5.0)
        self.node.destroy_node()
        self._context.try_shutdown()

    def __enter__(self) -> 'BenchClient':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- callbacks (spin thread) ----------------------------------------------------------
    def _on_detector_state(self, msg: Float64MultiArray) -> None:
        try:
            state = decode_detector_state(msg.data)
        except ValueError:
            return
        with self._cond:
            self._detector_state = state
            self._detector_state_wall = time.monotonic()
            self._cond.notify_all()

    def _on_verdict_msg(self, msg: Float64MultiArray) -> None:
        try:
            v = decode_verdict(msg.data)
        except ValueError:
            return
        with self._cond:
            old = self._verdicts.get(v.hit_id)
            new = old is None
            # a restarted detector may report an old hit again (not judged): the first
            # verdict stays
            if new or not old.judged:
                self._verdicts[v.hit_id] = v
            if new:
                self._outcome_order.append(v)
            if new and v.judged:
                self._verdict_order.append(v)
            self._cond.notify_all()
        if new and self._on_verdict is not None:
            self._on_verdict(v)

    def _on_ack(self, msg: Float64MultiArray) -> None:
        try:
            ack = decode_ack(msg.data)
        except ValueError:
            return
        with self._cond:
            if ack.hit_id not in self._acks:
                self._ack_order.append(ack)
            self._acks[ack.hit_id] = ack
            self._cond.notify_all()

    def _on_pendulum_state(self, msg: Float64MultiArray) -> None:
        try:
            state = decode_pendulum_state(msg.data)
        except ValueError:
            return
        with self._cond:
            self._pendulum_state = state
            self._cond.notify_all()

    def _on_detected(self, msg: Bool) -> None:
        with self._cond:
            self._detected.append(bool(msg.data))
            self._cond.notify_all()

    def _on_speed(self, msg: Float64) -> None:
        if speed_problem(msg.data) is not None:
            return                     # as every reader: a rogue value is no roller speed
        with self._cond:
            self._speed = float(msg.data)
            self._cond.notify_all()

    def _on_state(self, msg: JointState) -> None:
        v = roller_speed(msg)
        if not math.isnan(v):
            with self._cond:
                self._sim_speed = v
                self._cond.notify_all()

    def _find(self, t_hit: float) -> Verdict | None:
        for v in self._verdicts.values():
            if abs(v.t_hit - t_hit) <= SAME_HIT_S:
                return v
        return None

    # ---- state ----------------------------------------------------------------------------
    def now(self) -> float:
        """Return the client's clock [s]: simulated time with use_sim_time (0 before /clock)."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    @property
    def roller_speed(self) -> float:
        """The last actual roller speed from /treadmill/speed [m/s] (nan before any)."""
        with self._cond:
            return self._speed

    @property
    def sim_speed(self) -> float:
        """The roller speed the simulator last ran at (/caster/state), m/s; nan before."""
        with self._cond:
            return self._sim_speed

    @property
    def verdicts(self) -> list[Verdict]:
        """Every verdict seen so far, in order."""
        with self._cond:
            return list(self._verdict_order)

    @property
    def outcomes(self) -> list[Verdict]:
        """Every outcome of a watched hit (verdicts and the others), in order."""
        with self._cond:
            return list(self._outcome_order)

    def detector_state(self) -> DetectorState | None:
        """Return the last /shimmy_detector/state (None before any)."""
        with self._cond:
            return self._detector_state

    @property
    def detected(self) -> list[bool]:
        """Every /shimmy/detected value received so far (the first may be a latched one)."""
        with self._cond:
            return list(self._detected)

    @property
    def hits(self) -> list[tuple[float, float, float]]:
        """Every hit the simulator applied: (t_applied_s, duration_s, peak_N)."""
        with self._cond:
            return [(a.t_applied, a.duration, a.peak) for a in self._ack_order if a.applied]

    @property
    def acks(self) -> list[HitAck]:
        """Every acknowledgement of the simulator seen (applied or rejected), in order."""
        with self._cond:
            return list(self._ack_order)

    def pendulum_state(self) -> PendulumState | None:
        """Return the last /pendulum/state (None before any)."""
        with self._cond:
            return self._pendulum_state

    # ---- waiting ------------------------------------------------------------------------
    def _wait(self, predicate: Callable[[], Any], timeout: float,
              what: Callable[[], str]):
        """Wait until predicate() (checked under the lock) is not None; return it."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                value = predicate()
                if value is not None:
                    return value
                left = deadline - time.monotonic()
                if left <= 0:
                    raise BenchTimeout(f'timed out after {timeout:g} s waiting for {what()}')
                self._cond.wait(min(left, 0.05))   # also re-checks clock-based predicates

    def missing(self) -> list[str]:
        """Return what is not up yet for a usable bench (empty list: ready)."""
        out = []
        graph = {}
        for topic, kind, node in self._required_endpoints:
            if (topic, kind) not in graph:
                infos = (self.node.get_publishers_info_by_topic(topic) if kind == 'pub'
                         else self.node.get_subscriptions_info_by_topic(topic))
                graph[topic, kind] = {i.node_name for i in infos}
            if node not in graph[topic, kind]:
                out.append(f'/{node} {"publishing" if kind == "pub" else "subscribing"} '
                           f'{topic}')
        if not self._fire_client.service_is_ready():
            out.append(f'service {FIRE_SERVICE}')
        if not self._param_client(TREADMILL_NODE, SetParameters).service_is_ready():
            out.append(f'service /{TREADMILL_NODE}/set_parameters')
        if self.node.get_parameter('use_sim_time').value and self.now() <= 0.0:
            out.append(CLOCK_TOPIC)
        with self._cond:
            det, age = self._detector_state, time.monotonic() - self._detector_state_wall
        # The detector says it every wall second: an older state is a stopped detector's.
        if det is None or age > DETECTOR_STATE_FRESH_S or not det.ready:
            out.append(f'/{DETECTOR_NODE} ready to judge ({DETECTOR_STATE_TOPIC}: Imu '
                       'samples coming, the window fits the stream)')
        elif math.isnan(det.roller_speed):
            out.append(f'/{DETECTOR_NODE} hearing {SPEED_TOPIC} ({DETECTOR_STATE_TOPIC})')
        if math.isnan(self.sim_speed):
            out.append(STATE_TOPIC)
        # The pendulum's own count of matched hit subscriptions (/pendulum/state): the
        # graph seen here can be complete before the pendulum has matched them (then a hit
        # would be lost).
        state = self.pendulum_state()
        wanted = len(self.node.get_subscriptions_info_by_topic(HIT_TOPIC))
        if state is None or not state.simulator_alive:
            out.append(f'{PENDULUM_STATE_TOPIC} with the simulator alive')
        elif state.hit_subscribers < wanted:
            out.append(f'/{PENDULUM_NODE} matched with all {wanted} subscriptions of '
                       f'{HIT_TOPIC} (has {state.hit_subscribers})')
        if math.isnan(self.roller_speed):
            out.append(SPEED_TOPIC)
        return out

    def wait_ready(self, timeout: float = 30.0) -> None:
        """Wait until every node answers and hears what it needs (:meth:`missing`).

        That is: the services of /pendulum and /treadmill, /clock, a /pendulum/state of a
        pendulum that sees the simulator and has matched every subscription of
        /pendulum/hit, /treadmill/speed and /caster/state received here, a
        /shimmy_detector/state (at most 2.5 wall s old) of a detector that would judge a hit
        now and has heard /treadmill/speed, and the endpoints of :data:`REQUIRED_ENDPOINTS`
        in the graph. Discovery on a busy machine can take seconds, and a volatile hit
        published before it is complete is lost for whoever was not matched yet.
        """
        deadline = time.monotonic() + timeout
        while True:
            missing = self.missing()
            if not missing:
                return
            if time.monotonic() > deadline:
                raise BenchTimeout(f'bench not ready after {timeout:g} s: no '
                                   + ', '.join(missing))
            time.sleep(0.05)

    def wait_sim_time(self, t: float, timeout: float) -> float:
        """Wait until the simulated time reaches ``t`` [s]; return the time then."""
        def reached():
            now = self.now()
            return now if now >= t else None
        return self._wait(reached, timeout,
                          lambda: f'simulated time t={t:g} s (now {self.now():.3f} s)')

    # ---- parameters -----------------------------------------------------------------------
    def _param_client(self, node: str, srv_type):
        key = (node, srv_type)
        if key not in self._param_clients:
            suffix = 'set_parameters' if srv_type is SetParameters else 'get_parameters'
            self._param_clients[key] = self.node.create_client(srv_type, f'/{node}/{suffix}')
        return self._param_clients[key]

    def _call(self, client, request, timeout: float):
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                raise BenchTimeout(f'service {client.srv_name} not available after '
                                   f'{timeout:g} s: is the bench running (same '
                                   f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")})?')
            time.sleep(_POLL_S)
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        if not done.wait(max(0.0, deadline - time.monotonic())):
            client.remove_pending_request(future)
            raise BenchTimeout(f'no answer from {client.srv_name} within {timeout:g} s')
        if future.exception() is not None:
            raise BenchError(f'{client.srv_name} failed: {future.exception()}')
        return future.result()

    def set_parameters(self, node: str, timeout: float = 10.0, **values) -> None:
        """Set parameters of ``/node`` atomically in order (as ``ros2 param set`` does).

        Raises ParameterRejected with the node's reason when a value is refused (the node
        keeps its previous values).
        """
        request = SetParameters.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        response = self._call(self._param_client(node, SetParameters), request, timeout)
        for (name, value), result in zip(values.items(), response.results):
            if not result.successful:
                raise ParameterRejected(node, name, value, result.reason)

    def get_parameters(self, node: str, *names: str, timeout: float = 10.0) -> dict:
        """Return the values of parameters ``names`` of node ``node``, by name.

        Waits at most ``timeout`` wall seconds for the service and its answer (BenchTimeout).
        """
        request = GetParameters.Request(names=list(names))
        response = self._call(self._param_client(node, GetParameters), request, timeout)
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}

    def set_speed(self, speed: float, timeout: float = 10.0) -> None:
        """Set the roller speed set point [m/s] (parameter ``speed`` of /treadmill)."""
        self.set_parameters(TREADMILL_NODE, timeout, speed=float(speed))

    def wait_speed_settled(self, speed: float, tol: float = 0.01, timeout: float = 60.0
                           ) -> float:
        """Wait until the roller runs at ``speed`` within ``tol`` [m/s]; return its speed.

        Both the treadmill (/treadmill/speed) and the simulator (the roller speed in
        /caster/state) must report it, so a verdict after this is for that speed.
        """
        def settled():
            if abs(self._speed - speed) <= tol and abs(self._sim_speed - speed) <= tol:
                return self._speed
            return None
        return self._wait(settled, timeout, lambda: (
            f'roller speed {speed:g} +- {tol:g} m/s (treadmill {self._speed:g} m/s, '
            f'simulator {self._sim_speed:g} m/s)'))

    # ---- the pendulum and the verdicts -------------------------------------------------
    def reset_caster(self, timeout: float = 10.0) -> None:
        """Put the caster back to straight running (/caster_sim/reset).

        As the operator steadies it by hand between two runs of the paper's experiment.
        """
        response = self._call(self._reset_client, Trigger.Request(), timeout)
        if not response.success:
            raise BenchError(f'{RESET_SERVICE} refused: {response.message}')

    def call_fire(self, timeout: float = 10.0) -> tuple[bool, str]:
        """Call /pendulum/fire: (success, message) as the pendulum answered."""
        response = self._call(self._fire_client, Trigger.Request(), timeout)
        return bool(response.success), str(response.message)

    def fire(self, timeout: float = 10.0) -> float:
        """Fire the pendulum; return the simulated time the simulator applied the hit [s].

        The time is the ``t_applied_s`` of the simulator's acknowledgement of the hit the
        pendulum reports on /pendulum/state. Raises FireRefused (with ``t_ready`` while
        the pendulum swings) if the pendulum refuses.
        """
        return self.fire_ack(timeout).t_applied

    def fire_ack(self, timeout: float = 10.0) -> HitAck:
        """Fire the pendulum; the simulator's acknowledgement of the hit (see :meth:`fire`)."""
        # the count of applied hits before this fire tells its hit from an earlier one
        before = self._wait(lambda: self._pendulum_state, timeout,
                            lambda: f'/{PENDULUM_NODE} ({PENDULUM_STATE_TOPIC}, service '
                            f'{FIRE_SERVICE}): is the bench running?')
        hits_before = before.hits
        success, message = self.call_fire(timeout)
        if not success:
            state = self.pendulum_state()
            swinging = (state is not None and math.isfinite(state.t_ready)
                        and state.simulator_alive and state.sim_time < state.t_ready)
            raise FireRefused(message, state.t_ready if swinging else None)

        def fired():
            state = self._pendulum_state
            if state is None or state.hits <= hits_before:
                return None
            return self._acks.get(state.last_hit_id)
        return self._wait(fired, timeout, lambda: (
            f'the acknowledgement of the hit on {HIT_ACK_TOPIC} and {PENDULUM_STATE_TOPIC}'))

    def wait_verdict(self, t_hit: float | None = None, timeout: float = 60.0) -> Verdict:
        """Return the detector's verdict for the hit at ``t_hit`` (None: the next new verdict).

        Raises HitSuperseded if a later hit restarted the watch first (or the simulator
        restarted), HitNotJudged if the detector's samples did not cover the hit's window,
        BenchTimeout if no verdict comes within ``timeout`` wall seconds.
        """
        n_before = len(self.verdicts)

        def ready():
            if t_hit is None:
                return self._verdict_order[n_before] if len(self._verdict_order) > n_before \
                    else None
            v = self._find(t_hit)
            if v is not None and v.unjudged:
                raise HitNotJudged(v)
            if v is not None and not v.judged:
                raise HitSuperseded(f'the hit at t={t_hit:.6f} s gets no verdict: '
                                    + ('a later hit came before it' if
                                       v.outcome == OUTCOME_SUPERSEDED else
                                       'the simulator restarted'))
            return v

        def what():
            det = self._detector_state
            return ('a verdict' + (f' for the hit at t={t_hit:.6f} s' if t_hit is not None
                                   else '')
                    + (f' (detector: ready {det.ready}, last Imu at '
                       f't={det.last_imu_stamp:.3f} s, simulator alive '
                       f'{det.simulator_alive})' if det is not None else ''))
        return self._wait(ready, timeout, what)
