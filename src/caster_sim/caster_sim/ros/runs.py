"""Simulator runs: the one rule that splits a stream into the lives of its publishers.

A simulator process publishes ``/caster/imu``, ``/clock``, ``/caster/state`` and
``/caster_sim/hit_ack``. Each of its writers numbers its messages 1, 2, 3, ... (the DDS
publication sequence number, which the message info and the MCAP ``sequence`` carry) and
stamps them with simulated time that never goes back. A *run* is one such life: its
messages continue one another (the number goes up, the stamp goes up; a ``/clock`` may
repeat its time while the simulator holds). A message that continues no run seen so far
begins a new one: the simulator restarted, or a second one publishes into the domain.
The detector (live), ``caster-bench analyze``, ``info`` and ``recover`` (offline), the
recorder and the loss accounting (:mod:`caster_bench.sample_loss`) all split their
streams with :class:`RunSplitter` and tie the simulator's topics and acknowledgements to
its runs with :func:`pair` and :func:`ack_fit`; nothing else decides where a run begins.

The rules:

- continuation: a message continues the run whose last number is the closest below its
  own and whose last stamp is below its own (at or below, for ``/clock``), and either
  follows it by one or was published at most :data:`SILENT_S` after it: a new writer
  whose numbers and stamps happen to be above the old one's (a receiver that matched it
  late, after a short-lived predecessor) comes after the old one fell silent, and has
  missed messages. The same number, stamp and publication time again is a duplicate
  (a restarted simulator repeats its predecessor's numbers and stamps). Without sequence
  numbers (0: another recorder) the stamps and that silence alone decide.
- two simulators at once: a message that continues a run, published after a newer run's
  first message while that one still publishes (its last within :data:`CONFLICT_S`):
  their messages interleave (:meth:`RunSplitter.conflict`). A restart never interleaves:
  the old run's last message is published before the new run's first.
- the run of another topic's run (``/clock``, ``/caster/state``): the one whose
  publication times overlap most (:func:`pair`); the run of an acknowledgement: the one
  that was publishing, not yet past the hit, when it was sent (:func:`ack_fit`), or the
  one this receiver joined only after the hit (:func:`ack_late_start`); another run
  publishing then (:func:`publishing_at`) took the same hit: two simulators applied it.
- a run has ended once a newer run has published for :data:`ENDED_S` after its last
  message (:meth:`RunSplitter.ended`).

Times: stamps and publication times (DDS ``source_timestamp``, MCAP ``publish_time``)
are integers in nanoseconds; publication times of one machine share its system clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MAX_EVENTS = 20           # gaps kept per run for the report (all are counted)
MAX_RUNS = 64             # runs kept open for continuation (the oldest idle one is closed)
CONFLICT_S = 1.0          # two runs' messages interleaving this recently: two simulators
SILENT_S = 1.0            # a run silent this long is continued only by its very next number
ENDED_S = 1.0             # a newer run published this long after a run's last: it ended
# An ack is sent while its simulator publishes: a sample of its run lies within this span
# around the ack (publication times; a loaded machine delays a publication a little).
ACK_ALIVE_S = 1.0         # s before the ack
ACK_LATE_S = 0.5          # s after it
STALE_ACK_S = 5.0         # an ack no run took within this many seconds gets no run
# Two acknowledgements of one hit id sent this close: one hit, two simulators applied it
# (a pendulum's ids never repeat; hand-made ones are not reused this fast).
SAME_HIT_S = 2.0
_NS = 1_000_000_000


@dataclass
class Run:
    """One writer's life as seen by one receiver: its numbers, stamps and gaps [ns]."""

    index: int                   # 1, 2, 3, ... in the order the runs began
    first_seq: int
    first_stamp: int
    first_pub: int
    last_seq: int = 0
    last_stamp: int = 0
    last_pub: int = 0
    received: int = 0            # messages taken (duplicates not counted)
    in_gaps: int = 0             # missing by sequence number between received ones
    gaps: int = 0
    duplicates: int = 0
    period: int | None = None    # ns between its last two consecutive messages
    first_gaps: list = field(default_factory=list)   # (after seq, missing)

    def __post_init__(self):
        # one message before the first, so that the caller's update counts the first
        self.last_seq, self.last_stamp, self.last_pub = (self.first_seq - 1, self.first_stamp,
                                                         self.first_pub)

    @property
    def at_start(self) -> int:
        """Count what the writer published before the first message received."""
        return max(self.first_seq - 1, 0)

    @property
    def lost_so_far(self) -> int:
        """Missing at the start and in gaps (the end is counted once the run ended)."""
        return self.at_start + self.in_gaps

    def _gap(self, seq: int) -> None:
        missing = seq - self.last_seq - 1
        if missing > 0:
            self.in_gaps += missing
            self.gaps += 1
            if len(self.first_gaps) < MAX_EVENTS:
                self.first_gaps.append((self.last_seq, missing))


