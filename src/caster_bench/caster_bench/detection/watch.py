"""The shimmy detector's engine: applied hits watched on the Imu stream, a verdict for each.

A plain class (:class:`ShimmyWatch`, no rclpy) that the node /shimmy_detector
(:mod:`caster_bench.nodes.detector_node`) feeds with the drained Imu samples, the applied
hits and the simulator's clock, and whose verdicts, log lines and status it publishes. It
owns the rules between the stream and the paper's criterion
(:class:`caster_sim.physics.shimmy.ShimmyCriterion`, which stays the one judge):

- the sample interval, measured from the stamps (median of N_DT_ESTIMATE spacings, again
  over the last N_DT_RECENT stamps: a changed interval rebuilds the criterion);
- the watch: an applied hit starts one (:func:`ack_kind` says which acks are history or a
  restarted simulator; one that arrives after samples that follow its hit is judged from
  the kept samples), a hit before the verdict supersedes it, a clock that goes back
  abandons it;
- the coverage (caster_bench.coverage): a watch the samples do not cover (a late start, a
  gap, a stream that stops while ``/clock`` runs, a detector stopped) ends ``unjudged``;
- the losses, counted from the publication sequence numbers (caster_bench.sample_loss);
- the state record: the text, the level and the values of the ``/diagnostics`` status.
"""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from caster_bench.coverage import MAX_SPACING_SAMPLES, first_uncovered
from caster_bench.detection.history import SampleHistory
from caster_bench.sample_loss import SequenceCounter
from caster_sim.physics.params import ParameterError
from caster_sim.physics.shimmy import DECAYED, IDLE, SHIMMY, WATCHING, ShimmyCriterion
from caster_sim.ros.contract import (
    CLOCK_TOPIC, HIT_ACK_TOPIC, IMU_TOPIC, OUTCOME_ABANDONED, OUTCOME_DECAYED,
    OUTCOME_SHIMMY, OUTCOME_SUPERSEDED, OUTCOME_UNJUDGED_GAP, OUTCOME_UNJUDGED_SILENT,
    OUTCOME_UNJUDGED_START, OUTCOME_UNJUDGED_STOPPED, SIM_NODE, UNJUDGED_OUTCOMES, Verdict)

MIN_WINDOW_SAMPLES = 2   # a peak-to-peak needs two samples in the window
HISTORY_S = 1.0          # simulated s fed to a new criterion (the frequency estimate)
N_DT_ESTIMATE = 20       # samples used to measure the Imu interval
N_DT_RECENT = 51         # stamps whose spacings tell a changed interval
STALE_ACK_S = 5.0        # an ack sent this many wall seconds before it arrives is history
# Samples are kept for this many seconds of publication time: any ack that is not stale
# finds the samples from its hit on (at any real-time factor).
KEEP_PUBLISHED_S = STALE_ACK_S + 1.0
# The simulator acknowledges a hit when it takes it, before it publishes the sample at
# the hit: an ack sent later than that sample (plus this, for a loaded machine) comes from
# another simulator (a new one started in less time than that is not possible: a process
# start alone takes longer).
SAME_STREAM_S = 0.5
# No Imu sample for this many wall seconds while /clock runs past the last one: the stream
# stopped for this detector (a loaded machine delivers within a fraction of it).
IMU_SILENT_S = 2.0
UNJUDGED = 'unjudged'    # the state after a watch the samples did not cover
OK, WARN, ERROR = 'ok', 'warn', 'error'   # levels of the status

ACK_WATCH, ACK_RESTART, ACK_OLD = 'watch', 'restart', 'old'


