"""`ros2 run caster_bench detector_node`: node /shimmy_detector, the paper's shimmy criterion.

Shimmy is a lateral vibration that continues for more than ten seconds after the pendulum
hit (Ioi et al., Sec. IV-B). The criterion itself is
:class:`caster_sim.physics.shimmy.ShimmyCriterion` (the same object the offline
simulation and the analysis of recordings use); this node only feeds it:

- ``/caster/imu`` (sensor_msgs/msg/Imu): ``linear_acceleration.y`` stamped with
  ``header.stamp`` (simulated time), so the ten seconds are simulated seconds at any
  real-time factor. Received raw (CDR bytes) and drained in a tight loop: at a real-time
  factor of 5 this is 5,000 messages per second. Lost samples are counted from the
  publication sequence numbers by :mod:`caster_bench.sample_loss` (the bench's one count)
  and reported (``imu_lost``): the gaps after the first sample received and the start of a
  restarted simulator; what was published before the first sample this node received is
  logged, not counted (it was not watching yet).
- ``/caster_sim/hit_ack`` (caster_sim.ros.contract.HitAck): a hit the simulator applied
  starts the watch at its ``t_applied``; rejected hits are never watched.
- ``/treadmill/speed`` (std_msgs/msg/Float64): the roller speed, reported with the verdicts.

Every hit gets a verdict (``decayed`` as soon as the amplitude drops below ``threshold``,
``shimmy`` once it has stayed above until ``duration`` after the hit), published on
``/shimmy/verdict`` (machine-readable, caster_sim.ros.contract.Verdict, with the hit's id),
``/shimmy/detected`` (std_msgs/msg/Bool, transient local) and ``/diagnostics``. A hit that
comes before the previous hit's verdict restarts the watch (as ShimmyCriterion defines): the
superseded hit gets outcome ``superseded`` on ``/shimmy/verdict`` and no Bool.
``/diagnostics`` also carries a status once per wall second (steady clock: it keeps coming
when the simulator stops, and then says so). A ``window`` that holds fewer than two samples
of the stream is an ERROR on ``/diagnostics`` (no verdicts until it fits), never a crash.

A window the detector's samples do not cover is never judged (caster_bench.coverage): a
hit before its first sample (it started late, or its reader was not fed yet), a gap of
samples inside the window, or an Imu stream that stops while the simulator's ``/clock``
runs on ends the watch with an ``unjudged`` outcome on ``/shimmy/verdict`` (no Bool),
WARN on ``/diagnostics`` with the reason (ERROR while the stream stays silent).
``/shimmy_detector/state`` (caster_sim.ros.contract.DetectorState, transient local) says
for programs whether a hit applied now would be judged and which roller speed it heard.

The rules (the watch, the coverage, the interval, the losses, the status) are the plain
engine :class:`caster_bench.detection.watch.ShimmyWatch`; this module declares the
parameters, takes the messages and publishes what the engine decides.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool, Float64, Float64MultiArray

from caster_bench.detection.watch import ERROR, OK, ShimmyWatch, WARN
from caster_bench.sample_loss import stamp_ns
from caster_sim.physics.params import ParamSpec
from caster_sim.physics.shimmy import DURATION_S, THRESHOLD_MPS2, WINDOW_S
from caster_sim.ros.cdr import imu_stamp_accel
from caster_sim.ros.contract import (
    DETECTED_QOS, DETECTED_TOPIC, DETECTOR_NODE, DETECTOR_STATE_QOS, DETECTOR_STATE_TOPIC,
    DIAGNOSTICS_QOS, DIAGNOSTICS_TOPIC, HIT_ACK_QOS, HIT_ACK_TOPIC, IMU_LIVE_QOS, IMU_TOPIC,
    SPEED_READER_QOS, SPEED_TOPIC, VERDICT_QOS, VERDICT_TOPIC, DetectorState, decode_ack,
    encode_detector_state, encode_verdict, speed_problem)
from caster_sim.ros.diagnostics import status_array
from caster_sim.ros.ros_params import Decl, spec_descriptor, ValidatedParameters
from caster_sim.ros.sim_watch import SimulatorWatch, default_to_sim_time, steady_clock
from caster_sim.ros.spin import run_node

NODE_NAME = DETECTOR_NODE
STATUS_NAME = DETECTOR_NODE
HARDWARE_ID = 'caster_bench'
LEVELS = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN, ERROR: DiagnosticStatus.ERROR}

# The amplitude (half peak-to-peak) needs a whole period of the vibration: caster shimmy
# lies at 10 to 50 Hz, so a window below one 50 Hz period measures nothing meaningful.
WINDOW_MIN_S = 0.02

PARAMS: dict[str, tuple[float, ParamSpec]] = {
    'threshold': (THRESHOLD_MPS2, ParamSpec(
        'm/s^2', 'lateral acceleration amplitude (half peak-to-peak over window) below which '
        'the vibration counts as over', 0.0, 1.0e4, low_open=True)),
    'duration': (DURATION_S, ParamSpec(
        's', 'how long after a hit the vibration must continue to count as shimmy '
        '(the paper: ten seconds)', 0.0, 3600.0, low_open=True)),
    'window': (WINDOW_S, ParamSpec(
        's', 'sliding window of the amplitude; shorter than duration, at least two Imu '
        'samples, at least one period of a 50 Hz vibration', WINDOW_MIN_S, 10.0)),
}
PERIODIC_S = 1.0         # periodic diagnostics, steady (wall) clock


def declarations() -> list[Decl]:
    """Return every parameter of the detector, in declaration order."""
    return [Decl(name, default, spec_descriptor(spec), check=spec.check)
            for name, (default, spec) in PARAMS.items()]


FINISH_ACK_TIMEOUT_S = 1.0
MAX_DRAIN = 20000        # samples taken at most in one drain


class DetectorNode(Node):
    """Node /shimmy_detector: ShimmyCriterion on the Imu stream, a verdict for every hit."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        default_to_sim_time(self)
        self._eng = ShimmyWatch(
            lambda name: self._params[name], self.get_logger(),
            on_verdict=lambda v: self._verdict_pub.publish(encode_verdict(v)),
            on_detected=lambda shimmy: self._detected_pub.publish(Bool(data=shimmy)),
            on_status=lambda: self._publish_status())
        # Declared with validation registered first (ros_params): params-file and
        # command-line values are checked too, and a bad one stops the node.
        self._params = ValidatedParameters(
            self, declarations(),
            validate=lambda candidate, changed: self._eng.validate(candidate),
            on_change=self._eng.applied)
        self._params.validate_all()
        self._detected_pub = self.create_publisher(Bool, DETECTED_TOPIC, DETECTED_QOS)
        self._verdict_pub = self.create_publisher(Float64MultiArray, VERDICT_TOPIC,
                                                  VERDICT_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               DIAGNOSTICS_QOS)
        self._state_pub = self.create_publisher(Float64MultiArray, DETECTOR_STATE_TOPIC,
                                                DETECTOR_STATE_QOS)
        self._ready_sent: bool | None = None
        self._speed_sent = False
        self._imu_sub = self.create_subscription(Imu, IMU_TOPIC, self._on_imu, IMU_LIVE_QOS,
                                                 raw=True)
        # Transient local: an ack sent before the simulator's writer matched this reader
        # still arrives (a volatile one would be lost, and its hit never judged); acks
        # sent long before they arrive (the history) are left alone by the engine.
        self._ack_sub = self.create_subscription(Float64MultiArray, HIT_ACK_TOPIC,
                                                 self._on_ack, HIT_ACK_QOS)
        self._speed_sub = self.create_subscription(Float64, SPEED_TOPIC, self._on_speed,
                                                   SPEED_READER_QOS)
        self._watch = SimulatorWatch(self, on_restart=self._on_sim_restart,
                                     on_alive=self._on_alive)
        self._timer = self.create_timer(PERIODIC_S, self._periodic, clock=steady_clock())
        self.get_logger().info(
            f'watching {IMU_TOPIC}: shimmy when the amplitude stays >= '
            f'{self._params["threshold"]:g} m/s^2 for {self._params["duration"]:g} s after '
            'a hit')

    # ---- inputs ---------------------------------------------------------------------------
    def _on_speed(self, msg: Float64) -> None:
        problem = speed_problem(msg.data)     # as the simulator: a rogue value is no speed
        if problem is not None:
            self.get_logger().warning(problem, throttle_duration_sec=5.0)
            return
        self._eng.speed = msg.data
        if not self._speed_sent:         # a client waits for the first speed heard
            self._speed_sent = True
            self._publish_state()

    def _on_ack(self, msg: Float64MultiArray, info) -> None:
        """Hand an applied hit to the engine; rejected hits are never watched."""
        try:
            ack = decode_ack(msg.data)
        except ValueError as e:
            self.get_logger().warning(f'ignored a malformed acknowledgement: {e}')
            return
        if not ack.applied:
            self.get_logger().info(f'not watched: {ack.reason}')
            return
        if not (math.isfinite(ack.t_applied) and ack.t_applied >= 0.0):
            # no simulator sends it (its time starts at 0): it would pass for a restart
            self.get_logger().warning(
                'ignored an acknowledgement of an applied hit without a finite time >= 0: '
                f't_applied_s={ack.t_applied!r}')
            return
        sent_ns = info['source_timestamp']
        self._eng.on_ack(ack.t_applied, ack.hit_id, sent_ns * 1e-9,
                         (info['received_timestamp'] - sent_ns) * 1e-9)

    def _on_imu(self, raw: bytes, info) -> None:
        # One executor round trip per message cannot keep up with several thousand per
        # second in Python: take everything already queued right here.
        self._take(raw, info)
        self._eng.heard()
        self._drain()
        self._eng.flush()
        if not self._ready_sent and self._ready():    # a client waits for this at once
            self._publish_state()

    def _take(self, raw: bytes, info) -> None:
        """Buffer one Imu sample for the engine (stamp, acceleration, message info)."""
        eng = self._eng
        t, a = imu_stamp_accel(raw)
        eng.t_buf.append(t)
        eng.a_buf.append(a)
        eng.sent_buf.append(info['source_timestamp'] * 1e-9)
        eng.seq_buf.append(info['publication_sequence_number'] or 0)
        eng.ns_buf.append(stamp_ns(raw))

    def _drain(self) -> None:
        """Take every Imu sample already queued (also before judging a silence)."""
        tb = self._eng.t_buf
        n0 = len(tb)
        handle = self._imu_sub.handle
        with handle:
            while len(tb) < MAX_DRAIN:
                taken = handle.take_message(Imu, True)
                if taken is None:
                    break
                self._take(*taken)
        if len(tb) > n0:
            self._eng.heard()

    def _on_sim_restart(self, t_old: float, t_new: float) -> None:
        self._eng.on_sim_restart(t_old, t_new)

    def _on_alive(self, alive: bool) -> None:
        self._drain()
        self._follow_conflict()
        self._publish_status()

    def _follow_conflict(self) -> None:
        """Ignore the Imu while two simulators publish (SimulatorWatch.conflict)."""
        self._eng.ignore(self._watch.describe() if self._watch.conflict else None)

    # ---- outputs --------------------------------------------------------------------------
    def _publish_status(self) -> None:
        level, message, values = self._eng.status(self._watch)
        self._diag_pub.publish(status_array(self, LEVELS[level], message, values,
                                            STATUS_NAME, HARDWARE_ID))
        self._publish_state()

    def _ready(self) -> bool:
        """Say whether a hit applied now would be judged (samples coming, window fits)."""
        return self._eng.ready(self._watch.alive, 2 * PERIODIC_S)

    def _publish_state(self, ready: bool | None = None) -> None:
        """/shimmy_detector/state, for programs (``ready`` False: as the node stops)."""
        ready = self._ready() if ready is None else ready
        self._ready_sent = ready
        e = self._eng
        self._state_pub.publish(encode_detector_state(DetectorState(
            ready, e.speed, e.dt if e.dt is not None else math.nan,
            e.t_last if e.t_last is not None else math.nan, e.received,
            e.lost, e.hits, e.verdicts, self._watch.alive)))

    def _periodic(self) -> None:
        self._drain()
        self._follow_conflict()
        self._eng.flush()
        self._eng.check_silence(self._watch)
        self._publish_status()

    def finish(self) -> None:
        """End the watch unjudged and say not ready, on SIGINT/SIGTERM.

        The watch in progress ends not judged (a restarted detector would not take it up),
        and a last state says not ready (a client must not take a stopped detector's last
        state for a live one); both delivered before the node goes.
        """
        self._eng.stop()
        self._publish_state(ready=False)
        for pub in (self._verdict_pub, self._state_pub):
            pub.wait_for_all_acked(Duration(seconds=FINISH_ACK_TIMEOUT_S))


def main(args=None) -> int:
    """Entry point (``ros2 run``): spin until Ctrl-C or shutdown; 2 on a bad parameter."""
    return run_node(DetectorNode, NODE_NAME, args, finish=True)


if __name__ == '__main__':
    raise SystemExit(main())