_INT64_MAX = (1 << 63) - 1


def ns_array(values) -> np.ndarray:
    """Return times [ns] as int64; those past int64's end (April 2262) clipped to it.

    MCAP's log and publication times are unsigned 64-bit, so a hostile bag holds times that
    int64 cannot; clipped, they compare as "at the end" instead of ending the command.
    """
    try:
        return np.asarray(values, dtype=np.int64)
    except OverflowError:
        return np.array([min(int(v), _INT64_MAX) for v in values], dtype=np.int64)


class RunSplitter:
    """Messages of one topic, batch by batch in receive order, assigned to runs.

    ``strict``: stamps of a writer strictly increase (samples); False: they may repeat
    (``/clock`` while the simulator holds). ``feed`` returns each message's run index
    (1, 2, ...; 0 for a duplicate).
    """

    def __init__(self, strict: bool = True):
        self.strict = strict
        self.runs: list[Run] = []
        self._open: list[Run] = []
        self.received = 0
        self.no_sequence = False      # the middleware gave no numbers (0): stamps decide
        self.interleaved_pub: int | None = None   # last message proving two writers [ns]
        self.interleaved_runs: tuple[int, int] | None = None
        self._dup: Run | None = None
        self._slept: list[tuple[int, int]] = []   # spans this receiver did not run [ns]

    @property
    def newest(self) -> Run | None:
        """Return the run that began last (None before any message)."""
        return self.runs[-1] if self.runs else None

    def slept(self, start: int, end: int) -> None:
        """Note that this receiver did not run from ``start`` to ``end`` [ns, system clock].

        A writer's silence that this span explains is the receiver's (SIGSTOP, a stall),
        not the writer's: a message after it, numbered and stamped above a run's last,
        continues that run (it missed the messages between), not a new writer's.
        """
        self._slept = (self._slept + [(int(start), int(end))])[-MAX_EVENTS:]

    def _asleep(self, last_pub: int, pub: int) -> bool:
        """Say whether this receiver's sleep explains the silence from ``last_pub`` to ``pub``."""
        tol = SILENT_S * _NS
        return any(s0 - tol <= last_pub and pub <= s1 + tol for s0, s1 in self._slept)

    def feed(self, seq, stamp, pub) -> np.ndarray:
        """Assign a batch (arrays of sequence numbers, stamps [ns], publication times [ns])."""
        s = np.asarray(seq, dtype=np.int64)
        st = np.asarray(stamp, dtype=np.int64)
        pb = ns_array(pub)
        out = np.zeros(s.size, dtype=np.int64)
        if not s.size:
            return out
        self.received += int(s.size)
        if self.no_sequence or np.any(s <= 0):
            self.no_sequence = True
            s = np.zeros_like(s)
        # A segment runs on wherever the number steps by one and the stamp goes on.
        dst = np.diff(st)
        step = (dst <= 0) if self.strict else (dst < 0)
        if not self.no_sequence:
            step |= np.diff(s) != 1
        starts = np.concatenate([[0], np.flatnonzero(step) + 1]).tolist()
        for a, b in zip(starts, starts[1:] + [s.size]):
            run = self._take(int(s[a]), int(st[a]), int(pb[a]))
            if run is None:            # a duplicate: the rest of the segment goes on
                a += 1
                if a == b:
                    continue
                run = self._dup
            out[a:b] = run.index
            run.last_seq = int(s[b - 1])
            run.last_stamp, run.last_pub = int(st[b - 1]), int(pb[b - 1])
            run.received += b - a
            if b - a >= 2:
                run.period = int(st[b - 1] - st[b - 2])
        return out

    def _take(self, seq: int, stamp: int, pub: int) -> Run | None:
        """Return the run that the message continues (its gap counted), or a new one.

        None for a duplicate (the same number and stamp again; :attr:`_dup` is its run).
        The caller moves the run's last message on.
        """
        best = None
        self._dup = None
        for run in self._open:
            same = stamp == run.last_stamp
            # the same message again (a restarted simulator repeats numbers and stamps,
            # but not the time it publishes them)
            if same and pub == run.last_pub and (seq == run.last_seq or self.no_sequence):
                run.duplicates += 1
                self._dup = run
                return None
            later = stamp > run.last_stamp or (same and not self.strict)
            follows = self.no_sequence or seq > run.last_seq
            near = (seq == run.last_seq + 1 or pub - run.last_pub <= SILENT_S * _NS
                    or self._asleep(run.last_pub, pub))
            # the closest below; of two alike (a restarted simulator repeats its
            # predecessor's numbers and stamps), the one that published last
            if later and follows and near and (
                    best is None or (run.last_seq, run.last_stamp, run.last_pub)
                    > (best.last_seq, best.last_stamp, best.last_pub)):
                best = run
        if best is None:
            run = Run(len(self.runs) + 1, seq, stamp, pub)
            self.runs.append(run)
            if len(self._open) >= MAX_RUNS:
                self._open.pop(0)
            self._open.append(run)
            return run
        # a newer run still publishing, begun before this message: two writers at once
        for newer in self.runs[best.index:]:
            if newer.first_pub < pub and newer.last_pub >= pub - CONFLICT_S * _NS:
                self.interleaved_pub = max(pub, self.interleaved_pub or pub)
                self.interleaved_runs = (best.index, newer.index)
        if not self.no_sequence:
            best._gap(seq)
        if stamp != best.last_stamp and (self.no_sequence or seq == best.last_seq + 1):
            best.period = stamp - best.last_stamp
        return best

    def conflict(self, now_pub: int) -> bool:
        """Two writers publish at once: interleaving within CONFLICT_S before ``now_pub``."""
        return (self.interleaved_pub is not None
                and now_pub - self.interleaved_pub <= CONFLICT_S * _NS)

    def interleaved_at(self, sent: int) -> tuple[int, int] | None:
        """Return the two runs that interleaved while publishing at ``sent`` [ns], if any.

        Both of the last two runs seen publishing at once (:meth:`conflict`) published
        from before ``sent`` + ACK_LATE_S to after ``sent`` - ACK_ALIVE_S: two simulators
        took what was acknowledged at ``sent`` (the /clock evidence of the pendulum's
        refusal, for a receiver that has no samples of the second one yet).
        """
        if self.interleaved_runs is None:
            return None
        runs = [self.get(i) for i in self.interleaved_runs]
        if all(r.first_pub <= sent + ACK_LATE_S * _NS and r.last_pub >= sent - ACK_ALIVE_S * _NS
               for r in runs):
            return self.interleaved_runs
        return None

    def ended(self, run: Run) -> bool:
        """Say whether a newer run published ENDED_S after ``run``'s last message (it ended)."""
        newer = [r for r in self.runs if r.index > run.index]
        return any(r.last_pub - run.last_pub >= ENDED_S * _NS for r in newer)

    def get(self, index: int) -> Run:
        """Return run number ``index`` (1-based)."""
        return self.runs[index - 1]