def ack_kind(t_applied: float, sent_s: float, history: SampleHistory,
             t_watched: float | None) -> str:
    """Say what an applied hit's acknowledgement means to the detector.

    ``sent_s``: when the ack was published, ``history``: the kept samples (publication
    times on the same simulator's clock), ``t_watched``: the last hit it watched on this
    stream, answered or not (None: none).
    A hit at or ahead of the last sample starts a watch (ACK_WATCH). A hit behind it: a
    simulator acknowledges a hit when it takes it, before it publishes the sample at the
    hit, so an ack sent more than SAME_STREAM_S after the kept sample at the hit comes
    from a restarted simulator whose samples have not arrived yet (ACK_RESTART). Else it
    belongs to the kept stream (it was delivered late): a hit not after the last watched
    one is history (ACK_OLD); any other starts a watch that is judged from the kept samples
    (ACK_WATCH), and one before the oldest kept sample (a detector started after the hit:
    samples are kept for longer than an ack stays fresh) ends not judged at once.
    """
    if not len(history) or t_applied >= history.t[-1]:
        return ACK_WATCH
    if sent_s > history.published_at(t_applied) + SAME_STREAM_S:
        return ACK_RESTART
    if t_watched is not None and t_applied <= t_watched:
        return ACK_OLD
    return ACK_WATCH


def _fmt(x: float) -> str:
    return repr(float(x))


def _nan(x: float | None) -> float:
    return x if x is not None else math.nan


