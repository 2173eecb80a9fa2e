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
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool, Float64, Float64MultiArray

from caster_sim.physics.params import ParameterError, ParamSpec
from caster_sim.ros.contract import (
    DETECTED_QOS, DETECTED_TOPIC, DETECTOR_NODE, DIAGNOSTICS_QOS, DIAGNOSTICS_TOPIC,
    HIT_ACK_QOS, HIT_ACK_TOPIC, IMU_LIVE_QOS, IMU_TOPIC, OUTCOME_ABANDONED,
    OUTCOME_DECAYED, OUTCOME_SHIMMY, OUTCOME_SUPERSEDED, SPEED_READER_QOS, SPEED_TOPIC,
    VERDICT_QOS, VERDICT_TOPIC, Verdict, decode_ack, encode_verdict)
from caster_sim.ros.ros_params import Decl, spec_descriptor, ValidatedParameters
from caster_sim.ros.sim_watch import SimulatorWatch, default_to_sim_time, steady_clock
from caster_sim.ros.spin import run_node
from caster_sim.shimmy import (DECAYED, DURATION_S, IDLE, SHIMMY, THRESHOLD_MPS2, WATCHING,
                               WINDOW_S, ShimmyCriterion)

from caster_sim.ros.cdr import imu_stamp_accel
from caster_bench.sample_loss import SequenceCounter, stamp_ns

NODE_NAME = DETECTOR_NODE
STATUS_NAME = DETECTOR_NODE
HARDWARE_ID = 'caster_bench'

# The amplitude (half peak-to-peak) needs a whole period of the vibration: caster shimmy
# lies at 10 to 50 Hz, so a window below one 50 Hz period measures nothing meaningful.
WINDOW_MIN_S = 0.02
MIN_WINDOW_SAMPLES = 2   # a peak-to-peak needs two samples in the window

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
HISTORY_S = 1.0          # samples kept for the frequency estimate (and a criterion rebuild)
N_DT_ESTIMATE = 20       # samples used to measure the Imu interval
PERIODIC_S = 1.0         # periodic diagnostics, steady (wall) clock
STALE_ACK_S = 5.0        # an ack sent this many wall seconds before it arrives is history


def _fmt(x: float) -> str:
    return repr(float(x))


