"""`ros2 run caster_bench detector_node`: node /shimmy_detector, the paper's shimmy criterion.

Shimmy is a lateral vibration that continues for more than ten seconds after the pendulum
hit (Ioi et al., Sec. IV-B). The criterion itself is :class:`caster_sim.shimmy.ShimmyCriterion`
(the same object the offline simulation and the analysis of recordings use); this node only
feeds it:

- ``/caster/imu`` (sensor_msgs/msg/Imu): ``linear_acceleration.y`` stamped with
  ``header.stamp`` (simulated time), so the ten seconds are simulated seconds at any
  real-time factor. Received raw (CDR bytes) and drained in a tight loop: at a real-time
  factor of 5 this is 5,000 messages per second. Lost samples are counted from the
  publication sequence numbers by :mod:`caster_bench.sample_loss` (the bench's one count)
  and reported (``imu_lost``): the gaps after the first sample received and the start of a
  restarted simulator; what was published before the first sample this node received is
  logged, not counted (it was not watching yet).
- ``/pendulum/hit`` (std_msgs/msg/Float64MultiArray, [t_start_s, duration_s, peak_N]): starts
  the watch at t_start.
- ``/treadmill/speed`` (std_msgs/msg/Float64): the roller speed, reported with the verdicts.

Every hit gets a verdict (``decayed`` as soon as the amplitude drops below ``threshold``,
``shimmy`` once it has stayed above until ``duration`` after the hit), published on
``/shimmy/detected`` (std_msgs/msg/Bool, transient local) and on ``/diagnostics``. A hit that
comes before the previous hit's verdict restarts the watch (as ShimmyCriterion defines): the
superseded hit is reported on ``/diagnostics`` (``superseded_hit_s``) and gets no Bool.
``/diagnostics`` also carries a status once per second of the node's clock.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool, Float64, Float64MultiArray

from caster_sim.nodes.ros_params import Decl, spec_descriptor, ValidatedParameters
from caster_sim.physics.params import ParameterError, ParamSpec
from caster_sim.shimmy import (DECAYED, DURATION_S, IDLE, SHIMMY, THRESHOLD_MPS2, WATCHING,
                               WINDOW_S, ShimmyCriterion)
from caster_sim.nodes.spin import run_node

from caster_bench.cdr import imu_stamp_accel
from caster_bench.sample_loss import SequenceCounter, stamp_ns

NODE_NAME = 'shimmy_detector'
STATUS_NAME = 'shimmy_detector'
IMU_TOPIC = '/caster/imu'
HIT_TOPIC = '/pendulum/hit'
SPEED_TOPIC = '/treadmill/speed'
DETECTED_TOPIC = '/shimmy/detected'
DIAGNOSTICS_TOPIC = '/diagnostics'
HARDWARE_ID = 'caster_bench'

# The publisher keeps 10000 (README.md, "ROS interfaces"); a deeper reader queue absorbs a burst of
# several wall seconds at high real-time factors before anything is dropped.
IMU_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                     reliability=ReliabilityPolicy.RELIABLE)
HIT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
# Best effort matches a reliable or a best-effort publisher; only the latest speed matters.
SPEED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.BEST_EFFORT)
DETECTED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                             reliability=ReliabilityPolicy.RELIABLE)

PARAMS: dict[str, tuple[float, ParamSpec]] = {
    'threshold': (THRESHOLD_MPS2, ParamSpec(
        'm/s^2', 'lateral acceleration amplitude (half peak-to-peak over window) below which '
        'the vibration counts as over', 0.0, 1.0e4, low_open=True)),
    'duration': (DURATION_S, ParamSpec(
        's', 'how long after a hit the vibration must continue to count as shimmy '
        '(the paper: ten seconds)', 0.0, 3600.0, low_open=True)),
    'window': (WINDOW_S, ParamSpec(
        's', 'sliding window of the amplitude; shorter than duration, at least one '
        'Imu sample', 0.0, 10.0, low_open=True)),
}
HISTORY_S = 1.0          # samples kept for the frequency estimate (and a criterion rebuild)
N_DT_ESTIMATE = 20       # samples used to measure the Imu interval
PERIODIC_S = 1.0         # periodic diagnostics, node clock (simulated with use_sim_time)


def _fmt(x: float) -> str:
    return repr(float(x))


class DetectorNode(Node):
    """Node /shimmy_detector: ShimmyCriterion on the Imu stream, a verdict for every hit."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._crit: ShimmyCriterion | None = None
        self._dt: float | None = None
        self._t_buf: list[float] = []      # drained, not yet fed
        self._a_buf: list[float] = []
        self._seq_buf: list[int] = []       # publication sequence numbers, not yet counted
        self._ns_buf: list[int] = []        # their stamps [ns]
        self._loss = SequenceCounter()
        self._hist_t = np.empty(0)          # last HISTORY_S of fed samples
        self._hist_a = np.empty(0)
        self._t_last: float | None = None
        self._t_first: float | None = None
        self._received = 0
        self._lost = 0
        self._lost_reported = 0
        self._t_hit: float | None = None
        self._verdict = None
        self._hits = 0
        self._verdicts = 0
        self._speed = math.nan
        # Declared with validation registered first (ros_params): params-file and
        # command-line values are checked too, and a bad one stops the node.
        self._params = ValidatedParameters(
            self, [Decl(name, default, spec_descriptor(spec), check=spec.check)
                   for name, (default, spec) in PARAMS.items()],
            validate=self._validate, on_change=self._applied)
        self._params.validate_all()
        self._detected_pub = self.create_publisher(Bool, DETECTED_TOPIC, DETECTED_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               DIAGNOSTICS_QOS)
        self._imu_sub = self.create_subscription(Imu, IMU_TOPIC, self._on_imu, IMU_QOS,
                                                 raw=True)
        self._hit_sub = self.create_subscription(Float64MultiArray, HIT_TOPIC, self._on_hit,
                                                 HIT_QOS)
        self._speed_sub = self.create_subscription(Float64, SPEED_TOPIC, self._on_speed,
                                                   SPEED_QOS)
        self._timer = self.create_timer(PERIODIC_S, self._periodic)
        self.get_logger().info(
            f'watching {IMU_TOPIC}: shimmy when the amplitude stays >= '
            f'{self._p("threshold"):g} m/s^2 for {self._p("duration"):g} s after a hit')

    # ---- parameters -----------------------------------------------------------------------
    def _p(self, name: str) -> float:
        return self._params[name]

    def _validate(self, candidate, changed) -> None:
        window, duration = candidate['window'], candidate['duration']
        if window >= duration:
            raise ParameterError(f'window={window:g} s must be shorter than '
                                 f'duration={duration:g} s')
        if self._dt is not None and window < self._dt:
            raise ParameterError(f'window={window:g} s is shorter than one Imu sample '
                                 f'({self._dt:g} s)')

    def _applied(self, changed) -> None:
        self.get_logger().info('parameters changed: ' + ', '.join(
            f'{k}={v:g}' for k, v in changed.items()))
        if self._crit is not None:
            self._rebuild(self._dt)

    def _rebuild(self, dt: float) -> None:
        """A new criterion (new parameters or Imu interval), keeping history and watch."""
        self._dt = dt
        self._crit = ShimmyCriterion(self._p('threshold'), self._p('duration'),
                                     self._p('window'), dt, HISTORY_S)
        if self._hist_t.size:
            self._crit.update(self._hist_t, self._hist_a)
        if self._t_hit is not None and self._verdict is None:
            self._crit.hit(self._t_hit)

    # ---- inputs ---------------------------------------------------------------------------
    def _on_speed(self, msg: Float64) -> None:
        self._speed = msg.data

    def _on_hit(self, msg: Float64MultiArray) -> None:
        if len(msg.data) < 1 or not math.isfinite(msg.data[0]):
            self.get_logger().warning(f'ignored a malformed hit: data={list(msg.data)}')
            return
        self._flush()
        t_hit = float(msg.data[0])
        superseded = self._t_hit if (self._t_hit is not None and self._verdict is None) \
            else None
        self._t_hit = t_hit
        self._verdict = None
        self._hits += 1
        if self._crit is not None:
            self._crit.hit(t_hit)
        if superseded is not None:
            self.get_logger().warning(
                f'hit at t={t_hit:.6f} s came before the verdict of the hit at '
                f't={superseded:.6f} s: watching the new hit (the old one gets no verdict)')
        else:
            self.get_logger().info(f'hit at t={t_hit:.6f} s: watching')
        self._publish_status(superseded=superseded)

    def _on_imu(self, raw: bytes, info) -> None:
        # One executor round trip per message cannot keep up with several thousand per
        # second in Python: take everything already queued right here.
        tb, ab, sb, nb = self._t_buf, self._a_buf, self._seq_buf, self._ns_buf
        t, a = imu_stamp_accel(raw)
        tb.append(t)
        ab.append(a)
        sb.append(info['publication_sequence_number'] or 0)
        nb.append(stamp_ns(raw))
        handle = self._imu_sub.handle
        with handle:
            while len(tb) < 20000:
                taken = handle.take_message(Imu, True)
                if taken is None:
                    break
                t, a = imu_stamp_accel(taken[0])
                tb.append(t)
                ab.append(a)
                sb.append(taken[1]['publication_sequence_number'] or 0)
                nb.append(stamp_ns(taken[0]))
        self._flush()

    def _flush(self) -> None:
        """Feed the drained samples to the criterion; publish any verdict."""
        if self._seq_buf:
            first = self._loss.received == 0
            self._loss.feed(self._seq_buf, self._ns_buf)
            self._seq_buf, self._ns_buf = [], []
            if first and self._loss.before_first:
                self.get_logger().info(
                    f'{self._loss.before_first} Imu samples were published before the first '
                    'one this detector received (it started late; not counted as lost)')
            # lost while watching: gaps, and the start of a restarted simulator
            lost = self._loss.lost_since_first - self._lost
            self._lost = self._loss.lost_since_first
            if lost:
                self.get_logger().warning(
                    f'{lost} Imu samples lost ({self._lost} in all, by sequence numbers: '
                    f'{self._loss.in_gaps} in gaps, the rest at the start of a restarted '
                    'simulator): the detector fell behind or the stream was cut',
                    throttle_duration_sec=1.0)
        if not self._t_buf:
            return
        t = np.asarray(self._t_buf)
        a = np.asarray(self._a_buf)
        self._t_buf, self._a_buf = [], []
        if self._t_last is not None and t[0] < self._t_last - 1.0:
            self._restart(float(t[0]))
        # Only strictly increasing stamps count (repeats and stragglers are dropped).
        ref = -math.inf if self._t_last is None else self._t_last
        keep = t > np.maximum.accumulate(np.concatenate([[ref], t[:-1]]))
        t, a = t[keep], a[keep]
        if not t.size:
            return
        if self._dt is None:
            if t.size < N_DT_ESTIMATE:        # too few to measure the interval: wait
                self._t_buf, self._a_buf = list(t), list(a)
                return
            self._rebuild(float(np.median(np.diff(t))))
        elif t.size >= 50:
            dt = float(np.median(np.diff(t)))
            if abs(dt - self._dt) > 0.05 * self._dt:
                self.get_logger().info(f'Imu interval changed: {self._dt:g} s -> {dt:g} s')
                self._rebuild(dt)
        self._received += t.size
        if self._t_first is None:
            self._t_first = float(t[0])
        self._t_last = float(t[-1])
        n_keep = int(round(HISTORY_S / self._dt)) + 1
        self._hist_t = np.concatenate([self._hist_t, t])[-n_keep:]
        self._hist_a = np.concatenate([self._hist_a, a])[-n_keep:]
        for verdict in self._crit.update(t, a):
            self._on_verdict(verdict)

    def _restart(self, t0: float) -> None:
        self.get_logger().warning(
            f'Imu stamps jumped back from t={self._t_last:.6f} s to t={t0:.6f} s (simulator '
            'restarted?): history cleared' + (
                f', the watch of the hit at t={self._t_hit:.6f} s abandoned'
                if self._t_hit is not None and self._verdict is None else ''))
        self._t_last = None
        self._t_first = None
        self._hist_t = np.empty(0)
        self._hist_a = np.empty(0)
        if self._t_hit is not None and self._verdict is None:
            self._t_hit = None
        if self._dt is not None:
            self._rebuild(self._dt)

    # ---- outputs --------------------------------------------------------------------------
    def _on_verdict(self, verdict) -> None:
        self._verdict = verdict
        self._verdicts += 1
        self._detected_pub.publish(Bool(data=bool(verdict.shimmy)))
        self.get_logger().info(self._status_text())
        self._publish_status()

    def _state(self) -> str:
        """idle (no hit yet), watching (a hit without verdict), or the last verdict."""
        if self._verdict is not None:
            return SHIMMY if self._verdict.shimmy else DECAYED
        return WATCHING if self._t_hit is not None else IDLE

    def _status_text(self) -> str:
        state = self._state()
        v = self._verdict
        if state == SHIMMY and v is not None:
            text = (f'shimmy: the vibration continued {v.t_verdict - v.t_hit:.3f} s after the '
                    f'hit at t={v.t_hit:.6f} s (amplitude {v.amplitude:.3g} m/s^2, '
                    f'{v.frequency:.3g} Hz, roller {self._speed:.3g} m/s)')
        elif state == DECAYED and v is not None:
            text = (f'decayed: the vibration fell below {self._p("threshold"):g} m/s^2 '
                    f'{v.t_verdict - v.t_hit:.3f} s after the hit at t={v.t_hit:.6f} s')
        elif state == WATCHING:
            text = f'watching the hit at t={self._t_hit:.6f} s'
        elif self._crit is None:
            text = f'idle: no {IMU_TOPIC} samples yet'
        else:
            text = 'idle: waiting for a hit on ' + HIT_TOPIC
        if self._lost:
            text += f'; {self._lost} Imu samples lost so far'
        return text

    def _publish_status(self, superseded: float | None = None) -> None:
        crit = self._crit
        state = self._state()
        v = self._verdict
        if v is not None:
            amplitude, frequency, t_verdict = v.amplitude, v.frequency, v.t_verdict
        else:
            amplitude = crit.amplitude if crit is not None else math.nan
            frequency = crit.frequency if crit is not None else math.nan
            t_verdict = math.nan
        values = {
            'state': state,
            'amplitude_mps2': _fmt(amplitude),
            'frequency_hz': _fmt(frequency),
            'roller_speed_mps': _fmt(self._speed),
            't_hit_s': _fmt(self._t_hit if self._t_hit is not None else math.nan),
            'verdict_time_s': _fmt(t_verdict),
            'imu_lost': str(self._lost),
            'imu_received': str(self._received),
            'imu_interval_s': _fmt(self._dt if self._dt is not None else math.nan),
            'first_imu_stamp_s': _fmt(self._t_first if self._t_first is not None
                                      else math.nan),
            'last_imu_stamp_s': _fmt(self._t_last if self._t_last is not None else math.nan),
            'hits': str(self._hits),
            'verdicts': str(self._verdicts),
            'threshold_mps2': _fmt(self._p('threshold')),
            'duration_s': _fmt(self._p('duration')),
        }
        if superseded is not None:
            values['superseded_hit_s'] = _fmt(superseded)
        lost_now = self._lost > self._lost_reported
        self._lost_reported = self._lost
        level = DiagnosticStatus.WARN if (state == SHIMMY or lost_now or crit is None) \
            else DiagnosticStatus.OK
        status = DiagnosticStatus(
            level=level, name=STATUS_NAME, message=self._status_text(),
            hardware_id=HARDWARE_ID,
            values=[KeyValue(key=k, value=str(x)) for k, x in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    def _periodic(self) -> None:
        self._flush()
        self._publish_status()


def main(args=None) -> int:
    """Entry point (``ros2 run``): spin until Ctrl-C or shutdown; 2 on a bad parameter."""
    return run_node(DetectorNode, NODE_NAME, args)

if __name__ == '__main__':
    raise SystemExit(main())
