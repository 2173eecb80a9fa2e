"""The detector's engine replayed over a bag: what it said live, said again offline.

``caster-bench analyze`` judges a recording with the detector's own engine
(:class:`caster_bench.detection.watch.ShimmyWatch`), fed what the detector had: the
recorded Imu samples, ``/caster/state`` and ``/clock`` in the order they were published,
and each applied hit's acknowledgement where the detector took it. A recorded verdict
says where that was: ``t_fed`` (the detector's first sample of the hit's simulator run:
its view of the run begins there) and ``t_acked`` (its last sample when the ack came).
So the verdicts of one detector process on one run (one *group*: the same run and
``t_fed``) are replayed together from that sample on, each ack inserted after the sample
at its ``t_acked``; its ends are the detector's own: a "stopped" verdict stops the replay
at its sample, one its successor reported "killed" ends the watch there, a second
simulator's ack of the same hit comes at the "two simulators" verdict's sample. Hits
without a recorded verdict (and those of a detector that did not say its view: only
their outcome is compared) are judged by a detector fed the whole run from its first
sample, each ack taken when it was published.

Runs, the place of an ack on its run and the losses are the bench's one set of rules
(caster_sim.ros.runs, caster_bench.sample_loss), the same the live detector applies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from caster_bench.detection.views import KEEP_PUBLISHED_S
from caster_bench.detection.watch import ShimmyWatch
from caster_sim.physics.shimmy import DURATION_S, THRESHOLD_MPS2, WINDOW_S
from caster_sim.ros.contract import (OUTCOME_UNJUDGED_KILLED, OUTCOME_UNJUDGED_SILENT,
                                     OUTCOME_UNJUDGED_STOPPED, OUTCOME_UNJUDGED_TWO_SIMS,
                                     Verdict)
from caster_sim.ros.runs import SAME_HIT_S, RunSplitter, ack_fit, ack_late_start

_NS = 1e9
CHUNK = 1000              # samples fed at a time (the engine's verdicts do not depend on it)
FIELDS = ('outcome', 't_verdict', 'amplitude', 'frequency', 'roller_speed', 'imu_lost')


@dataclass
class AckRecord:
    """An applied hit's acknowledgement as recorded."""

    hit_id: float
    t_applied: float          # s, simulated
    sent_ns: int              # its publication time
    log_ns: int
    duration: float
    peak: float
    run: int = 0              # the simulator run that applied it (0: none in the bag)


@dataclass
class Streams:
    """What a bag holds of the bench, as the replay needs it (arrays in receive order)."""

    imu_seq: np.ndarray
    imu_ns: np.ndarray        # stamps
    imu_a: np.ndarray         # m/s^2
    imu_pub: np.ndarray       # publication times [ns]
    state: tuple              # (seq, stamp ns, roller m/s, pub ns) of /caster/state
    clock: tuple              # (seq, stamp ns, pub ns) of /clock
    acks: list[AckRecord]
    verdicts: list[tuple[Verdict, int]]             # (verdict, publication time ns)
    params: list[tuple[int, float, float, float]]   # (pub ns, threshold, duration, window)


@dataclass
class Run:
    """One simulator run of the bag, its samples in stamp order."""

    index: int
    t: np.ndarray             # s
    a: np.ndarray
    pub: np.ndarray           # s
    seq: np.ndarray


@dataclass
class Replayed:
    """The replay of one applied hit: the engine's verdict beside the recorded ones."""

    ack: AckRecord
    recorded: list[Verdict]
    replayed: Verdict | None
    diffs: list[str] = field(default_factory=list)   # fields that differ
    explained: str = ''       # why the inputs differ (not a disagreement), if they do
    legacy: bool = False      # recorded by a detector that did not say its view

    @property
    def agree(self) -> bool | None:
        """True: the replay equals the recorded verdict; None: nothing to compare."""
        if len(self.recorded) != 1 or self.replayed is None:
            return None
        return not self.diffs


def split_runs(s: Streams) -> tuple[RunSplitter, list[Run], np.ndarray]:
    """Split the bag's Imu into simulator runs; (splitter, runs, run number per sample)."""
    split = RunSplitter()
    of = split.feed(s.imu_seq, s.imu_ns, s.imu_pub)
    runs = []
    for r in split.runs:
        sel = np.flatnonzero(of == r.index)
        order = sel[np.argsort(s.imu_ns[sel], kind='stable')]
        runs.append(Run(r.index, s.imu_ns[order] / _NS, s.imu_a[order],
                        s.imu_pub[order] / _NS, s.imu_seq[order].astype(float)))
    return split, runs, of


