"""The shimmy detector's engine: applied hits watched on their runs, exactly one verdict each.

A plain class (:class:`ShimmyWatch`, no rclpy) that the node /shimmy_detector
(:mod:`caster_bench.nodes.detector_node`) feeds with the drained Imu samples, the
simulator's acknowledgements, its ``/caster/state`` and ``/clock``, and whose verdicts,
log lines and status it publishes; ``caster-bench analyze`` replays it over a bag
(:mod:`caster_bench.detection.replay`). It owns the rules between the streams and the
paper's criterion (:class:`caster_sim.physics.shimmy.ShimmyCriterion`, the one judge):

- the runs: every sample belongs to one simulator run (caster_sim.ros.runs, the bench's
  one rule), each with its own kept samples, interval and roller speed
  (:class:`caster_bench.detection.views.RunView`);
- the acknowledgements: each applied hit is answered exactly once, on the run that
  applied it (:func:`caster_sim.ros.runs.ack_fit`), also one that comes late (judged from
  the kept samples, as if it had come first), one sent before this detector ran (its
  journal says whether a predecessor answered it, :mod:`.journal`) and one applied by two
  simulators at once (not judged);
- the watch: a hit on the same run before the verdict supersedes it, a run that ended
  abandons it;
- the coverage (caster_bench.coverage): a watch the samples do not cover ends not
  judged, with the reason;
- the losses (caster_bench.sample_loss): a verdict counts the samples missing in its
  hit's window, the status the run's total;
- the state record: the text, the level and the values of the ``/diagnostics`` status.

What a verdict depends on is a function of the run's samples in stamp order, the place
of its acknowledgement among them (``t_acked``) and where this detector's view of the run
begins (``t_fed``); both go out with the verdict, so the replay of a bag gives the same.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
import time
from typing import Callable

import numpy as np

from caster_bench.coverage import MAX_SPACING_SAMPLES, first_uncovered
from caster_bench.detection.journal import Journal, key as journal_key
from caster_bench.detection.history import SampleHistory
from caster_bench.detection.views import HISTORY_S, KEEP_PUBLISHED_S, RunView, speed_at
from caster_sim.ros.runs import (ACK_LATE_S, SAME_HIT_S, STALE_ACK_S, RunSplitter,
                                 ack_fit, ack_late_start, pair, publishing_at)
from caster_bench.sample_loss import tail, window_missing
from caster_sim.physics.params import ParameterError
from caster_sim.physics.shimmy import DECAYED, IDLE, SHIMMY, WATCHING, ShimmyCriterion
from caster_sim.ros.contract import (
    CLOCK_TOPIC, HIT_ACK_TOPIC, IMU_TOPIC, OUTCOME_ABANDONED, OUTCOME_DECAYED,
    OUTCOME_SHIMMY, OUTCOME_SUPERSEDED, OUTCOME_UNJUDGED_GAP, OUTCOME_UNJUDGED_KILLED,
    OUTCOME_UNJUDGED_SILENT, OUTCOME_UNJUDGED_START, OUTCOME_UNJUDGED_STOPPED,
    OUTCOME_UNJUDGED_TWO_SIMS, SIM_NODE, STATE_TOPIC, Verdict, speed_problem)

MIN_WINDOW_SAMPLES = 2   # a peak-to-peak needs two samples in the window
# No Imu sample of the watched run for this many seconds of publication time while its
# /clock runs past the last one: the stream stopped for this detector.
IMU_SILENT_S = 2.0
# A verdict waits this many seconds of publication time for the /caster/state after its
# hit (its roller speed); then it goes with what is known.
SPEED_WAIT_S = 2.0
# Nothing of the watched run (samples, /clock) for this many seconds: its simulator is
# gone (killed, or stopped for that long), the watch is abandoned.
SIM_GONE_S = 5.0
# A predecessor's watched hit (the journal) whose ack has not come this many seconds after
# the start: its simulator is gone with the ack (transient local dies with its writer).
ORPHAN_S = 10.0
UNJUDGED = 'unjudged'    # the state after a watch the samples did not cover
OK, WARN, ERROR = 'ok', 'warn', 'error'   # levels of the status
LOST_UNKNOWN = -1        # imu_lost of a verdict whose window this detector never had
_NS = 1e9


def _fmt(x: float) -> str:
    return repr(float(x))


def _nan(x: float | None) -> float:
    return x if x is not None else math.nan


@dataclass
class Watch:
    """The watched hit: its acknowledgement, its run and where it was taken."""

    key: str
    hit_id: float
    t_hit: float
    sent: float                  # when the ack was published [s]
    view: RunView
    t_acked: float               # the view's last sample when the ack was taken [s]
    prev: float | None = None    # the last sample fed to the criterion for it [s]
    fed: bool = False            # its criterion was made (the run's interval is known)
    speed: float = math.nan      # the roller speed at the hit [m/s] (views.speed_at)
    speed_known: bool = False    # decided: from the states around the hit, or nan for good


@dataclass
class Ack:
    """An acknowledgement not placed on a run yet."""

    key: str
    hit_id: float
    t_hit: float
    sent: float
    history: bool                # sent before this detector ran
    inherited: dict | None       # a predecessor watched it (its journal entry)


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
        now_pub: the system clock [s] that publication times are taken on.
        journal: which hits were answered (None: in memory, nothing inherited).
        started: when this detector began [s, system clock]: acks sent before are history.
    """

    def __init__(self, param: Callable[[str], float], log, on_verdict: Callable,
                 on_detected: Callable[[bool], None], on_status: Callable[[], None],
                 clock: Callable[[], float] = time.monotonic,
                 now_pub: Callable[[], float] = time.time, journal: Journal | None = None,
                 started: float | None = None):
        self._p, self._log = param, log
        self._emit_verdict, self._emit_detected, self._emit_status = (
            on_verdict, on_detected, on_status)
        self._clock, self._now_pub = clock, now_pub
        self.journal = journal if journal is not None else Journal(None)
        self.started = now_pub() if started is None else started
        self.crit: ShimmyCriterion | None = None
        self.unfit: str | None = None      # why the window cannot judge this stream
        # drained, not yet fed: stamps [s], accelerations [m/s^2], publication times [ns]
        # (DDS source_timestamp), publication sequence numbers and stamps [ns] (the node
        # appends to these lists in place)
        self.t_buf: list[float] = []
        self.a_buf: list[float] = []
        self.pub_buf: list[int] = []
        self.seq_buf: list[int] = []
        self.ns_buf: list[int] = []
        self.runs = RunSplitter()           # the Imu stream's runs
        self.clock_runs: RunSplitter | None = None   # /clock's (the node's SimulatorWatch)
        self.state_runs = RunSplitter()     # /caster/state's, and their roller speeds
        self._speeds: dict[int, SampleHistory] = {}
        self.views: dict[int, RunView] = {}
        self.watch: Watch | None = None
        self._queue: list[Watch] = []       # hits of the watched run after it, by time
        self._pending: list[Ack] = []
        self._held: list[tuple[Watch, Verdict, float]] = []   # waiting for their speed
        self._seen: set[str] = set()        # acks taken (each key once)
        # (hit id, t_hit) of the hits a second simulator's publishing made not judged, as
        # recorded: the replay's input (None: this detector's own evidence decides)
        self.known_two_sims: set[tuple[float, float]] | None = None
        self._answered_ids: dict[float, float] = {}   # hit id -> its answered ack's sending
        self._verdict = None
        self._unjudged: tuple[int, float, str] | None = None   # outcome, stamp, reason
        self._t_last_hit: float | None = None
        self._lost_reported = 0
        self.imu_wall = clock()             # steady time of the last Imu (or of the start)
        self.hits = 0
        self.verdicts = 0
        self.speed = math.nan               # the current run's last roller speed [m/s]
        if self.journal.error:
            self._log.warning(self.journal.error)

    def use_journal(self, journal: Journal) -> None:
        """Keep the answered hits in ``journal`` (and learn what a predecessor answered)."""
        self.journal = journal
        if journal.error:
            self._log.warning(journal.error)

    # ---- the current run ------------------------------------------------------------------
    @property
    def view(self) -> RunView | None:
        """Return the run the criterion follows: the watched one, else the newest."""
        if self.watch is not None and (self.watching() or self._queue):
            return self.watch.view
        newest = self.runs.newest
        return self.views.get(newest.index) if newest is not None else None

    @property
    def dt(self) -> float | None:
        """Return the current run's sample interval [s] (None: not known yet)."""
        v = self.view
        return v.dt if v is not None else None

    @property
    def t_last(self) -> float | None:
        """Return the current run's last sample [s]."""
        v = self.view
        return v.t_last if v is not None else None

    @property
    def t_first(self) -> float | None:
        """Return the first sample of the current run this detector had [s]."""
        v = self.view
        return v.t_fed if v is not None else None

    @property
    def received(self) -> int:
        """Count the samples of the current run this detector has."""
        v = self.view
        return v.run.received if v is not None else 0

    @property
    def lost(self) -> int:
        """Count the current run's samples missing so far (start, gaps; the end once it ended)."""
        v = self.view
        if v is None:
            return 0
        end = self._end_gap(v) if self.runs.ended(v.run) else 0
        return v.run.lost_so_far + (end or 0)

    @property
    def t_hit(self) -> float | None:
        """Return the last hit watched (None: none)."""
        return self._t_last_hit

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
        v = self.view
        if v is not None and v.dt is not None:
            self._rebuild(v, math.inf)

    def _rebuild(self, view: RunView, before_t: float, dt: float | None = None) -> None:
        """Make a new criterion for ``view`` (new parameters, interval or watch).

        It is fed the last HISTORY_S of the kept samples stamped before ``before_t``, then
        told of the watched hit. A window that cannot hold two samples at this interval
        leaves no criterion: the status says why (ERROR) and there is no verdict until it
        fits.
        """
        dt = view.dt if dt is None else dt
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
        h = view.hist
        n = int(np.searchsorted(h.t, before_t))
        if n:
            i = int(np.searchsorted(h.t[:n], h.t[n - 1] - HISTORY_S))
            self.crit.update(h.t[i:n].copy(), h.a[i:n].copy())
        if self.watching() and self.watch.view is view:
            self.crit.hit(self.watch.t_hit)

    # ---- inputs ---------------------------------------------------------------------------
    def heard(self) -> None:
        """Imu samples were just taken (the steady time of the last one)."""
        self.imu_wall = self._clock()

    def on_states(self, stamp_ns, speed, seq, pub_ns) -> None:
        """Take /caster/state samples: stamps, roller speeds [m/s], numbers, publications.

        A state whose roller speed is none (contract.speed_problem: NaN, missing, beyond
        the treadmill's range) is left out, as every reader of a speed does.
        """
        speed = np.asarray(speed, dtype=float)
        ok = np.array([speed_problem(v) is None for v in speed.tolist()], dtype=bool)
        if not ok.all():
            bad = float(speed[~ok][0])
            self._log.warning(f'ignored roller speed {bad!r} m/s on {STATE_TOPIC}: '
                              + speed_problem(bad).split(': ', 1)[1],
                              throttle_duration_sec=5.0)
            if not ok.any():
                return
        stamp_ns = np.asarray(stamp_ns, dtype=np.int64)[ok]
        seq = np.asarray(seq)[ok]
        speed = speed[ok]
        pub_ns = np.asarray(pub_ns, dtype=np.int64)[ok]
        runs = self.state_runs.feed(seq, stamp_ns, pub_ns)
        pub = pub_ns / _NS
        for r in np.unique(runs[runs > 0]).tolist():
            sel = runs == r
            h = self._speeds.setdefault(r, SampleHistory(KEEP_PUBLISHED_S, HISTORY_S))
            h.append(stamp_ns[sel] / _NS, speed[sel], pub[sel], seq[sel])
        self.speed = float(speed[-1])
        for w in ([self.watch] if self.watching() else []) + self._queue:
            self._note_speed(w)
        self._release()

    def _note_speed(self, w: Watch) -> float:
        """Decide hit ``w``'s roller speed once its run's states around the hit came.

        Decided as soon as it can be (the states kept are those of the last seconds): at
        the ack, at each /caster/state after it, last at the verdict; nan if it cannot.
        """
        if not w.speed_known:
            s = pair(self.runs, self.state_runs).get(w.view.index)
            w.speed_known, w.speed = speed_at(
                self._speeds.get(s.index) if s is not None else None, w.t_hit)
        return w.speed

    def _speed_due(self, w: Watch) -> bool:
        """Say whether hit ``w``'s roller speed is still to come (its run has states)."""
        return (not w.speed_known
                and pair(self.runs, self.state_runs).get(w.view.index) is not None)

    def on_ack(self, t_applied: float, hit_id: float, sent: float) -> None:
        """Take an applied hit's acknowledgement (``sent``: its publication time [s]).

        Every applied hit gets exactly one verdict: one a predecessor answered (the
        journal) or this detector took already is left alone; the others are placed on
        the run that applied them, now or once that run's samples are there.
        """
        k = journal_key(hit_id, round(sent * _NS))
        if k in self._seen:
            return
        self._seen.add(k)
        history = sent < self.started
        if history and self.journal.was_answered(k):
            self._log.info(f'hit {hit_id:.0f} at t={t_applied:.6f} s was answered by the '
                           'detector before this one')
            return
        self.flush()
        inherited = self.journal.inherited(k) if history else None
        # held from now on: a successor must know this detector had it, placed or not
        self.journal.watch(k, inherited or {'t_fed': math.nan, 't_acked': math.nan,
                                            't_hit': t_applied})
        self._pending.append(Ack(k, hit_id, t_applied, sent, history, inherited))
        self._place_pending()
        self._emit_status()

    def flush(self) -> None:
        """Feed the drained samples to their runs; publish what they decide."""
        if not self.t_buf:
            return
        bufs = (self.t_buf, self.a_buf, self.pub_buf, self.seq_buf, self.ns_buf)
        t, a = (np.asarray(b, dtype=float) for b in bufs[:2])
        pub_ns, seq, ns = (np.asarray(b, dtype=np.int64) for b in bufs[2:])
        for b in bufs:
            b.clear()
        runs = self.runs.feed(seq, ns, pub_ns)
        bad = ~np.isfinite(a)
        if bad.any():            # never from the simulator; a NaN never falls below threshold
            self._log.warning(
                f'{int(bad.sum())} {IMU_TOPIC} samples with a non-finite '
                'linear_acceleration.y dropped (they count as missing in a window)',
                throttle_duration_sec=1.0)
        for r in dict.fromkeys(runs[runs > 0].tolist()):
            sel = (runs == r) & ~bad
            if not sel.any():
                continue
            view = self.views.get(r)
            fresh = view is None
            if fresh:
                view = self.views[r] = RunView(self.runs.get(r))
            stretches = view.take(t[sel], a[sel], pub_ns[sel] / _NS, seq[sel])
            if fresh:
                self._new_run(view)
            for rows, dt, new in stretches:
                self._feed(view, rows, dt, new)
        self._place_pending()
        self._check_ended()

    def _new_run(self, view: RunView) -> None:
        if not (self.watching() or self._queue):
            self.crit = None             # the new run's criterion, once its interval is known
        if view.index > 1:
            self._log.warning(
                f'a new simulator run (run {view.index}): {IMU_TOPIC} samples that go on '
                'from no run seen so far (the simulator restarted, or a second one '
                f'publishes); its first sample here at t={view.t_fed:.6f} s')
        self.imu_wall = self._clock()    # the new stream's silence counts from now

    def _feed(self, view: RunView, rows: np.ndarray, dt: float, new: bool) -> None:
        """Feed one stretch of samples of ``view`` at interval ``dt`` (``new``: from here on).

        The samples are in the view's history already.
        """
        if view is not self.view:
            return
        w = self.watch
        watched = w is not None and w.view is view and self.watching()
        if new and view.received > rows.shape[1]:
            self._log.info(f'Imu interval of run {view.index} is now {dt:g} s')
        if watched and not w.fed:
            self._catch_up(view, float(rows[0, -1]), dt)
            return
        if new:
            self._rebuild(view, float(rows[0, 0]), dt)
        if watched:
            self._judge(rows[0], rows[1], dt)
        elif self.crit is not None:
            self.crit.update(rows[0].copy(), rows[1].copy())

    def _catch_up(self, view: RunView, upto: float, dt: float) -> None:
        """Make the watch's criterion: the samples before the hit, then those after it.

        The kept samples up to ``upto`` [s] (where the feeding is), at the interval ``dt``
        of the last of them, as far as they cover it: an ack that came late is judged from
        the kept samples as if it had come first, one ahead of the samples from them on.
        """
        w = self.watch
        h = view.hist
        lim = min(w.t_hit, upto)
        i = int(np.searchsorted(h.t, lim, side='right'))
        self._rebuild(view, float(h.t[i - 1]) + 0.5 * dt if i else -math.inf, dt)
        j = int(np.searchsorted(h.t, upto, side='right'))
        w.prev, w.fed = (float(h.t[i - 1]) if i else None), True
        self._judge(h.t[i:j].copy(), h.a[i:j].copy(), dt)

    def _judge(self, t: np.ndarray, a: np.ndarray, dt: float) -> None:
        """Feed samples of the watched run (interval ``dt``) to the watched hit's criterion.

        The watched hit is judged on the samples before the next hit of its run (a next
        hit that comes before the verdict supersedes it, by their times: the criterion's
        rule); the next hit takes the samples from where the watched one ended.
        """
        while t.size:
            if not self.watching():
                if self.crit is not None:
                    self.crit.update(t.copy(), a.copy())
                return
            w = self.watch
            keep = t > (w.t_hit if w.prev is None else w.prev)
            t, a = t[keep], a[keep]
            if not t.size:
                return
            q = min((x for x in w.view.hits if x > w.t_hit), default=math.inf)
            n = int(np.searchsorted(t, q))              # the samples before the next hit
            if n < t.size and first_uncovered(t[:n + 1], w.t_hit, dt, w.prev) == n:
                # the samples stopped covering it before the next hit: that ends it, not
                # the next hit (whether that one was placed yet or not: any chunks)
                last = float(t[n - 1]) if n else (
                    w.prev if w.prev is not None and w.prev > w.t_hit else w.t_hit)
                if last + MAX_SPACING_SAMPLES * dt < q:
                    n += 1
            used = self._judge_until(t[:n], a[:n], dt)
            if self.watching() and n < t.size:
                self._superseded(q)
                used = n
            if self.watching():
                return
            self._start_next(float(t[used - 1]) if used else -math.inf, dt)
            t, a = t[used:], a[used:]

    def _judge_until(self, t: np.ndarray, a: np.ndarray, dt: float) -> int:
        """Judge the watched hit on ``t``; return how many samples it used.

        The samples must cover the watch: it is judged only up to where they stop covering
        it, and ends unjudged there.
        """
        w = self.watch
        if not t.size or self.crit is None:
            return t.size
        fail = first_uncovered(t, w.t_hit, dt, w.prev)
        n = t.size if fail is None else fail
        for verdict in self.crit.update(t[:n], a[:n]):
            i = int(np.searchsorted(t, verdict.t_verdict))
            w.prev = float(t[i])
            self._on_verdict(verdict, float(verdict.t_verdict))
            return i + 1
        if n:
            w.prev = float(t[n - 1])
        if fail is not None:
            self._end_unjudged(float(t[fail]), w.prev is None and fail == 0,
                               float(t[fail - 1]) if fail else w.prev, dt=dt)
            return fail
        return n

    def _superseded(self, t_next: float) -> None:
        w = self.watch
        self._log.warning(
            f'hit at t={t_next:.6f} s came before the verdict of the hit at '
            f't={w.t_hit:.6f} s: watching the new hit (the old one gets no verdict)')
        self._publish_verdict(OUTCOME_SUPERSEDED)

    def _start_next(self, upto: float, dt: float | None) -> None:
        """Watch the next queued hit (judged on the kept samples up to ``upto`` [s])."""
        if not self._queue:
            return
        w = self._queue.pop(0)
        self.watch, self._verdict, self._unjudged = w, None, None
        self._t_last_hit = w.t_hit
        self._log.info(f'hit at t={w.t_hit:.6f} s (run {w.view.index}): watching')
        if dt is not None:
            self._catch_up(w.view, upto, dt)

    # ---- placing the acknowledgements -----------------------------------------------------
    def _place_pending(self) -> None:
        """Place each pending ack on its run; answer those no run will take."""
        for ack in list(self._pending):
            view = self._run_of(ack)
            if view is not None:
                self._pending.remove(ack)
                self._take_ack(ack, view)
            elif self._now_pub() - ack.sent > STALE_ACK_S or (self.views and all(
                    v.run.last_pub / _NS > ack.sent + ACK_LATE_S for v in self.views.values())):
                # no sample of any run can fit it any more (caster_sim.ros.runs.ack_fit)
                self._pending.remove(ack)
                self._unplaced(ack)

    def _run_of(self, ack: Ack) -> RunView | None:
        """Return the run that applied ``ack`` (caster_sim.ros.runs.ack_fit), if here."""
        best, where = None, -math.inf
        for view in self.views.values():
            h = view.hist
            fit = ack_fit(h.t, h.published, ack.t_hit, ack.sent)
            if fit is not None and fit > where:
                best, where = view, fit
        if best is None:                # the earliest run joined only after the hit
            late = [v for v in self.views.values() if v.t_fed is not None
                    and ack_late_start(v.t_fed, v.pub_fed, ack.t_hit, ack.sent)]
            best = min(late, key=lambda v: v.pub_fed) if late else None
        return best

    def _unplaced(self, ack: Ack) -> None:
        """Answer an ack whose run this detector has no samples of, around its sending.

        The same hit answered already (a second simulator's ack of it, whose samples never
        came): answered once.
        """
        other = self._answered_ids.get(ack.hit_id)
        if other is not None and abs(other - ack.sent) < SAME_HIT_S:
            self._log.warning(f'hit {ack.hit_id:.0f} was applied by a second simulator too '
                              f'(no sample of it here, at t={ack.t_hit:.6f} s): answered once')
            self.journal.answer(ack.key)
            return
        if ack.inherited is not None:
            self._answer_inherited(ack)
            return
        why = ('it was acknowledged before this detector ran' if ack.history else
               f'no {IMU_TOPIC} sample of the simulator that applied it came within '
               f'{STALE_ACK_S:g} s (the detector was not fed)')
        self._answer_alone(ack, OUTCOME_UNJUDGED_START, why)

    def _answer_alone(self, ack: Ack, outcome: int, reason: str,
                      t_fed: float = math.nan, t_acked: float = math.nan) -> None:
        """Publish the one verdict of a hit this detector never watched."""
        self._log.warning(f'hit {ack.hit_id:.0f} at t={ack.t_hit:.6f} s not judged: {reason}')
        self.hits += 1
        self._emit(Verdict(ack.hit_id, ack.t_hit, math.nan, outcome, math.nan, math.nan,
                           math.nan, LOST_UNKNOWN, t_fed, t_acked), ack.key, ack.sent)

    def _answer_orphans(self, force: bool = False) -> None:
        """Answer a predecessor's watched hits whose acks never came (``force``: now).

        A detector killed mid-watch left them in the journal; when their simulator died
        too before this detector matched it, no ack of them will ever come.
        """
        if not force and self._now_pub() - self.started <= ORPHAN_S:
            return
        for k, e in list(self.journal.watched.items()):
            if k in self._seen:
                continue
            self._seen.add(k)
            hit, _, sent_ns = k.partition('@')
            try:
                ack = Ack(k, float(hit), float(e.get('t_hit', math.nan)), int(sent_ns) / _NS,
                          True, e)
            except (TypeError, ValueError):      # not a key this detector writes
                continue
            self._answer_inherited(ack, 'its acknowledgement never came here (its simulator '
                                        'is gone too)')

    def _answer_inherited(self, ack: Ack, why: str = 'this one was not fed at the hit') -> None:
        e = ack.inherited
        self._answer_alone(ack, OUTCOME_UNJUDGED_KILLED,
                           f'the detector that watched it stopped without a verdict (killed); '
                           f'{why}',
                           float(e.get('t_fed', math.nan)), float(e.get('t_acked', math.nan)))

    def _take_ack(self, ack: Ack, view: RunView) -> None:
        """Watch a placed hit: a second simulator's ack of one, a late ack, a new watch."""
        other = self._answered_ids.get(ack.hit_id)
        w = self.watch
        held = [x for x in ([w] if self.watching() else []) + self._queue
                if x.hit_id == ack.hit_id and abs(x.sent - ack.sent) < SAME_HIT_S]
        if (other is not None and abs(other - ack.sent) < SAME_HIT_S) or held:
            # both simulators took the hit: its responses are two, its verdict none
            for x in held:
                self._answer_held(x, OUTCOME_UNJUDGED_TWO_SIMS,
                                  f'two simulators applied it (runs {x.view.index} and '
                                  f'{view.index}): its response is not one stream')
            self._log.warning(f'hit {ack.hit_id:.0f} was applied by a second simulator '
                              f'too (run {view.index}, at t={ack.t_hit:.6f} s): answered once')
            self.journal.answer(ack.key)
            return
        if ack.inherited is not None and view.t_fed is not None and view.t_fed > ack.t_hit:
            self._answer_inherited(ack)
            return
        why = self._second_publisher(ack, view)
        if why is not None:              # another simulator was publishing: it took it too
            self._answer_alone(ack, OUTCOME_UNJUDGED_TWO_SIMS,
                               f'two simulators applied it ({why}): its response is not one '
                               'stream', _nan(view.t_fed), _nan(view.t_last))
            return
        new = Watch(ack.key, ack.hit_id, ack.t_hit, ack.sent, view, _nan(view.t_last))
        self._note_speed(new)
        self.hits += 1
        self.journal.watch(ack.key, {'t_fed': _nan(view.t_fed), 't_acked': new.t_acked,
                                     't_hit': ack.t_hit})
        later = [t for t in view.hits if t > ack.t_hit]
        view.hits.append(ack.t_hit)
        passed = view.t_last is not None and later and view.t_last >= min(later)
        if passed:                       # a late ack of a hit before one already judged on
            self._judge_span(new, min(later))
            return
        if view.t_last is not None and ack.t_hit < view.t_last:
            self._log.info(
                f'hit {ack.hit_id:.0f} at t={ack.t_hit:.6f} s acknowledged after samples up '
                f'to t={view.t_last:.6f} s: judged from the kept samples')
        if self.watching() and w.view is view:
            if w.t_hit > ack.t_hit:      # the watched one comes after it: it waits
                self._queue.insert(0, w)
                self.watch = None
            elif w.prev is not None and w.prev >= ack.t_hit:   # it passed the new hit
                self._log.warning(
                    f'hit at t={ack.t_hit:.6f} s came before the verdict of the hit at '
                    f't={w.t_hit:.6f} s: watching the new hit (the old one gets no verdict)')
                held_crit = self.crit
                self.watch = None
                self._judge_span(w, ack.t_hit)
                self.crit = held_crit
            else:
                self._queue.append(new)                 # its time is still to come
                self._queue.sort(key=lambda x: x.t_hit)
                return
        elif self.watching():            # another run took over from the watched one
            self._log.warning(
                f'hit at t={ack.t_hit:.6f} s (run {view.index}) came before the verdict '
                f'of the hit at t={w.t_hit:.6f} s (run {w.view.index}): watching the new '
                'hit (the old one gets no verdict)')
            self._end_run_watches(OUTCOME_ABANDONED if self.runs.ended(w.view.run)
                                  else OUTCOME_SUPERSEDED)
        self._queue.insert(0, new)
        self._start_next(_nan(view.t_last), view.dt)

    def _second_publisher(self, ack: Ack, view: RunView) -> str | None:
        """Say which other simulator published when ``ack`` was sent, as known here now.

        What this detector had of the other runs when it took the ack decides, so the
        replay of a bag (which has them all) is given that decision instead
        (:attr:`known_two_sims`: the recorded verdicts' keys).
        """
        if self.known_two_sims is not None:
            return ('as the detector found when it took the ack'
                    if (ack.hit_id, ack.t_hit) in self.known_two_sims else None)
        others = [v.index for v in self.views.values()
                  if v is not view and publishing_at(v.hist.published, ack.sent)]
        if others:
            return f'runs {view.index} and {others[0]} published when it was acknowledged'
        # the /clock evidence too (the pendulum's): a second simulator's samples may not
        # have come yet when its clock interleaved with this one's
        clocks = (self.clock_runs.interleaved_at(round(ack.sent * _NS))
                  if self.clock_runs is not None else None)
        if clocks:
            return (f'/clock runs {clocks[0]} and {clocks[1]} interleaved when it was '
                    'acknowledged')
        return None

    def _judge_span(self, w: Watch, upto: float) -> None:
        """Answer hit ``w`` from the kept samples before ``upto`` [s] (the next hit's time).

        Its verdict is the criterion's before the next hit came; none by then: superseded.
        The watch in progress (if any) is left as it was.
        """
        view = w.view
        saved = self.watch, self.crit, self._verdict, self._unjudged
        self.watch, self._verdict, self._unjudged = w, None, None
        h = view.hist
        i = int(np.searchsorted(h.t, w.t_hit, side='right'))
        j = int(np.searchsorted(h.t, upto))
        if view.dt is not None:
            self._rebuild(view, w.t_hit + 0.5 * view.dt)
            w.prev, w.fed = (float(h.t[i - 1]) if i else None), True
            self._judge_until(h.t[i:j].copy(), h.a[i:j].copy(), view.dt)
        if self.watching():
            self._publish_verdict(OUTCOME_SUPERSEDED)
        self.watch, self.crit, self._verdict, self._unjudged = saved

    # ---- ends of a watch ------------------------------------------------------------------
    def watching(self) -> bool:
        """Say whether a hit is watched: no verdict yet, not ended unjudged or abandoned."""
        return self.watch is not None and self._verdict is None and self._unjudged is None

    def _end_unjudged(self, t_at: float, at_start: bool, t_before: float | None,
                      quiet: bool = False, dt: float | None = None) -> None:
        """End the watch without a verdict: the samples do not cover it at ``t_at``."""
        w = self.watch
        dt = w.view.dt if dt is None else dt
        if at_start:
            outcome = OUTCOME_UNJUDGED_START
            reason = (f'the first {IMU_TOPIC} sample after the hit at t={w.t_hit:.6f} s '
                      f'is at t={t_at:.6f} s: the detector was not fed at the hit (it '
                      'started late, or its reader was not matched yet)')
        else:
            outcome = OUTCOME_UNJUDGED_GAP
            reason = (f'no {IMU_TOPIC} sample between t={t_before:.6f} s and '
                      f't={t_at:.6f} s ({(t_at - max(t_before, w.t_hit)) / dt:.0f} '
                      f'intervals of {dt:g} s, more than {MAX_SPACING_SAMPLES:g}) in '
                      f'the window of the hit at t={w.t_hit:.6f} s')
            if not self._missing(w, t_at):
                reason += (' (none lost by sequence numbers: the stream came sparser, '
                           'e.g. imu_rate_hz lowered)')
        self._unjudge(outcome, t_at, reason, quiet)

    def _unjudge(self, outcome: int, t_at: float, reason: str, quiet: bool = False) -> None:
        self._unjudged = (outcome, t_at, reason)
        self._log.warning(f'hit at t={self.watch.t_hit:.6f} s not judged: {reason}')
        self._publish_verdict(outcome, t_at=t_at)
        if not quiet:
            self._done()

    def _done(self) -> None:
        """After a watch's end: a criterion without the watch, with the history up to it."""
        v, w = self.view, self.watch
        if v is not None and v.dt is not None and not self._queue:
            self._rebuild(v, w.prev + 0.5 * v.dt if w is not None and w.prev is not None
                          else math.inf)
        self._emit_status()

    def _check_ended(self) -> None:
        """Abandon the watch of a run that ended (a newer run published on without it)."""
        w = self.watch
        if w is not None and (self.watching() or self._queue) and self.runs.ended(w.view.run):
            self._log.warning(
                f'run {w.view.index} ended (the simulator restarted: run '
                f'{self.runs.newest.index} published for 1 s after its last sample at '
                f't={_nan(w.view.t_last):.6f} s): the watch of the hit at '
                f't={w.t_hit:.6f} s abandoned')
            self._end_run_watches(OUTCOME_ABANDONED)
            self.watch = None
            self._done()

    def _end_run_watches(self, outcome: int) -> None:
        """End the watch and the queued hits of its run (its simulator is gone)."""
        if self.watching():
            self._publish_verdict(outcome, end=outcome == OUTCOME_ABANDONED)
        for x in list(self._queue):
            self._answer_held(x, outcome, '')

    def _answer_held(self, x: Watch, outcome: int, reason: str) -> None:
        """Give a watched or queued hit its one verdict (``outcome``) now."""
        saved = self.watch, self._verdict, self._unjudged
        if x in self._queue:
            self._queue.remove(x)
        self.watch, self._verdict, self._unjudged = x, None, None
        if reason:
            self._unjudge(outcome, _nan(x.view.t_last), reason, quiet=True)
        else:
            self._publish_verdict(outcome, end=outcome == OUTCOME_ABANDONED)
        if saved[0] is not x:
            self.watch, self._verdict, self._unjudged = saved

    def check_silence(self, sim=None) -> None:
        """End the watch if its run's /clock ran on without its samples, or all went silent.

        Called periodically (and by the replay at the end of a bag).
        """
        self._release()
        self._place_pending()
        self._answer_orphans()
        self._check_ended()
        w = self.watch
        if w is None or not self.watching():
            return
        c = self._clock_of(w.view)
        last = max(w.view.run.last_pub, c.last_pub if c is not None else 0) / _NS
        if self._now_pub() - last > SIM_GONE_S:
            self._log.warning(
                f'nothing of run {w.view.index} for {self._now_pub() - last:.1f} s (its '
                f'simulator stopped): the watch of the hit at t={w.t_hit:.6f} s abandoned')
            self._end_run_watches(OUTCOME_ABANDONED)
            self.watch = None
            self._done()
            return
        if self.clock_runs is None:
            return
        silence = self._silence(w.view)
        if silence is not None:
            self._unjudge(OUTCOME_UNJUDGED_SILENT, _nan(w.view.t_last), silence)

    def _clock_of(self, view: RunView):
        if self.clock_runs is None:
            return None
        return pair(self.runs, self.clock_runs).get(view.index)

    def _silence(self, view: RunView) -> str | None:
        """Say why ``view``'s samples stopped while its simulator's /clock runs (None: not).

        Its /clock was published IMU_SILENT_S after its last sample, with a time past it.
        """
        c = self._clock_of(view)
        if c is None or view.t_last is None:
            return None
        slack = MAX_SPACING_SAMPLES * (view.dt or 0.0)
        if (c.last_pub - view.run.last_pub) / _NS <= IMU_SILENT_S or \
                c.last_stamp / _NS <= view.t_last + slack:
            return None
        return (f'no {IMU_TOPIC} sample of run {view.index} for '
                f'{(c.last_pub - view.run.last_pub) / _NS:.1f} s while {CLOCK_TOPIC} of '
                f'/{SIM_NODE} ran on (to t={c.last_stamp / _NS:.3f} s; the last sample at '
                f't={view.t_last:.6f} s)')

    def silence(self, sim, since_wall: float = -math.inf, since_t: float = -math.inf):
        """Say why the Imu stream is silent while the simulator's clock runs on (None: not)."""
        v = self.view
        return self._silence(v) if v is not None else None

    def stop(self) -> None:
        """End every hit this detector holds not judged: the detector stops."""
        if self.watching():
            self._unjudge(OUTCOME_UNJUDGED_STOPPED, _nan(self.watch.view.t_last),
                          'the detector was stopped before the verdict', quiet=True)
        for x in list(self._queue):
            self._answer_held(x, OUTCOME_UNJUDGED_STOPPED,
                              'the detector was stopped before the verdict')
        for ack in list(self._pending):
            self._pending.remove(ack)
            self._answer_alone(ack, OUTCOME_UNJUDGED_STOPPED,
                               'the detector was stopped before it could place it')
        self._answer_orphans(force=True)
        self._release(force=True)      # the verdicts waiting for their speed

    # ---- outputs --------------------------------------------------------------------------
    def _end_gap(self, view: RunView) -> int | None:
        c = self._clock_of(view)
        return tail(view.run.last_stamp, view.run.period,
                    c.last_stamp if c is not None else None, c is not None)[0]

    def _missing(self, w: Watch, t_to: float, end: bool = False) -> int:
        """Count the samples of ``w``'s run missing in its window up to ``t_to`` [s]."""
        h = w.view.hist
        i0 = max(int(np.searchsorted(h.t, w.t_hit, side='right')) - 1, 0)
        i1 = int(np.searchsorted(h.t, t_to, side='right')) - 1
        n = window_missing(h.seq, h.t, i0, i1)
        if end:
            gap = self._end_gap(w.view)
            n += gap or 0
        return n

    def _publish_verdict(self, outcome: int, verdict=None, t_at: float = math.nan,
                         end: bool = False) -> None:
        """Send /shimmy/verdict for the watched hit: a verdict, or why it gets none.

        ``t_at``: where an unjudged watch ended, with no amplitude; ``end``: the run
        ended (its end gap is in the window).
        """
        w, crit = self.watch, self.crit
        v = w.view
        if verdict is not None:
            t_verdict, amplitude, frequency = (verdict.t_verdict, verdict.amplitude,
                                               verdict.frequency)
            t_to = t_verdict
        elif math.isfinite(t_at):
            t_verdict, amplitude, frequency = t_at, math.nan, math.nan
            t_to = t_at
        else:
            t_verdict, frequency = math.nan, math.nan
            amplitude = crit.amplitude if crit is not None and w.prev is not None \
                else math.nan
            t_to = _nan(w.prev)
        lost = self._missing(w, t_to, end) if math.isfinite(t_to) else 0
        verdict = Verdict(w.hit_id, w.t_hit, t_verdict, outcome, amplitude, frequency,
                          self._note_speed(w), lost, _nan(v.t_fed), w.t_acked)
        if not (self._held or self._speed_due(w)):
            self._emit(verdict, w.key, w.sent)
        else:
            # the state after the hit is still to come (a reliable writer repairs a lost
            # state on its next heartbeat): the verdict waits for its roller speed
            self._answered_ids[verdict.hit_id] = w.sent
            self._held.append((w, verdict, self._now_pub()))
        if outcome in (OUTCOME_SUPERSEDED, OUTCOME_ABANDONED):
            self._verdict = None
            self._unjudged = (outcome, math.nan, '')

    def _release(self, force: bool = False) -> None:
        """Send the verdicts held for their roller speed, in order, once it is decided.

        One held for SPEED_WAIT_S of publication time (or ``force``: the detector stops)
        goes with what is known (nan: the state after the hit never came).
        """
        while self._held:
            w, verdict, since = self._held[0]
            self._note_speed(w)
            if self._speed_due(w) and not (force or self._now_pub() - since > SPEED_WAIT_S):
                return
            self._held.pop(0)
            self._emit(replace(verdict, roller_speed=w.speed), w.key, w.sent)

    def _emit(self, v: Verdict, k: str, sent: float) -> None:
        self._answered_ids[v.hit_id] = sent
        self.journal.answer(k)
        self._emit_verdict(v)

    def _on_verdict(self, verdict, t_v: float, quiet: bool = False) -> None:
        self._verdict = verdict
        self.verdicts += 1
        self._publish_verdict(OUTCOME_SHIMMY if verdict.shimmy else OUTCOME_DECAYED, verdict)
        self._emit_detected(bool(verdict.shimmy))
        if not quiet:
            self._log.info(self.status_text())
            self._done()

    def state(self) -> str:
        """Return idle (no hit yet), watching (a hit without verdict), or the last verdict."""
        if self.watch is None:
            return IDLE
        if self._verdict is not None:
            return SHIMMY if self._verdict.shimmy else DECAYED
        if self._unjudged is not None:
            return UNJUDGED
        return WATCHING

    def status_text(self) -> str:
        """Say in one line what the detector does or found."""
        state = self.state()
        v = self._verdict
        w = self.watch
        speed = self._note_speed(w) if w is not None else self.speed
        if state == SHIMMY and v is not None:
            text = (f'shimmy: the vibration continued {v.t_verdict - v.t_hit:.3f} s after the '
                    f'hit at t={v.t_hit:.6f} s (amplitude {v.amplitude:.3g} m/s^2, '
                    f'{v.frequency:.3g} Hz, roller {speed:.3g} m/s)')
        elif state == DECAYED and v is not None:
            text = (f'decayed: the vibration fell below {self._p("threshold"):g} m/s^2 '
                    f'{v.t_verdict - v.t_hit:.3f} s after the hit at t={v.t_hit:.6f} s')
        elif state == UNJUDGED and self._unjudged[2]:
            text = f'the hit at t={self._t_last_hit:.6f} s was not judged: {self._unjudged[2]}'
        elif state == WATCHING:
            text = f'watching the hit at t={w.t_hit:.6f} s (run {w.view.index})'
        elif self.dt is None:
            text = f'idle: no {IMU_TOPIC} samples yet'
        else:
            text = 'idle: waiting for a hit the simulator applies on ' + HIT_ACK_TOPIC
        if self.lost:
            text += f'; {self.lost} Imu samples of this run lost so far'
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
        view = self.view
        values = {
            'state': state,
            'amplitude_mps2': _fmt(amplitude),
            'frequency_hz': _fmt(frequency),
            'roller_speed_mps': _fmt(self.speed),
            't_hit_s': _fmt(_nan(self._t_last_hit)),
            'verdict_time_s': _fmt(t_verdict),
            'run': str(view.index if view is not None else 0),
            'imu_lost': str(self.lost),
            'imu_received': str(self.received),
            'imu_interval_s': _fmt(_nan(self.dt)),
            'first_imu_stamp_s': _fmt(_nan(self.t_first)),
            'last_imu_stamp_s': _fmt(_nan(self.t_last)),
            'hits': str(self.hits),
            'verdicts': str(self.verdicts),
            'threshold_mps2': _fmt(self._p('threshold')),
            'duration_s': _fmt(self._p('duration')),
            'window_s': _fmt(self._p('window')),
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
        if self.journal.error:
            message += f'; {self.journal.error}'
        return level, message, values

    def ready(self, alive: bool, within_s: float) -> bool:
        """Say whether a hit applied now would be judged.

        It would with the simulator ``alive``, samples within the last ``within_s`` wall
        seconds, the interval known and a window that fits.
        """
        return (self.crit is not None and alive
                and self._clock() - self.imu_wall <= within_s)
