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
"""

from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool, Float64, Float64MultiArray

from caster_sim.physics.params import ParameterError, ParamSpec
from caster_sim.ros.contract import (
    CLOCK_TOPIC, DETECTED_QOS, DETECTED_TOPIC, DETECTOR_NODE, DETECTOR_STATE_QOS,
    DETECTOR_STATE_TOPIC, DIAGNOSTICS_QOS, DIAGNOSTICS_TOPIC, HIT_ACK_QOS, HIT_ACK_TOPIC,
    IMU_LIVE_QOS, IMU_TOPIC, OUTCOME_ABANDONED, OUTCOME_DECAYED, OUTCOME_SHIMMY,
    OUTCOME_SUPERSEDED, OUTCOME_UNJUDGED_GAP, OUTCOME_UNJUDGED_SILENT, OUTCOME_UNJUDGED_START,
    OUTCOME_UNJUDGED_STOPPED,
    SIM_NODE, SPEED_READER_QOS, SPEED_TOPIC, UNJUDGED_OUTCOMES, VERDICT_QOS, VERDICT_TOPIC,
    DetectorState,
    Verdict, decode_ack, encode_detector_state, encode_verdict)
from caster_sim.ros.ros_params import Decl, spec_descriptor, ValidatedParameters
from caster_sim.ros.sim_watch import SimulatorWatch, default_to_sim_time, steady_clock
from caster_sim.ros.spin import run_node
from caster_sim.physics.shimmy import (DECAYED, DURATION_S, IDLE, SHIMMY, THRESHOLD_MPS2, WATCHING,
                                       WINDOW_S, ShimmyCriterion)

from caster_sim.ros.cdr import imu_stamp_accel
from caster_bench.coverage import MAX_SPACING_SAMPLES, first_uncovered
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
N_DT_RECENT = 51         # stamps whose spacings tell a changed interval
PERIODIC_S = 1.0         # periodic diagnostics, steady (wall) clock
STALE_ACK_S = 5.0        # an ack sent this many wall seconds before it arrives is history
# No Imu sample for this many wall seconds while /clock runs past the last one: the stream
# stopped for this detector (a loaded machine delivers within a fraction of it).
IMU_SILENT_S = 2.0
UNJUDGED = 'unjudged'    # the state after a watch the samples did not cover
FINISH_ACK_TIMEOUT_S = 1.0


ACK_WATCH, ACK_RESTART, ACK_OLD = 'watch', 'restart', 'old'
FRESH_ACK_S = 1.0        # an ack older than this (wall s) is history, not a new simulator


def ack_kind(t_applied: float, age_s: float, t_kept: float | None, t_last: float | None,
             t_watched: float | None) -> str:
    """Classify an applied hit's acknowledgement for the detector (an ACK_* kind).

    ``t_kept``: the oldest sample it keeps, ``t_last`` its last, ``t_watched`` the hit it
    watches (None: none). A hit ahead of the stream starts a watch (ACK_WATCH). Before
    the kept samples: a simulator applies a hit at or after its own time, which is at or
    after every stamp it published, so a fresh ack (``age_s`` <= FRESH_ACK_S wall
    seconds) comes from a restarted simulator whose samples have not arrived yet
    (ACK_RESTART); a late one is history (ACK_OLD). Inside the kept samples (an ack
    delivered after samples that follow it: a detector that just started gets the acks
    as history after its first samples) it starts a watch, which the coverage of the
    window then decides, unless it is older than the watched hit (ACK_OLD).
    """
    if t_last is None or t_applied >= t_last:
        return ACK_WATCH
    if t_kept is None or t_applied < t_kept:
        return ACK_RESTART if age_s <= FRESH_ACK_S else ACK_OLD
    if t_watched is not None and t_applied <= t_watched:
        return ACK_OLD
    return ACK_WATCH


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
        self._recent_t = np.empty(0)        # last N_DT_RECENT stamps (the interval)
        self._batch_lost = 0                # lost by sequence numbers in the last batch
        self._hist_a = np.empty(0)
        self._t_last: float | None = None
        self._t_first: float | None = None
        self._received = 0
        self._lost = 0
        self._lost_reported = 0
        self._t_hit: float | None = None
        self._hit_id = math.nan
        self._verdict = None
        self._unjudged: tuple[int, float, str] | None = None   # outcome, stamp, reason
        self._imu_wall = time.monotonic()   # steady time of the last Imu (or of the start)
        self._watch_wall = -math.inf        # steady time the watch began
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
        self._state_pub = self.create_publisher(Float64MultiArray, DETECTOR_STATE_TOPIC,
                                                DETECTOR_STATE_QOS)
        self._ready_sent: bool | None = None
        self._speed_sent = False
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
        """Build a new criterion (new parameters or Imu interval), keeping history and watch.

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
        if self._watching():
            self._crit.hit(self._t_hit)

    # ---- inputs ---------------------------------------------------------------------------
    def _on_speed(self, msg: Float64) -> None:
        self._speed = msg.data
        if not self._speed_sent:         # a client waits for the first speed heard
            self._speed_sent = True
            self._publish_state()

    def _on_ack(self, msg: Float64MultiArray, info) -> None:
        """Start a watch on a hit the simulator applied; rejected hits are never watched."""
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
        age_s = (info['received_timestamp'] - info['source_timestamp']) * 1e-9
        if age_s > STALE_ACK_S:
            self.get_logger().info(
                f'not watched: hit {ack.hit_id:.0f} at t={ack.t_applied:.6f} s was '
                f'acknowledged {age_s:.1f} s ago, before this detector ran')
            return
        self._flush()
        kind = ack_kind(ack.t_applied, age_s,
                        float(self._hist_t[0]) if self._hist_t.size else None, self._t_last,
                        self._t_hit if self._watching() else None)
        if kind == ACK_OLD:
            self.get_logger().info(
                f'not watched: hit {ack.hit_id:.0f} at t={ack.t_applied:.6f} s, acknowledged '
                f'{age_s:.1f} s ago, lies before the Imu samples this detector keeps or the '
                'hit it watches (the history of the acknowledgements)')
            return
        if kind == ACK_RESTART:
            self._restart(ack.t_applied)
        superseded = self._watching()
        if superseded:
            self.get_logger().warning(
                f'hit at t={ack.t_applied:.6f} s came before the verdict of the hit at '
                f't={self._t_hit:.6f} s: watching the new hit (the old one gets no verdict)')
            self._publish_verdict(OUTCOME_SUPERSEDED)
        self._t_hit, self._hit_id = ack.t_applied, ack.hit_id
        self._verdict = None
        self._unjudged = None
        self._watch_wall = time.monotonic()
        self._hits += 1
        if self._crit is not None:
            self._crit.hit(self._t_hit)
        if not superseded:
            self.get_logger().info(f'hit at t={self._t_hit:.6f} s: watching')
        self._check_history()
        self._publish_status()

    def _watching(self) -> bool:
        """Return True while a hit is watched: no verdict yet, not ended unjudged or abandoned."""
        return self._t_hit is not None and self._verdict is None and self._unjudged is None

    def _check_history(self) -> None:
        """Check whether the samples already fed cover a new watch from the hit on.

        If they do not, the watch ends unjudged at the first uncovered sample.
        """
        if self._dt is None or not self._watching():
            return
        t = self._hist_t
        after = t > self._t_hit
        prev = t[~after][-1] if np.any(~after) else None
        i = first_uncovered(t[after], self._t_hit, self._dt, prev)
        if i is not None:
            self._end_unjudged(float(t[after][i]), prev is None and i == 0,
                               float(t[after][i - 1]) if i else prev)

    def _on_imu(self, raw: bytes, info) -> None:
        # One executor round trip per message cannot keep up with several thousand per
        # second in Python: take everything already queued right here.
        self._take(raw, info)
        self._drain()
        self._flush()
        if not self._ready_sent and self._ready():    # a client waits for this at once
            self._publish_state()

    def _take(self, raw: bytes, info) -> None:
        t, a = imu_stamp_accel(raw)
        self._t_buf.append(t)
        self._a_buf.append(a)
        self._seq_buf.append(info['publication_sequence_number'] or 0)
        self._ns_buf.append(stamp_ns(raw))
        self._imu_wall = time.monotonic()

    def _drain(self) -> None:
        """Take every Imu sample already queued (also before judging a silence)."""
        tb, ab, sb, nb = self._t_buf, self._a_buf, self._seq_buf, self._ns_buf
        n0 = len(tb)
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
        if len(tb) > n0:
            self._imu_wall = time.monotonic()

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
            self._batch_lost = lost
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
        bad = ~np.isfinite(a)
        if bad.any():     # never from the simulator; a NaN would never fall below threshold
            self.get_logger().warning(
                f'{int(bad.sum())} {IMU_TOPIC} samples with a non-finite '
                'linear_acceleration.y dropped (they count as missing in a window)',
                throttle_duration_sec=1.0)
            t, a = t[~bad], a[~bad]
        if not t.size:
            return
        if self._dt is None:
            if t.size < N_DT_ESTIMATE:        # too few to measure the interval: wait
                self._t_buf, self._a_buf = list(t), list(a)
                return
            self._rebuild(float(np.median(np.diff(t))))
        # The interval from the last N_DT_RECENT stamps, whatever the chunks: at a low rate
        # every chunk holds one sample.
        self._recent_t = np.concatenate([self._recent_t, t])[-N_DT_RECENT:]
        if self._recent_t.size == N_DT_RECENT:
            dt = float(np.median(np.diff(self._recent_t)))
            if abs(dt - self._dt) > 0.05 * self._dt:
                self.get_logger().info(f'Imu interval changed: {self._dt:g} s -> {dt:g} s')
                self._rebuild(dt)
        # The samples must cover the watch: judge only up to where they stop covering it.
        fail = (first_uncovered(t, self._t_hit, self._dt, self._t_last)
                if self._watching() else None)
        n = t.size if fail is None else fail
        prev_t = self._t_last
        self._received += t.size
        if self._t_first is None:
            self._t_first = float(t[0])
        self._t_last = float(t[-1])
        if self._crit is not None:
            for verdict in self._crit.update(t[:n], a[:n]):
                self._on_verdict(verdict)
        n_keep = int(round(HISTORY_S / self._dt)) + 1
        self._hist_t = np.concatenate([self._hist_t, t])[-n_keep:]
        self._hist_a = np.concatenate([self._hist_a, a])[-n_keep:]
        if fail is None:
            return
        if self._watching():
            self._end_unjudged(float(t[fail]), prev_t is None and fail == 0,
                               float(t[fail - 1]) if fail else prev_t)
        elif self._crit is not None:          # the verdict came before the gap
            self._crit.update(t[n:], a[n:])

    def _end_unjudged(self, t_at: float, at_start: bool, t_before: float | None) -> None:
        """End the watch without a verdict: the samples do not cover it at ``t_at``."""
        if at_start:
            outcome = OUTCOME_UNJUDGED_START
            reason = (f'the first {IMU_TOPIC} sample after the hit at t={self._t_hit:.6f} s '
                      f'is at t={t_at:.6f} s: the detector was not fed at the hit (it '
                      'started late, or its reader was not matched yet)')
        else:
            outcome = OUTCOME_UNJUDGED_GAP
            reason = (f'no {IMU_TOPIC} sample between t={t_before:.6f} s and '
                      f't={t_at:.6f} s ({(t_at - max(t_before, self._t_hit)) / self._dt:.0f} '
                      f'intervals of {self._dt:g} s, more than {MAX_SPACING_SAMPLES:g}) in '
                      f'the window of the hit at t={self._t_hit:.6f} s')
            if not self._batch_lost and not self._loss.unavailable:
                reason += (' (none lost by sequence numbers: the stream came sparser, '
                           'e.g. imu_rate_hz lowered)')
        self._unjudge(outcome, t_at, reason)

    def _unjudge(self, outcome: int, t_at: float, reason: str) -> None:
        self._unjudged = (outcome, t_at, reason)
        self.get_logger().warning(f'hit at t={self._t_hit:.6f} s not judged: {reason}')
        self._publish_verdict(outcome, t_at=t_at)
        if self._dt is not None:       # a criterion without the watch, with the history
            self._rebuild(self._dt)
        self._publish_status()

    def _imu_silence(self, since_wall: float = -math.inf,
                     since_t: float = -math.inf) -> str | None:
        """Return why the Imu stream is silent while the simulator's clock runs on (None: not).

        Silent: no sample for IMU_SILENT_S wall seconds (and since ``since_wall``, steady time)
        while /clock is past the last one (and past ``since_t``, simulated).
        """
        w = self._watch
        silent_s = time.monotonic() - max(self._imu_wall, since_wall)
        if not w.alive or w.sim_time is None or silent_s <= IMU_SILENT_S:
            return None
        last = max(self._t_last if self._t_last is not None else -math.inf, since_t)
        slack = MAX_SPACING_SAMPLES * (self._dt if self._dt is not None else 0.0)
        if w.sim_time <= last + slack:
            return None                # the simulator holds: nothing was published
        since = ('none received yet' if self._t_last is None
                 else f'the last at t={self._t_last:.6f} s')
        return (f'no {IMU_TOPIC} sample for {silent_s:.1f} s while {CLOCK_TOPIC} of '
                f'/{SIM_NODE} runs (t={w.sim_time:.3f} s; {since})')

    def _on_sim_restart(self, t_old: float, t_new: float) -> None:
        """Start a new history: /clock went back, so this is a new simulator.

        A clock that only comes again after silence is judged by the stamps, in _flush.
        """
        self._flush()
        if t_new < t_old and self._t_last is not None:
            self._restart(t_new)

    def _restart(self, t0: float) -> None:
        watching = self._watching()
        self.get_logger().warning(
            f'simulated time went back from t={self._t_last:.6f} s to t={t0:.6f} s (the '
            'simulator restarted): Imu history cleared' + (
                f', the watch of the hit at t={self._t_hit:.6f} s abandoned'
                if watching else ''))
        if watching:
            self._publish_verdict(OUTCOME_ABANDONED)
            self._t_hit = None
        self._unjudged = None
        self._t_last = None
        self._t_first = None
        self._hist_t = np.empty(0)
        self._hist_a = np.empty(0)
        self._recent_t = np.empty(0)
        if self._dt is not None:
            self._rebuild(self._dt)

    # ---- outputs --------------------------------------------------------------------------
    def _publish_verdict(self, outcome: int, verdict=None, t_at: float = math.nan) -> None:
        """Publish /shimmy/verdict for the watched hit: a verdict, or why it gets none.

        ``t_at``: where an unjudged watch ended, with no amplitude.
        """
        crit = self._crit
        if verdict is not None:
            t_verdict, amplitude, frequency = (verdict.t_verdict, verdict.amplitude,
                                               verdict.frequency)
        elif outcome in UNJUDGED_OUTCOMES:
            t_verdict, amplitude, frequency = t_at, math.nan, math.nan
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
        """Return the state's name: idle, watching, unjudged, or the last verdict.

        Idle before any hit, watching a hit without verdict.
        """
        if self._verdict is not None:
            return SHIMMY if self._verdict.shimmy else DECAYED
        if self._unjudged is not None:
            return UNJUDGED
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
        elif state == UNJUDGED:
            text = f'the hit at t={self._t_hit:.6f} s was not judged: {self._unjudged[2]}'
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
        silence = self._imu_silence()
        if not self._watch.alive:
            level, message = DiagnosticStatus.ERROR, f'{self._watch.describe()}; {message}'
        elif self._unfit is not None:
            level, message = DiagnosticStatus.ERROR, self._unfit
        elif silence is not None:
            level, message = DiagnosticStatus.ERROR, f'{silence}; {message}'
        elif state in (SHIMMY, UNJUDGED) or lost_now or self._dt is None:
            level = DiagnosticStatus.WARN
        else:
            level = DiagnosticStatus.OK
        status = DiagnosticStatus(
            level=level, name=STATUS_NAME, message=message, hardware_id=HARDWARE_ID,
            values=[KeyValue(key=k, value=str(x)) for k, x in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)
        self._publish_state()

    def _ready(self) -> bool:
        """Return True if a hit applied now would be judged.

        Samples are coming, their interval is known and the window fits.
        """
        return (self._crit is not None and self._watch.alive
                and time.monotonic() - self._imu_wall <= 2 * PERIODIC_S)

    def _publish_state(self, ready: bool | None = None) -> None:
        """/shimmy_detector/state, for programs (``ready`` False: as the node stops)."""
        ready = self._ready() if ready is None else ready
        self._ready_sent = ready
        self._state_pub.publish(encode_detector_state(DetectorState(
            ready, self._speed, self._dt if self._dt is not None else math.nan,
            self._t_last if self._t_last is not None else math.nan, self._received,
            self._lost, self._hits, self._verdicts, self._watch.alive)))

    def _periodic(self) -> None:
        self._drain()
        self._flush()
        silence = (self._imu_silence(self._watch_wall, self._t_hit) if self._watching()
                   else None)
        if silence is not None:
            self._unjudge(OUTCOME_UNJUDGED_SILENT, self._t_last if self._t_last is not None
                          else math.nan, silence)
        self._publish_status()

    def finish(self) -> None:
        """End the node on SIGINT/SIGTERM, both messages delivered before it goes.

        The watch in progress ends not judged (a restarted detector would not take it up), and
        a last state says not ready (a client must not take a stopped detector's last state for
        a live one).
        """
        if self._watching():
            self._unjudge(OUTCOME_UNJUDGED_STOPPED,
                          self._t_last if self._t_last is not None else math.nan,
                          'the detector was stopped before the verdict')
        self._publish_state(ready=False)
        for pub in (self._verdict_pub, self._state_pub):
            pub.wait_for_all_acked(Duration(seconds=FINISH_ACK_TIMEOUT_S))


def main(args=None) -> int:
    """Entry point (``ros2 run``): spin until Ctrl-C or shutdown; 2 on a bad parameter."""
    return run_node(DetectorNode, NODE_NAME, args, finish=True)


if __name__ == '__main__':
    raise SystemExit(main())
