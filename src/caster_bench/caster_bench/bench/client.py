"""An rclpy client that drives a running bench the way a ROS user does.

:class:`BenchClient` owns one node in a private rclpy Context (no signal handlers are
installed, so the caller keeps its own Ctrl-C handling), spun by an executor in a
background thread. It only uses the bench's public interfaces (README.md, "ROS interfaces"):

- parameters through the nodes' ``set_parameters`` services (``ros2 param set``):
  :meth:`set_parameters`, :meth:`set_speed`;
- ``/treadmill/speed`` and the roller speed in ``/caster/state``: :attr:`roller_speed`,
  :attr:`sim_speed`, :meth:`wait_speed_settled`;
- ``/pendulum/fire``: :meth:`fire` (the simulated time of the hit), :meth:`call_fire`;
- ``/diagnostics`` and ``/shimmy/detected`` of ``/shimmy_detector``: :meth:`wait_verdict`,
  :attr:`verdicts`, :meth:`detector_status`;
- ``/clock`` (``use_sim_time``): :meth:`now`, :meth:`wait_sim_time`.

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

from dataclasses import dataclass
import math
import os
import re
import threading
import time
from typing import Any, Callable, Mapping

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray
from std_srvs.srv import Trigger

from .processes import BenchError

FIRE_SERVICE = '/pendulum/fire'
RESET_SERVICE = '/caster_sim/reset'
HIT_TOPIC = '/pendulum/hit'
SPEED_TOPIC = '/treadmill/speed'
DETECTED_TOPIC = '/shimmy/detected'
DIAGNOSTICS_TOPIC = '/diagnostics'
DETECTOR_STATUS = 'shimmy_detector'
PENDULUM_STATUS = 'pendulum'
TREADMILL_NODE = 'treadmill'
# The pendulum's answer says "t_hit=<seconds>" (caster_bench.nodes.pendulum_node).
T_HIT_PATTERN = re.compile(r't_hit=([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)')
T_READY_PATTERN = re.compile(r't_ready=([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)')
SAME_HIT_S = 1e-5        # the response prints t_hit to the microsecond
IMU_TOPIC = '/caster/imu'
STATE_TOPIC = '/caster/state'     # velocity[3]: the roller speed the simulator runs at
# The connections a hit needs (README.md, "ROS interfaces"): (topic, 'pub' or 'sub', node name).
# /pendulum/hit is volatile: a hit published before the simulator and the detector have
# matched the pendulum is lost for them, so wait_ready() waits for the whole graph.
REQUIRED_ENDPOINTS: tuple[tuple[str, str, str], ...] = (
    (HIT_TOPIC, 'pub', 'pendulum'),
    (HIT_TOPIC, 'sub', 'caster_sim'),
    (HIT_TOPIC, 'sub', DETECTOR_STATUS),
    (IMU_TOPIC, 'pub', 'caster_sim'),
    (IMU_TOPIC, 'sub', DETECTOR_STATUS),
    (SPEED_TOPIC, 'pub', TREADMILL_NODE),
    (SPEED_TOPIC, 'sub', 'caster_sim'),
    (SPEED_TOPIC, 'sub', DETECTOR_STATUS),
)

_POLL_S = 0.01


class BenchTimeout(BenchError, TimeoutError):
    """A wait ran out of (wall-clock) time."""


class FireRefused(BenchError):
    """The pendulum refused to fire (still swinging, or no simulated time yet)."""

    def __init__(self, message: str):
        super().__init__(message)
        self.message = message
        m = T_READY_PATTERN.search(message)
        self.t_ready: float | None = float(m.group(1)) if m else None


class ParameterRejected(BenchError):
    """A node rejected a parameter value (``reason`` is the node's)."""

    def __init__(self, node: str, name: str, value: Any, reason: str):
        super().__init__(f'/{node} rejected {name}={value!r}: {reason}')
        self.node, self.name, self.value, self.reason = node, name, value, reason


class HitSuperseded(BenchError):
    """A later hit came before this hit's verdict, so it gets none (ShimmyCriterion)."""


@dataclass(frozen=True)
class Verdict:
    """The detector's verdict for one hit (from its /diagnostics status).

    t_hit, t_verdict: simulated time [s]; shimmy: the vibration continued for the whole
    duration; amplitude [m/s^2], frequency [Hz] over the last window before the verdict;
    roller_speed [m/s] at the verdict; imu_lost: Imu samples the detector missed so far.
    """

    t_hit: float
    t_verdict: float
    shimmy: bool
    amplitude: float
    frequency: float
    roller_speed: float
    imu_lost: int

    @property
    def delay(self) -> float:
        """Simulated seconds from the hit to the verdict."""
        return self.t_verdict - self.t_hit

    @property
    def state(self) -> str:
        return 'shimmy' if self.shimmy else 'decayed'

    def describe(self) -> str:
        return (f'hit at t={self.t_hit:.3f} s: {"SHIMMY" if self.shimmy else "no shimmy"} '
                f'({self.state} at t={self.t_verdict:.3f} s, {self.delay:.3f} s after the hit; '
                f'amplitude {self.amplitude:.3g} m/s^2, frequency {self.frequency:.3g} Hz, '
                f'roller {self.roller_speed:.3g} m/s, {self.imu_lost} Imu samples lost)')


@dataclass(frozen=True)
class NodeStatus:
    """A /diagnostics status of a bench node (level, message, values by key)."""

    level: int
    message: str
    values: Mapping[str, str]

    @property
    def state(self) -> str:
        return self.values.get('state', '')

    def number(self, key: str) -> float:
        try:
            return float(self.values[key])
        except (KeyError, ValueError):
            return math.nan


def _level(level) -> int:
    return int.from_bytes(level, 'little') if isinstance(level, bytes) else int(level)


def _verdict_of(values: Mapping[str, str]) -> Verdict | None:
    if values.get('state') not in ('shimmy', 'decayed'):
        return None
    try:
        t_hit, t_verdict = float(values['t_hit_s']), float(values['verdict_time_s'])
    except (KeyError, ValueError):
        return None
    if not (math.isfinite(t_hit) and math.isfinite(t_verdict)):
        return None

    def num(key):
        try:
            return float(values.get(key, 'nan'))
        except ValueError:
            return math.nan
    return Verdict(t_hit, t_verdict, values['state'] == 'shimmy', num('amplitude_mps2'),
                   num('frequency_hz'), num('roller_speed_mps'),
                   int(values.get('imu_lost', '0') or 0))


class BenchClient:
    """Drives a running bench (see the module doc). Use as a context manager or close().

    Args:
        node_name: name of the client node (default ``caster_bench_client_<pid>``).
        use_sim_time: measure :meth:`now` on ``/clock`` (the bench's simulated time).
        domain_id: ROS domain (default: ``ROS_DOMAIN_ID`` of the environment).
        on_verdict: called (from the spin thread) with every new :class:`Verdict`.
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
        self._verdicts: dict[float, Verdict] = {}
        self._verdict_order: list[Verdict] = []
        self._superseded: list[float] = []
        self._status: NodeStatus | None = None
        self._pendulum: NodeStatus | None = None
        self._detected: list[bool] = []
        self._hits: list[tuple[float, float, float]] = []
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
            n.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics,
                                  QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
            n.create_subscription(Bool, DETECTED_TOPIC, self._on_detected, QoSProfile(
                depth=1, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL))
            n.create_subscription(Float64, SPEED_TOPIC, self._on_speed, QoSProfile(
                depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
            n.create_subscription(JointState, STATE_TOPIC, self._on_state, 10)
            n.create_subscription(Float64MultiArray, HIT_TOPIC, self._on_hit, QoSProfile(
                depth=10, reliability=ReliabilityPolicy.RELIABLE,
                history=HistoryPolicy.KEEP_LAST))
            self._fire_client = n.create_client(Trigger, FIRE_SERVICE)
            self._reset_client = n.create_client(Trigger, RESET_SERVICE)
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
    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        new = []
        with self._cond:
            for st in msg.status:
                if st.name == PENDULUM_STATUS:
                    self._pendulum = NodeStatus(_level(st.level), st.message,
                                                    {kv.key: kv.value for kv in st.values})
                if st.name != DETECTOR_STATUS:
                    continue
                values = {kv.key: kv.value for kv in st.values}
                self._status = NodeStatus(_level(st.level), st.message, values)
                v = _verdict_of(values)
                if v is not None and self._find(v.t_hit) is None:
                    self._verdicts[v.t_hit] = v
                    self._verdict_order.append(v)
                    new.append(v)
                if 'superseded_hit_s' in values:
                    self._superseded.append(float(values['superseded_hit_s']))
            self._cond.notify_all()
        if self._on_verdict is not None:
            for v in new:
                self._on_verdict(v)

    def _on_detected(self, msg: Bool) -> None:
        with self._cond:
            self._detected.append(bool(msg.data))
            self._cond.notify_all()

    def _on_speed(self, msg: Float64) -> None:
        with self._cond:
            self._speed = float(msg.data)
            self._cond.notify_all()

    def _on_state(self, msg: JointState) -> None:
        if len(msg.velocity) >= 4:
            with self._cond:
                self._sim_speed = float(msg.velocity[3])
                self._cond.notify_all()

    def _on_hit(self, msg: Float64MultiArray) -> None:
        with self._cond:
            self._hits.append(tuple(float(x) for x in msg.data[:3]))
            self._cond.notify_all()

    def _find(self, t_hit: float) -> Verdict | None:
        for t, v in self._verdicts.items():
            if abs(t - t_hit) <= SAME_HIT_S:
                return v
        return None

    # ---- state ----------------------------------------------------------------------------
    def now(self) -> float:
        """The client's clock [s]: simulated time with use_sim_time (0 before any /clock)."""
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
    def detected(self) -> list[bool]:
        """Every /shimmy/detected value received so far (the first may be a latched one)."""
        with self._cond:
            return list(self._detected)

    @property
    def hits(self) -> list[tuple[float, float, float]]:
        """Every /pendulum/hit seen: (t_start_s, duration_s, peak_N)."""
        with self._cond:
            return list(self._hits)

    def detector_status(self) -> NodeStatus | None:
        """The last /diagnostics status of /shimmy_detector (None before any)."""
        with self._cond:
            return self._status

    def pendulum_status(self) -> NodeStatus | None:
        """The last /diagnostics status of /pendulum (None before any)."""
        with self._cond:
            return self._pendulum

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
        """What is not up yet for a usable bench (empty list: ready)."""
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
            out.append('/clock')
        detector = self.detector_status()
        if detector is None:
            out.append(f'/diagnostics of /{DETECTOR_STATUS}')
        elif math.isnan(detector.number('roller_speed_mps')):
            out.append(f'/{DETECTOR_STATUS} hearing {SPEED_TOPIC}')
        if math.isnan(self.sim_speed):
            out.append(STATE_TOPIC)
        # The pendulum's own count of matched hit subscriptions: the graph seen here can
        # be complete before the pendulum has matched them (then a hit would be lost).
        pendulum = self.pendulum_status()
        wanted = len(self.node.get_subscriptions_info_by_topic(HIT_TOPIC))
        if pendulum is None:
            out.append(f'/diagnostics of /{PENDULUM_STATUS}')
        elif pendulum.number('hit_subscribers') < wanted:
            out.append(f'/{PENDULUM_STATUS} matched with all {wanted} subscriptions of '
                       f'{HIT_TOPIC} (has {pendulum.values.get("hit_subscribers")})')
        if math.isnan(self.roller_speed):
            out.append(SPEED_TOPIC)
        return out

    def wait_ready(self, timeout: float = 30.0) -> None:
        """Wait until every node answers and hears what it needs (:meth:`missing`).

        That is: the services of /pendulum and /treadmill, /clock, a status of /pendulum
        matched with every subscription of /pendulum/hit, a status of /shimmy_detector that
        hears /treadmill/speed, /caster/state, and the topics of :data:`REQUIRED_ENDPOINTS`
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
        """Put the caster back to straight running (/caster_sim/reset), as the operator
        steadies it by hand between two runs of the paper's experiment."""
        response = self._call(self._reset_client, Trigger.Request(), timeout)
        if not response.success:
            raise BenchError(f'{RESET_SERVICE} refused: {response.message}')

    def call_fire(self, timeout: float = 10.0) -> tuple[bool, str]:
        """Call /pendulum/fire: (success, message) as the pendulum answered."""
        response = self._call(self._fire_client, Trigger.Request(), timeout)
        return bool(response.success), str(response.message)

    def fire(self, timeout: float = 10.0) -> float:
        """Fire the pendulum; return the simulated time of the hit [s].

        Raises FireRefused (with ``t_ready`` when it says so) if the pendulum refuses.
        """
        success, message = self.call_fire(timeout)
        if not success:
            raise FireRefused(message)
        m = T_HIT_PATTERN.search(message)
        if m is None:
            raise BenchError(f'the pendulum fired but its answer names no t_hit: {message!r}')
        return float(m.group(1))

    def wait_verdict(self, t_hit: float | None = None, timeout: float = 60.0) -> Verdict:
        """The detector's verdict for the hit at ``t_hit`` (None: the next new verdict).

        Raises HitSuperseded if a later hit restarted the watch first, BenchTimeout if no
        verdict comes within ``timeout`` wall seconds.
        """
        n_before = len(self.verdicts)

        def ready():
            if t_hit is None:
                return self._verdict_order[n_before] if len(self._verdict_order) > n_before \
                    else None
            v = self._find(t_hit)
            if v is None and any(abs(s - t_hit) <= SAME_HIT_S for s in self._superseded):
                raise HitSuperseded(f'the hit at t={t_hit:.6f} s was superseded by a later '
                                    'hit before its verdict')
            return v

        def what():
            status = self._status
            return ('a verdict' + (f' for the hit at t={t_hit:.6f} s' if t_hit is not None
                                   else '')
                    + (f' (detector: {status.message})' if status is not None else ''))
        return self._wait(ready, timeout, what)