def place_acks(s: Streams, runs: list[Run]) -> None:
    """Set each ack's run: the one publishing, not yet past the hit, when it was sent."""
    for ack in s.acks:
        best, where = 0, -math.inf
        for r in runs:
            fit = ack_fit(r.t, r.pub, ack.t_applied, ack.sent_ns / _NS)
            if fit is not None and fit > where:
                best, where = r.index, fit
        if not best:                    # a run the bag holds only from after the hit
            late = [r for r in runs if r.t.size and ack_late_start(
                r.t[0], r.pub[0], ack.t_applied, ack.sent_ns / _NS)]
            best = min(late, key=lambda r: r.pub[0]).index if late else 0
        ack.run = best


def _same(a: float, b: float) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float)
                      and math.isnan(a) and math.isnan(b))


def diff(rec: Verdict, rep: Verdict, fields=FIELDS) -> list[str]:
    """Return the ``fields`` in which two verdicts differ (nan equals nan), as text."""
    return [f'{f}: recorded {getattr(rec, f)!r}, replayed {getattr(rep, f)!r}'
            for f in fields if not _same(getattr(rec, f), getattr(rep, f))]


class _Log:
    def info(self, *a, **k):
        pass

    warning = error = info


def _params_at(s: Streams, pub_ns: int, default) -> tuple[float, float, float]:
    got = default
    for p, *values in s.params:
        if p <= pub_ns:
            got = tuple(values)
    return got