class ShimmyWatch:
    """The detector's state and rules; what it decides goes out through the callbacks.

    Args:
        param: ``param(name)`` the current value of 'threshold' [m/s^2], 'duration' [s]
            or 'window' [s] (the node's validated parameters).
        log: a logger (``info``, ``warning``, ``error``, with ``throttle_duration_sec``).
        on_verdict: ``on_verdict(Verdict)`` for /shimmy/verdict.
        on_detected: ``on_detected(shimmy)`` for /shimmy/detected, after a verdict.
        on_status: ``on_status()`` when the status changed and must be published.
        clock: the steady (wall) clock [s] of the silences.
    """

    def __init__(self, param: Callable[[str], float], log, on_verdict: Callable,
                 on_detected: Callable[[bool], None], on_status: Callable[[], None],
                 clock: Callable[[], float] = time.monotonic):
        self._p, self._log = param, log
        self._emit_verdict, self._emit_detected, self._emit_status = (
            on_verdict, on_detected, on_status)
        self._clock = clock
        self.crit: ShimmyCriterion | None = None
        self.dt: float | None = None
        self.unfit: str | None = None      # why the window cannot judge this stream
        # drained, not yet fed: stamps [s], accelerations [m/s^2], publication times [s]
        # (DDS source_timestamp), publication sequence numbers and stamps [ns] (the node
        # appends to these lists in place)
        self.t_buf: list[float] = []
        self.a_buf: list[float] = []
        self.sent_buf: list[float] = []
        self.seq_buf: list[int] = []
        self.ns_buf: list[int] = []
        self._loss = SequenceCounter()
        self._hist = SampleHistory(KEEP_PUBLISHED_S, HISTORY_S)   # fed samples
        self._recent_t = np.empty(0)        # last N_DT_RECENT stamps (the interval)
        self._batch_lost = 0                # lost by sequence numbers in the last batch
        self.t_last: float | None = None
        self.t_first: float | None = None
        self.received = 0
        self.lost = 0
        self._lost_reported = 0
        self.t_hit: float | None = None
        self._hit_id = math.nan
        self._verdict = None
        self._unjudged: tuple[int, float, str] | None = None   # outcome, stamp, reason
        self.imu_wall = clock()             # steady time of the last Imu (or of the start)
        self._watch_wall = -math.inf        # steady time the watch began
        self.hits = 0
        self.verdicts = 0
        self.speed = math.nan
        self.ignoring: str | None = None    # why samples are not fed (two simulators)

    # ---- parameters -----------------------------------------------------------------------
    def validate(self, candidate) -> None:
        """Raise ParameterError for a window not shorter than duration or below two samples."""
        window, duration = candidate['window'], candidate['duration']
        if window >= duration:
            raise ParameterError(f'window={window:g} s must be shorter than '
                                 f'duration={duration:g} s')
        if self.dt is not None and window < MIN_WINDOW_SAMPLES * self.dt:
            raise ParameterError(
                f'window={window:g} s holds fewer than {MIN_WINDOW_SAMPLES} samples of the '
                f'Imu stream (interval {self.dt:g} s)')

    def applied(self, changed) -> None:
        """Take new parameter values: a new criterion (once the interval is known)."""
        self._log.info('parameters changed: ' + ', '.join(
            f'{k}={v:g}' for k, v in changed.items()))
        if self.dt is not None:
            self._rebuild(self.dt)

    def _rebuild(self, dt: float, before: int | None = None) -> None:
        """Make a new criterion (new parameters or Imu interval), keeping history and watch.

        It is fed the last HISTORY_S of the kept samples (``before``: of those before this
        index), then told of the watched hit. A window that cannot hold two samples at this
        interval leaves no criterion: the status says why (ERROR) and there is no verdict
        until it fits.
        """
        self.dt = dt
        window = self._p('window')
        if window < MIN_WINDOW_SAMPLES * dt:
            self.crit = None
            self.unfit = (f'window={window:g} s holds fewer than {MIN_WINDOW_SAMPLES} '
                          f'samples of the Imu stream (interval {dt:g} s): raise window or '
                          'imu_rate_hz; no verdicts until then')
            self._log.error(self.unfit)
            self._emit_status()
            return
        self.unfit = None
        self.crit = ShimmyCriterion(self._p('threshold'), self._p('duration'), window, dt,
                                    HISTORY_S)
        t, a = self._hist.t[:before], self._hist.a[:before]
        if t.size:
            i = int(np.searchsorted(t, t[-1] - HISTORY_S))
            self.crit.update(t[i:].copy(), a[i:].copy())
        if self.watching():
            self.crit.hit(self.t_hit)

    # ---- inputs ---------------------------------------------------------------------------
    def on_ack(self, t_applied: float, hit_id: float, sent_s: float, age_s: float) -> None:
        """Watch a hit the simulator applied, unless its acknowledgement is history.

        ``t_applied`` [s]: when it was applied; ``hit_id``: its id; ``sent_s``: when the
        ack was published [s] (its source_timestamp, the simulator's clock); ``age_s``: how
        many wall seconds ago that was.
        """
        if age_s > STALE_ACK_S:
            self._log.info(
                f'not watched: hit {hit_id:.0f} at t={t_applied:.6f} s was '
                f'acknowledged {age_s:.1f} s ago, before this detector ran')
            return
        if self.ignoring is not None:
            self._log.warning(f'not watched: hit {hit_id:.0f} at t={t_applied:.6f} s: '
                              f'{self.ignoring}')
            return
        self.flush()
        # t_hit: the last hit watched on this stream, answered or not (a restart forgets it)
        kind = ack_kind(t_applied, sent_s, self._hist, self.t_hit)
        if kind == ACK_OLD:
            self._log.info(
                f'not watched: hit {hit_id:.0f} at t={t_applied:.6f} s, acknowledged '
                f'{age_s:.1f} s ago, is not after the hit it watches (the history of the '
                'acknowledgements)')
            return
        if kind == ACK_RESTART:
            self._restart(t_applied)
        elif self.t_last is not None and t_applied < self.t_last:
            self._log.info(
                f'hit {hit_id:.0f} at t={t_applied:.6f} s acknowledged {age_s:.3f} s ago, '
                f'after samples up to t={self.t_last:.6f} s: judged from the kept samples')
        superseded = self.watching()
        if superseded:
            self._log.warning(
                f'hit at t={t_applied:.6f} s came before the verdict of the hit at '
                f't={self.t_hit:.6f} s: watching the new hit (the old one gets no verdict)')
            self._publish_verdict(OUTCOME_SUPERSEDED)
        self.t_hit, self._hit_id = t_applied, hit_id
        self._verdict = None
        self._unjudged = None
        self._watch_wall = self._clock()
        self.hits += 1
        if not superseded:
            self._log.info(f'hit at t={self.t_hit:.6f} s: watching')
        self._judge_kept()
        self._emit_status()

    def watching(self) -> bool:
        """Say whether a hit is watched: no verdict yet, not ended unjudged or abandoned."""
        return self.t_hit is not None and self._verdict is None and self._unjudged is None

    def _judge_kept(self) -> None:
        """Judge a new watch on the kept samples after its hit (an ack that came late).

        A new criterion gets the samples before the hit, the hit, then the samples after
        it, as far as they cover the watch: a verdict, an unjudged end, or a watch that
        goes on with the next samples.
        """
        if self.dt is None:
            return
        t, a = self._hist.t, self._hist.a
        i = int(np.searchsorted(t, self.t_hit, side='right'))    # the first after the hit
        self._rebuild(self.dt, before=i)
        if self.crit is not None:
            self._judge(t[i:].copy(), a[i:].copy(), float(t[i - 1]) if i else None)

    def heard(self) -> None:
        """Imu samples were just taken (the steady time of the last one)."""
        self.imu_wall = self._clock()

    def flush(self) -> None:
        """Feed the drained samples to the criterion; publish any verdict."""
        if self.seq_buf:
            first = self._loss.received == 0
            self._loss.feed(self.seq_buf, self.ns_buf)
            self.seq_buf.clear()
            self.ns_buf.clear()
            if first and self._loss.before_first:
                self._log.info(
                    f'{self._loss.before_first} Imu samples were published before the first '
                    'one this detector received (it started late; not counted as lost)')
            # lost while watching: gaps, and the start of a restarted simulator
            lost = self._loss.lost_since_first - self.lost
            self.lost = self._loss.lost_since_first
            self._batch_lost = lost
            if lost:
                self._log.warning(
                    f'{lost} Imu samples lost ({self.lost} in all, by sequence numbers: '
                    f'{self._loss.in_gaps} in gaps, the rest at the start of a restarted '
                    'simulator): the detector fell behind or the stream was cut',
                    throttle_duration_sec=1.0)
        if self.ignoring is not None:
            for b in (self.t_buf, self.a_buf, self.sent_buf):
                b.clear()
        if not self.t_buf:
            return
        bufs = (self.t_buf, self.a_buf, self.sent_buf)
        t, a, sent = (np.asarray(b, dtype=float) for b in bufs)
        for b in bufs:
            b.clear()
        if self.t_last is not None and t[0] < self.t_last - 1.0:
            self._restart(float(t[0]))
        # Only strictly increasing stamps count (repeats and stragglers are dropped).
        ref = -math.inf if self.t_last is None else self.t_last
        keep = t > np.maximum.accumulate(np.concatenate([[ref], t[:-1]]))
        bad = ~np.isfinite(a)
        if (keep & bad).any():   # never from the simulator; a NaN never falls below threshold
            self._log.warning(
                f'{int((keep & bad).sum())} {IMU_TOPIC} samples with a non-finite '
                'linear_acceleration.y dropped (they count as missing in a window)',
                throttle_duration_sec=1.0)
        keep &= ~bad
        t, a, sent = t[keep], a[keep], sent[keep]
        if not t.size:
            return
        if self.dt is None:
            if t.size < N_DT_ESTIMATE:        # too few to measure the interval: wait
                self.t_buf.extend(t.tolist())
                self.a_buf.extend(a.tolist())
                self.sent_buf.extend(sent.tolist())
                return
            self._rebuild(float(np.median(np.diff(t))))
        self._feed(t, a, sent)

    def _feed(self, t: np.ndarray, a: np.ndarray, sent: np.ndarray) -> None:
        # The interval from the last N_DT_RECENT stamps, whatever the chunks: at a low rate
        # every chunk holds one sample.
        self._recent_t = np.concatenate([self._recent_t, t])[-N_DT_RECENT:]
        if self._recent_t.size == N_DT_RECENT:
            dt = float(np.median(np.diff(self._recent_t)))
            if abs(dt - self.dt) > 0.05 * self.dt:
                self._log.info(f'Imu interval changed: {self.dt:g} s -> {dt:g} s')
                self._rebuild(dt)
        prev_t = self.t_last
        self.received += t.size
        if self.t_first is None:
            self.t_first = float(t[0])
        self.t_last = float(t[-1])
        self._hist.append(t, a, sent)
        self._judge(t, a, prev_t)

    def _judge(self, t: np.ndarray, a: np.ndarray, prev_t: float | None) -> None:
        """Feed the criterion samples that follow ``prev_t`` (None: none before them).

        The samples must cover the watch: it is judged only up to where they stop covering
        it, and ends unjudged there.
        """
        fail = first_uncovered(t, self.t_hit, self.dt, prev_t) if self.watching() else None
        n = t.size if fail is None else fail
        if self.crit is not None:
            for verdict in self.crit.update(t[:n], a[:n]):
                self._on_verdict(verdict)
        if fail is None:
            return
        if self.watching():       # its new criterion is fed the kept samples
            self._end_unjudged(float(t[fail]), prev_t is None and fail == 0,
                               float(t[fail - 1]) if fail else prev_t)
        elif self.crit is not None:          # the verdict came before the gap
            self.crit.update(t[n:], a[n:])

    def _end_unjudged(self, t_at: float, at_start: bool, t_before: float | None) -> None:
        """End the watch without a verdict: the samples do not cover it at ``t_at``."""
        if at_start:
            outcome = OUTCOME_UNJUDGED_START
            reason = (f'the first {IMU_TOPIC} sample after the hit at t={self.t_hit:.6f} s '
                      f'is at t={t_at:.6f} s: the detector was not fed at the hit (it '
                      'started late, or its reader was not matched yet)')
        else:
            outcome = OUTCOME_UNJUDGED_GAP
            reason = (f'no {IMU_TOPIC} sample between t={t_before:.6f} s and '
                      f't={t_at:.6f} s ({(t_at - max(t_before, self.t_hit)) / self.dt:.0f} '
                      f'intervals of {self.dt:g} s, more than {MAX_SPACING_SAMPLES:g}) in '
                      f'the window of the hit at t={self.t_hit:.6f} s')
            if not self._batch_lost and not self._loss.unavailable:
                reason += (' (none lost by sequence numbers: the stream came sparser, '
                           'e.g. imu_rate_hz lowered)')
        self._unjudge(outcome, t_at, reason)

    def _unjudge(self, outcome: int, t_at: float, reason: str) -> None:
        self._unjudged = (outcome, t_at, reason)
        self._log.warning(f'hit at t={self.t_hit:.6f} s not judged: {reason}')
        self._publish_verdict(outcome, t_at=t_at)
        if self.dt is not None:       # a criterion without the watch, with the history
            self._rebuild(self.dt)
        self._emit_status()

    def silence(self, sim, since_wall: float = -math.inf,
                since_t: float = -math.inf) -> str | None:
        """Say why the Imu stream is silent while the simulator's clock runs on (None: not).

        Silent: no sample for IMU_SILENT_S wall seconds (and since ``since_wall``, steady
        time) while ``sim.sim_time`` [s] (``sim``: the SimulatorWatch) is past the last
        one (and past ``since_t``, simulated).
        """
        silent_s = self._clock() - max(self.imu_wall, since_wall)
        if not sim.alive or sim.sim_time is None or silent_s <= IMU_SILENT_S:
            return None
        last = max(self.t_last if self.t_last is not None else -math.inf, since_t)
        slack = MAX_SPACING_SAMPLES * (self.dt if self.dt is not None else 0.0)
        if sim.sim_time <= last + slack:
            return None                # the simulator holds: nothing was published
        since = ('none received yet' if self.t_last is None
                 else f'the last at t={self.t_last:.6f} s')
        return (f'no {IMU_TOPIC} sample for {silent_s:.1f} s while {CLOCK_TOPIC} of '
                f'/{SIM_NODE} runs (t={sim.sim_time:.3f} s; {since})')

    def check_silence(self, sim) -> None:
        """End the watch unjudged if the stream stopped since it began (periodic)."""
        silence = (self.silence(sim, self._watch_wall, self.t_hit) if self.watching()
                   else None)
        if silence is not None:
            self._unjudge(OUTCOME_UNJUDGED_SILENT, _nan(self.t_last), silence)

    def on_sim_restart(self, t_old: float, t_new: float) -> None:
        """Start a new history: /clock went back, a new simulator.

        A clock that only comes again after silence is judged by the stamps, in flush.
        """
        self.flush()
        # back behind the samples (those of a new simulator may have come first)
        if t_new < t_old and self.t_last is not None and t_new < self.t_last - 1.0:
            self._restart(t_new)

    def ignore(self, reason: str | None) -> None:
        """Stop feeding samples while ``reason`` holds (None: feed again, a new stream).

        Two simulators publish into one domain: their samples are no stream to judge. The
        watch is abandoned and the history forgotten; the sequence numbers are still
        counted (every sample received).
        """
        if (reason is None) == (self.ignoring is None):
            return
        self.ignoring = reason
        if reason is None:
            self._log.info(f'one simulator again: {IMU_TOPIC} samples are judged again')
            return
        self.flush()
        self._log.error(f'{reason}: {IMU_TOPIC} samples ignored until one stops' + (
            f', the watch of the hit at t={self.t_hit:.6f} s abandoned'
            if self.watching() else ''))
        self._forget()
        self._emit_status()

    def _restart(self, t0: float) -> None:
        """Start a new stream: the simulator restarted (its time went back to ``t0`` [s])."""
        watching = self.watching()
        self._log.warning(
            f'simulated time went back from t={self.t_last:.6f} s to t={t0:.6f} s (the '
            'simulator restarted): Imu history cleared' + (
                f', the watch of the hit at t={self.t_hit:.6f} s abandoned'
                if watching else ''))
        self._forget()

    def _forget(self) -> None:
        """Abandon the watch and forget the stream (a new one begins)."""
        if self.watching():
            self._publish_verdict(OUTCOME_ABANDONED)
        self.t_hit = None            # also after a verdict or an unjudged end
        self._unjudged = None
        self.imu_wall = self._clock()   # the new stream's silence counts from now
        self.t_last = None
        self.t_first = None
        self._hist.clear()
        self._recent_t = np.empty(0)
        if self.dt is not None:
            self._rebuild(self.dt)

    def stop(self) -> None:
        """End the watch in progress not judged: the detector stops."""
        if self.watching():
            self._unjudge(OUTCOME_UNJUDGED_STOPPED, _nan(self.t_last),
                          'the detector was stopped before the verdict')

    # ---- outputs --------------------------------------------------------------------------
    def _publish_verdict(self, outcome: int, verdict=None, t_at: float = math.nan) -> None:
        """Send /shimmy/verdict for the watched hit: a verdict, or why it gets none.

        ``t_at``: where an unjudged watch ended, with no amplitude.
        """
        crit = self.crit
        if verdict is not None:
            t_verdict, amplitude, frequency = (verdict.t_verdict, verdict.amplitude,
                                               verdict.frequency)
        elif outcome in UNJUDGED_OUTCOMES:
            t_verdict, amplitude, frequency = t_at, math.nan, math.nan
        else:
            t_verdict = math.nan
            amplitude = crit.amplitude if crit is not None else math.nan
            frequency = math.nan
        self._emit_verdict(Verdict(self._hit_id, self.t_hit, t_verdict, outcome, amplitude,
                                   frequency, self.speed, self.lost))

    def _on_verdict(self, verdict) -> None:
        self._verdict = verdict
        self.verdicts += 1
        self._publish_verdict(OUTCOME_SHIMMY if verdict.shimmy else OUTCOME_DECAYED, verdict)
        self._emit_detected(bool(verdict.shimmy))
        self._log.info(self.status_text())
        self._emit_status()

    def state(self) -> str:
        """Return idle (no hit yet), watching (a hit without verdict), or the last verdict."""
        if self._verdict is not None:
            return SHIMMY if self._verdict.shimmy else DECAYED
        if self._unjudged is not None:
            return UNJUDGED
        return WATCHING if self.t_hit is not None else IDLE

    def status_text(self) -> str:
        """Say in one line what the detector does or found."""
        state = self.state()
        v = self._verdict
        if state == SHIMMY and v is not None:
            text = (f'shimmy: the vibration continued {v.t_verdict - v.t_hit:.3f} s after the '
                    f'hit at t={v.t_hit:.6f} s (amplitude {v.amplitude:.3g} m/s^2, '
                    f'{v.frequency:.3g} Hz, roller {self.speed:.3g} m/s)')
        elif state == DECAYED and v is not None:
            text = (f'decayed: the vibration fell below {self._p("threshold"):g} m/s^2 '
                    f'{v.t_verdict - v.t_hit:.3f} s after the hit at t={v.t_hit:.6f} s')
        elif state == UNJUDGED:
            text = f'the hit at t={self.t_hit:.6f} s was not judged: {self._unjudged[2]}'
        elif state == WATCHING:
            text = f'watching the hit at t={self.t_hit:.6f} s'
        elif self.dt is None:
            text = f'idle: no {IMU_TOPIC} samples yet'
        else:
            text = 'idle: waiting for a hit the simulator applies on ' + HIT_ACK_TOPIC
        if self.lost:
            text += f'; {self.lost} Imu samples lost so far'
        return text

    def status(self, sim) -> tuple[str, str, dict[str, str]]:
        """Return the level (OK, WARN, ERROR), message and values of the status.

        ``sim``: the SimulatorWatch (``alive``, ``describe()``, ``sim_time``). A loss since
        the last status is a WARN once.
        """
        crit = self.crit
        state = self.state()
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
            'roller_speed_mps': _fmt(self.speed),
            't_hit_s': _fmt(_nan(self.t_hit)),
            'verdict_time_s': _fmt(t_verdict),
            'imu_lost': str(self.lost),
            'imu_received': str(self.received),
            'imu_interval_s': _fmt(_nan(self.dt)),
            'first_imu_stamp_s': _fmt(_nan(self.t_first)),
            'last_imu_stamp_s': _fmt(_nan(self.t_last)),
            'hits': str(self.hits),
            'verdicts': str(self.verdicts),
            'threshold_mps2': _fmt(self._p('threshold')),
            'duration_s': _fmt(self._p('duration')),
            'simulator_alive': 'true' if sim.alive else 'false',
        }
        lost_now = self.lost > self._lost_reported
        self._lost_reported = self.lost
        message = self.status_text()
        silence = self.silence(sim)
        if not sim.alive:
            level, message = ERROR, f'{sim.describe()}; {message}'
        elif self.unfit is not None:
            level, message = ERROR, self.unfit
        elif silence is not None:
            level, message = ERROR, f'{silence}; {message}'
        elif state in (SHIMMY, UNJUDGED) or lost_now or self.dt is None:
            level = WARN
        else:
            level = OK
        return level, message, values

    def ready(self, alive: bool, within_s: float) -> bool:
        """Say whether a hit applied now would be judged.

        It would with the simulator ``alive``, samples within the last ``within_s`` wall
        seconds, the interval known and a window that fits.
        """
        return (self.crit is not None and alive
                and self._clock() - self.imu_wall <= within_s)