def _stamp_at(run: Run, pub: int) -> float:
    """Return ``run``'s stamp [ns] when it published at ``pub`` (straight between its ends)."""
    if pub >= run.last_pub or run.last_pub == run.first_pub:
        return float(run.last_stamp)
    if pub <= run.first_pub:
        return float(run.first_stamp)
    f = (pub - run.first_pub) / (run.last_pub - run.first_pub)
    return run.first_stamp + f * (run.last_stamp - run.first_stamp)


def pair(samples: RunSplitter, other: RunSplitter) -> dict[int, Run]:
    """Return, per run of ``samples``, the run of ``other`` from the same simulator.

    A simulator publishes its topics from one loop (its ``/clock``, its
    ``/caster/state``, its Imu), at one simulated time: of the runs of ``other`` that
    published alongside (within ENDED_S), the one whose time was nearest the sample run's
    when that one last published (two simulators at once run at other times). None
    alongside: none for that run.
    """
    out: dict[int, Run] = {}
    tol = ENDED_S * _NS
    for r in samples.runs:
        near = [c for c in other.runs
                if c.first_pub <= r.last_pub + tol and c.last_pub >= r.first_pub - tol]
        if near:
            out[r.index] = min(near, key=lambda c: abs(_stamp_at(c, r.last_pub)
                                                       - r.last_stamp))
    return out