class _Group:
    """One detector process's view of one run, replayed (see the module doc)."""

    def __init__(self, s: Streams, run_of: np.ndarray, run: Run, t_fed: float | None,
                 params, explicit: bool):
        self.s, self.run_of, self.run, self.params = s, run_of, run, dict(zip(
            ('threshold', 'duration', 'window'), params))
        self.explicit = explicit         # t_fed from a recorded verdict
        if t_fed is None or not math.isfinite(t_fed):
            i = 0
        else:
            i = int(np.searchsorted(run.t, t_fed))
        self.i_fed = i
        self.pub_fed = run.pub[i] if i < run.t.size else math.inf
        self.t_fed = float(run.t[i]) if i < run.t.size else math.nan
        self.out: list[Verdict] = []
        self.events: list[tuple[float, int, object]] = []   # (stamp in run, order, event)
        # explicit: the hits whose detector found a second simulator publishing (the
        # engine's known_two_sims); otherwise the bag's evidence decides
        self.two_sims: set[tuple[float, float]] | None = set() if explicit else None

    def at(self, t_acked: float, event) -> None:
        """Insert ``event`` after the run's sample stamped ``t_acked`` (nan: before any)."""
        self.events.append((-math.inf if not math.isfinite(t_acked) else t_acked,
                            len(self.events), event))

    def replay(self, wanted: set[float], killed: set[float]) -> list[Verdict]:
        """Run the engine; return its verdicts for the hits ``wanted`` (ids)."""
        s = self.s
        now = [self.pub_fed]
        stopped = [False]

        def on_verdict(v: Verdict):
            if stopped[0]:
                return
            if v.hit_id in killed:       # its detector was killed before this verdict
                v = Verdict(v.hit_id, v.t_hit, math.nan, OUTCOME_UNJUDGED_KILLED, math.nan,
                            math.nan, math.nan, -1, v.t_fed, v.t_acked)
                stopped[0] = True
            self.out.append(v)
        eng = ShimmyWatch(self.params.__getitem__, _Log(), on_verdict, lambda x: None,
                          lambda: None, clock=lambda: 0.0, now_pub=lambda: now[0],
                          started=-math.inf)
        eng.clock_runs = RunSplitter(strict=False)
        eng.known_two_sims = self.two_sims
        # the run from the detector's first sample of it on, the others (whether they
        # published alongside) from a kept span before
        lo = self.pub_fed * _NS
        imu = np.flatnonzero((s.imu_pub >= lo) | ((self.run_of != self.run.index) & (
            s.imu_pub >= lo - KEEP_PUBLISHED_S * _NS)))
        cq, cns, cpub = (np.asarray(x) for x in s.clock)
        sq, sns, sv, spub = (np.asarray(x) for x in s.state)
        # in publication order (two simulators' messages come interleaved)
        c_i = np.flatnonzero(cpub >= lo)
        c_i = c_i[np.argsort(cpub[c_i], kind='stable')]
        s_i = np.flatnonzero(spub >= lo)
        s_i = s_i[np.argsort(spub[s_i], kind='stable')]
        c_pub, s_pub = cpub[c_i], spub[s_i]
        events = sorted(self.events)
        # the run's samples at which an event comes: its stamp's position in the stream
        mine = imu[self.run_of[imu] == self.run.index]
        mine_t = s.imu_ns[mine] / _NS
        cut = []
        for t_ev, _, ev in events:
            k = int(np.searchsorted(mine_t, t_ev, side='right'))   # samples before it
            cut.append((int(np.searchsorted(imu, mine[k - 1], side='right')) if k else 0, ev))
        pos, ci, si, ei = 0, 0, 0, 0
        n = imu.size
        while pos <= n and not stopped[0]:
            end = min(n, pos + CHUNK)
            if ei < len(cut) and cut[ei][0] < end:
                end = max(cut[ei][0], pos)
            if end > pos:
                idx = imu[pos:end]
                p_end = s.imu_pub[idx[-1]]
                k = int(np.searchsorted(s_pub, p_end, side='right'))
                if k > si:                   # the states and clocks published before
                    j = s_i[si:k]
                    eng.on_states(sns[j], sv[j], sq[j], spub[j])
                    si = k
                k = int(np.searchsorted(c_pub, p_end, side='right'))
                if k > ci:
                    j = c_i[ci:k]
                    eng.clock_runs.feed(cq[j], cns[j], cpub[j])
                    ci = k
                # the stamps as the live detector makes them of the bytes (sec + nsec 1e-9)
                ns = s.imu_ns[idx]
                eng.t_buf.extend((ns // 10**9 + (ns % 10**9) * 1e-9).tolist())
                eng.a_buf.extend(s.imu_a[idx].tolist())
                eng.pub_buf.extend(s.imu_pub[idx].tolist())
                eng.seq_buf.extend(s.imu_seq[idx].tolist())
                eng.ns_buf.extend(s.imu_ns[idx].tolist())
                now[0] = p_end / _NS
                eng.flush()
                eng.check_silence()
            while ei < len(cut) and cut[ei][0] <= end and not stopped[0]:
                ev = cut[ei][1]
                ei += 1
                if ev == 'stop':
                    eng.stop()
                    stopped[0] = True
                else:
                    eng.on_ack(ev.t_applied, ev.hit_id, ev.sent_ns / _NS)
            if {v.hit_id for v in self.out} >= wanted and ei >= len(cut):
                break
            if end >= n:
                break
            pos = end
        if not stopped[0]:                 # the bag ends: a simulator gone since is gone
            now[0] = math.inf
            eng.check_silence()
        return [v for v in self.out if v.hit_id in wanted]


def replay(s: Streams, threshold: float | None = None, duration: float | None = None,
           window: float | None = None) -> tuple[list[Run], list[Replayed]]:
    """Replay the detector over ``s``; (the runs, one Replayed per applied hit).

    The criterion's parameters are the detector's own as recorded (its /diagnostics),
    unless given.
    """
    split, runs, run_of = split_runs(s)
    place_acks(s, runs)
    by_run = {r.index: r for r in runs}
    given = (threshold, duration, window)
    default = tuple(g if g is not None else d for g, d in
                    zip(given, (THRESHOLD_MPS2, DURATION_S, WINDOW_S)))
    explicit = any(g is not None for g in given)

    def params(pub):
        return default if explicit else _params_at(s, pub, default)
    recorded: dict[tuple[float, float], list[tuple[Verdict, int]]] = {}
    for v, pub in s.verdicts:
        recorded.setdefault((v.hit_id, v.t_hit), []).append((v, pub))
    acks = {(a.hit_id, a.t_applied): a for a in s.acks}
    results: dict[tuple[float, float], Replayed] = {}
    groups: dict[tuple[int, float], list[tuple[AckRecord, Verdict, int]]] = {}
    loose: list[AckRecord] = []
    for k, ack in acks.items():
        vs = [v for v, _ in recorded.get(k, [])]
        results[k] = Replayed(ack, vs, None)
        twin = _twin(ack, s.acks, recorded)
        if not vs and twin is not None:
            results[k].explained = (f'a second simulator applied this hit too (run '
                                    f'{twin.run} at t={twin.t_applied:.6f} s): one verdict '
                                    'for both')
            continue
        if not vs:
            loose.append(ack)
            continue
        v, pub = recorded[k][0]
        if not math.isfinite(v.t_fed) and v.unjudged:   # answered without its run's samples
            results[k].replayed = Verdict(v.hit_id, v.t_hit, math.nan, v.outcome, math.nan,
                                          math.nan, math.nan, -1, math.nan, math.nan)
            continue
        if not math.isfinite(v.t_fed):       # an older detector's: its view is not known
            results[k].legacy = True
            loose.append(ack)
            continue
        if ack.run == 0:
            results[k].explained = 'the bag holds no samples of the run that applied it'
            continue
        groups.setdefault((ack.run, v.t_fed), []).append((ack, v, pub))
    for (run, t_fed), members in groups.items():
        g = _Group(s, run_of, by_run[run], t_fed, params(min(p for _, _, p in members)),
                   True)
        killed = set()
        for ack, v, _ in members:
            g.at(v.t_acked, ack)
            if v.outcome == OUTCOME_UNJUDGED_STOPPED:
                g.at(v.t_verdict, 'stop')
            elif v.outcome == OUTCOME_UNJUDGED_KILLED:
                killed.add(v.hit_id)
            elif v.outcome == OUTCOME_UNJUDGED_TWO_SIMS and not math.isfinite(v.t_verdict):
                # said when it took the ack: another run published then, as far as that
                # detector knew (the bag knows more, or less): its knowledge is the input
                g.two_sims.add((ack.hit_id, ack.t_applied))
            elif v.outcome == OUTCOME_UNJUDGED_TWO_SIMS:     # the second ack came
                for other in s.acks:
                    if other.hit_id == ack.hit_id and other is not ack:
                        g.at(v.t_verdict, other)
        out = g.replay({a.hit_id for a, _, _ in members}, killed)
        for ack, v, _ in members:
            got = [x for x in out if x.hit_id == ack.hit_id and x.t_hit == ack.t_applied]
            res = results[(ack.hit_id, ack.t_applied)]
            res.replayed = got[0] if got else None
    # hits no detector answered: a detector fed the whole run, taking each ack when sent
    for run in {a.run for a in loose if a.run}:
        r = by_run[run]
        mine = [a for a in loose if a.run == run]
        g = _Group(s, run_of, r, None, params(min(a.sent_ns for a in mine)), False)
        for a in mine:
            k = int(np.searchsorted(r.pub, a.sent_ns / _NS))
            g.at(float(r.t[k - 1]) if k else math.nan, a)
        for v in g.replay({a.hit_id for a in mine}, set()):
            res = results.get((v.hit_id, v.t_hit))
            if res is not None and res.replayed is None:
                res.replayed = v
    for res in results.values():
        if res.agree is not None:
            res.diffs = diff(res.recorded[0], res.replayed, FIELDS[:1] if res.legacy
                             else FIELDS)
            if res.diffs and not res.explained:
                res.explained = explain(res, by_run.get(res.ack.run))
    return runs, sorted(results.values(), key=lambda r: (r.ack.sent_ns, r.ack.t_applied))


def _twin(ack: AckRecord, acks: list[AckRecord], recorded) -> AckRecord | None:
    """Return the ack of the same hit by another simulator that has a verdict, if any."""
    for other in acks:
        if (other is not ack and other.hit_id == ack.hit_id
                and abs(other.sent_ns - ack.sent_ns) < SAME_HIT_S * _NS
                and (other.hit_id, other.t_applied) in recorded):
            return other
    return None


def explain(res: Replayed, run: Run | None) -> str:
    """Say why the detector's inputs and the bag's differ for this hit ('' if they do not)."""
    rec, rep = res.recorded[0], res.replayed
    if run is None:
        return ''
    if math.isfinite(rec.t_verdict) and run.t.size and run.t[-1] < rec.t_verdict:
        return (f"the bag ends (t={run.t[-1]:.6f} s) before the detector's verdict "
                f'(t={rec.t_verdict:.6f} s)')
    if math.isfinite(rec.t_fed) and not np.any(run.t == rec.t_fed):
        return f"the bag lacks the detector's first sample of the run (t={rec.t_fed:.6f} s)"
    if rec.outcome == OUTCOME_UNJUDGED_SILENT and np.any(run.t > rec.t_verdict):
        return ("the detector's samples of the run stopped at t="
                f'{rec.t_verdict:.6f} s while its /clock ran on; the bag has later ones (they '
                'reached the detector late, or never)')
    if res.diffs and all(d.startswith('roller_speed') for d in res.diffs) and not math.isfinite(
            rep.roller_speed):
        return "the bag holds no /caster/state of the run at the hit (the detector's had one)"
    if res.diffs and all(d.startswith('roller_speed') for d in res.diffs) and not math.isfinite(
            rec.roller_speed):
        return ("the detector did not have the run's /caster/state at the hit (its roller speed "
                'unknown); the bag has it')
    if rec.imu_lost >= 0 and rep.imu_lost >= 0 and rec.imu_lost != rep.imu_lost:
        who = 'the detector' if rec.imu_lost > rep.imu_lost else 'the bag'
        return (f'{who} misses samples of the window the other has (detector: '
                f'{rec.imu_lost} missing, bag: {rep.imu_lost})')
    return ''