class DetectorNode(Node):
    """Node /shimmy_detector: ShimmyCriterion on the Imu stream, a verdict for every hit."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        default_to_sim_time(self)
        self._crit: ShimmyCriterion | None = None
        self._dt: float | None = None
        self._unfit: str | None = None      # why the window cannot judge this stream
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
        self._hit_id = math.nan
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
        self._verdict_pub = self.create_publisher(Float64MultiArray, VERDICT_TOPIC,
                                                  VERDICT_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               DIAGNOSTICS_QOS)
        self._imu_sub = self.create_subscription(Imu, IMU_TOPIC, self._on_imu, IMU_LIVE_QOS,
                                                 raw=True)
        # Transient local: an ack sent before the simulator's writer matched this reader
        # still arrives (a volatile one would be lost, and its hit never judged); acks
        # sent long before they arrive (the history) are left alone in _on_ack.
        self._ack_sub = self.create_subscription(Float64MultiArray, HIT_ACK_TOPIC,
                                                 self._on_ack, HIT_ACK_QOS)
        self._speed_sub = self.create_subscription(Float64, SPEED_TOPIC, self._on_speed,
                                                   SPEED_READER_QOS)
        self._watch = SimulatorWatch(self, on_restart=self._on_sim_restart,
                                     on_alive=lambda alive: self._publish_status())
        self._timer = self.create_timer(PERIODIC_S, self._periodic, clock=steady_clock())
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
        if self._dt is not None and window < MIN_WINDOW_SAMPLES * self._dt:
            raise ParameterError(
                f'window={window:g} s holds fewer than {MIN_WINDOW_SAMPLES} samples of the '
                f'Imu stream (interval {self._dt:g} s)')

    def _applied(self, changed) -> None:
        self.get_logger().info('parameters changed: ' + ', '.join(
            f'{k}={v:g}' for k, v in changed.items()))
        if self._dt is not None:
            self._rebuild(self._dt)

    def _rebuild(self, dt: float) -> None:
        """A new criterion (new parameters or Imu interval), keeping history and watch.

        A window that cannot hold two samples at this interval leaves no criterion: the
        node says why on /diagnostics (ERROR) and gives no verdict until it fits.
        """
        self._dt = dt
        window = self._p('window')
        if window < MIN_WINDOW_SAMPLES * dt:
            self._crit = None
            self._unfit = (f'window={window:g} s holds fewer than {MIN_WINDOW_SAMPLES} '
                           f'samples of the Imu stream (interval {dt:g} s): raise window or '
                           'imu_rate_hz; no verdicts until then')
            self.get_logger().error(self._unfit)
            self._publish_status()
            return
        self._unfit = None
        self._crit = ShimmyCriterion(self._p('threshold'), self._p('duration'), window, dt,
                                     HISTORY_S)
        if self._hist_t.size:
            self._crit.update(self._hist_t, self._hist_a)
        if self._t_hit is not None and self._verdict is None:
            self._crit.hit(self._t_hit)

    # ---- inputs ---------------------------------------------------------------------------
    def _on_speed(self, msg: Float64) -> None:
        self._speed = msg.data

    def _on_ack(self, msg: Float64MultiArray, info) -> None:
        """A hit the simulator applied starts a watch; rejected hits are never watched."""
        try:
            ack = decode_ack(msg.data)
        except ValueError as e:
            self.get_logger().warning(f'ignored a malformed acknowledgement: {e}')
            return
        if not ack.applied:
            self.get_logger().info(f'not watched: {ack.reason}')
            return
        age_s = (info['received_timestamp'] - info['source_timestamp']) * 1e-9
        if age_s > STALE_ACK_S:
            self.get_logger().info(
                f'not watched: hit {ack.hit_id:.0f} at t={ack.t_applied:.6f} s was '
                f'acknowledged {age_s:.1f} s ago, before this detector ran')
            return
        self._flush()
        if self._t_last is not None and ack.t_applied < self._t_last:
            # A simulator applies a hit at or after its own time, which is at or after every
            # stamp it published: this one comes from a restarted simulator whose first
            # samples (and /clock) have not arrived yet.
            self._restart(ack.t_applied)
        superseded = self._t_hit is not None and self._verdict is None
        if superseded:
            self.get_logger().warning(
                f'hit at t={ack.t_applied:.6f} s came before the verdict of the hit at '
                f't={self._t_hit:.6f} s: watching the new hit (the old one gets no verdict)')
            self._publish_verdict(OUTCOME_SUPERSEDED)
        self._t_hit, self._hit_id = ack.t_applied, ack.hit_id
        self._verdict = None
        self._hits += 1
        if self._crit is not None:
            self._crit.hit(self._t_hit)
        if not superseded:
            self.get_logger().info(f'hit at t={self._t_hit:.6f} s: watching')
        self._publish_status()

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
        if self._crit is not None:
            for verdict in self._crit.update(t, a):
                self._on_verdict(verdict)

    def _on_sim_restart(self, t_old: float, t_new: float) -> None:
        """/clock went back: a new simulator; its samples start a new history (a clock
        that only comes again after silence is judged by the stamps, in _flush)."""
        self._flush()
        if t_new < t_old and self._t_last is not None:
            self._restart(t_new)

    def _restart(self, t0: float) -> None:
        watching = self._t_hit is not None and self._verdict is None
        self.get_logger().warning(
            f'simulated time went back from t={self._t_last:.6f} s to t={t0:.6f} s (the '
            'simulator restarted): Imu history cleared' + (
                f', the watch of the hit at t={self._t_hit:.6f} s abandoned'
                if watching else ''))
        if watching:
            self._publish_verdict(OUTCOME_ABANDONED)
            self._t_hit = None
        self._t_last = None
        self._t_first = None
        self._hist_t = np.empty(0)
        self._hist_a = np.empty(0)
        if self._dt is not None:
            self._rebuild(self._dt)

    # ---- outputs --------------------------------------------------------------------------
    def _publish_verdict(self, outcome: int, verdict=None) -> None:
        """/shimmy/verdict for the watched hit: a verdict, or why it gets none."""
        crit = self._crit
        if verdict is not None:
            t_verdict, amplitude, frequency = (verdict.t_verdict, verdict.amplitude,
                                               verdict.frequency)
        else:
            t_verdict = math.nan
            amplitude = crit.amplitude if crit is not None else math.nan
            frequency = math.nan
        self._verdict_pub.publish(encode_verdict(Verdict(
            self._hit_id, self._t_hit, t_verdict, outcome, amplitude, frequency,
            self._speed, self._lost)))

    def _on_verdict(self, verdict) -> None:
        self._verdict = verdict
        self._verdicts += 1
        self._publish_verdict(OUTCOME_SHIMMY if verdict.shimmy else OUTCOME_DECAYED, verdict)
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
        elif self._dt is None:
            text = f'idle: no {IMU_TOPIC} samples yet'
        else:
            text = 'idle: waiting for a hit the simulator applies on ' + HIT_ACK_TOPIC
        if self._lost:
            text += f'; {self._lost} Imu samples lost so far'
        return text

    def _publish_status(self) -> None:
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
            'simulator_alive': 'true' if self._watch.alive else 'false',
        }
        lost_now = self._lost > self._lost_reported
        self._lost_reported = self._lost
        message = self._status_text()
        if not self._watch.alive:
            level, message = DiagnosticStatus.ERROR, f'{self._watch.describe()}; {message}'
        elif self._unfit is not None:
            level, message = DiagnosticStatus.ERROR, self._unfit
        elif state == SHIMMY or lost_now or self._dt is None:
            level = DiagnosticStatus.WARN
        else:
            level = DiagnosticStatus.OK
        status = DiagnosticStatus(
            level=level, name=STATUS_NAME, message=message, hardware_id=HARDWARE_ID,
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