def ack_fit(t: np.ndarray, pub: np.ndarray, t_applied: float, sent: float) -> float | None:
    """Tell how an acknowledgement fits one run's samples; None: it is not this run's.

    ``t``, ``pub``: the run's samples as a receiver keeps them (stamps and publication
    times [s], increasing); ``t_applied`` [s]: the hit; ``sent`` [s]: when the ack was
    published. A simulator acknowledges a hit when it takes it, at its current time and
    before it publishes the sample at the hit, so its run was publishing when the ack
    was sent, not yet past the hit: a sample published within [sent - ACK_ALIVE_S, sent
    + ACK_LATE_S] stamped at or before the hit. Returns the stamp of the last such
    sample (of two runs publishing at once, the one closer to the hit took it).
    """
    lo = int(np.searchsorted(pub, sent - ACK_ALIVE_S))
    hi = int(np.searchsorted(pub, sent + ACK_LATE_S, side='right'))
    if hi <= lo:
        return None
    near = t[lo:hi]
    ok = near[near <= t_applied]
    return float(ok[-1]) if ok.size else None


def publishing_at(pub: np.ndarray, sent: float) -> bool:
    """Say whether a run published around ``sent`` [s], as an acknowledgement's run does.

    ``pub``: the run's publication times as a receiver keeps them [s], increasing: one
    within [sent - ACK_ALIVE_S, sent + ACK_LATE_S]. Two runs publishing when a hit was
    acknowledged both took it (two simulators in one domain get every hit).
    """
    lo = int(np.searchsorted(pub, sent - ACK_ALIVE_S))
    return lo < pub.size and pub[lo] <= sent + ACK_LATE_S


def ack_late_start(t_first: float, pub_first: float, t_applied: float, sent: float) -> bool:
    """Tell whether an ack that fits no run's samples is a run this receiver joined late.

    Its first sample here (``t_first`` [s], published at ``pub_first`` [s]) is after the
    hit, and was published from ACK_ALIVE_S before the ack to STALE_ACK_S after it: the
    receiver began to get that run only after the hit (a detector started late, or its
    reader matched late); the hit is that run's, not judged.
    """
    return t_first > t_applied and sent - ACK_ALIVE_S <= pub_first <= sent + STALE_ACK_S
