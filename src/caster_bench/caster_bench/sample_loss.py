"""Lost samples of a stream, counted one way for every user (detector, recorder, analyze, run).

Primary method: the DDS publication sequence number of each message (rclpy's
``take_message(..., raw)`` returns it in the message info; the recorder stores it as the
MCAP message ``sequence``). A writer numbers its samples 1, 2, 3, ... so, per publisher:

- missing at the start = first sequence received - 1 (published before the reader was
  there, or lost in between);
- missing inside = the jumps of the sequence (exact at any rate, also across run-time
  changes of the simulator's ``imu_rate_hz``);
- a sequence (or, when given, a stamp) going back = a new publisher (the simulator
  restarted): its start is counted the same way. The message info carries no publisher
  id (rclpy 7.1.6), so publishers are told apart by their numbers: a message continues
  the publisher whose last number is closest below its own (exact for one publisher at a
  time, the bench's contract; a fair estimate for several at once);
- missing at the end = samples after the last one received up to the simulator's last
  ``/clock``, which by contract is the stamp of its last published sample. Without a
  ``/clock`` after the last sample the end cannot be known.

Fallback, for recordings without sequence numbers (0: other recorders): gaps in the
header stamps, each spacing compared with the spacings around it (so a change of the
sample rate is not a gap). The start and the end cannot be known that way.

Stamps and clock values are integers in nanoseconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import struct

import numpy as np

from caster_sim.ros.cdr import CdrError

SEQUENCE = 'sequence numbers'
STAMPS = 'header stamps'
MAX_EVENTS = 20         # gaps kept for the report (all are counted)
_MAX_PUBLISHERS = 64    # publishers tracked at once (the oldest idle one is dropped)
_NEIGHBOURS = 5         # spacings on each side that give the local sample period (stamps)


@dataclass
class Loss:
    """What a stream lost, and how that was counted."""

    method: str                  # SEQUENCE or STAMPS
    received: int
    at_start: int | None         # None: cannot be known
    in_gaps: int
    at_end: int | None           # None: cannot be known
    publishers: int = 0          # publisher runs seen (1 + restarts)
    gaps: int = 0                # number of gaps inside
    duplicates: int = 0
    first_gaps: list = field(default_factory=list)   # (after, missing): seq or stamp ns
    end_reason: str = ''         # why the end is unknown, or how it was checked

    @property
    def total(self) -> int | None:
        """Every sample missing, or None when the start or the end cannot be known."""
        if self.at_start is None or self.at_end is None:
            return None
        return self.at_start + self.in_gaps + self.at_end

    @property
    def known(self) -> int:
        """The samples known to be missing (a lower bound when ``total`` is None)."""
        return (self.at_start or 0) + self.in_gaps + (self.at_end or 0)

    def describe(self) -> str:
        """One line: the count, its parts and the method ('0 lost' only if all is there)."""
        if self.received == 0:
            return 'no samples received: losses cannot be counted'
        parts = [f"{'?' if self.at_start is None else self.at_start} before the first "
                 'received', f'{self.in_gaps} in {self.gaps} gap(s)',
                 f"{'?' if self.at_end is None else self.at_end} after the last received"]
        restarts = f', {self.publishers} publisher runs' if self.publishers > 1 else ''
        how = f'counted by {self.method}{restarts}'
        end = f'; end: {self.end_reason}' if self.end_reason else ''
        total = self.total
        if total is None and self.known == 0:
            return (f'no gap seen, completeness unknown ({", ".join(parts)}; {how}){end}')
        if total is None:
            return f'at least {self.known} lost ({", ".join(parts)}; {how}){end}'
        if total == 0:
            return f'0 lost ({how}){end}'
        return f'{total} lost ({", ".join(parts)}; {how}){end}'

    def as_dict(self) -> dict:
        """Return the counts as a dict (JSON, metadata.yaml)."""
        return {'method': self.method, 'received': self.received, 'lost': self.total,
                'lost_at_least': self.known, 'at_start': self.at_start,
                'in_gaps': self.in_gaps, 'at_end': self.at_end, 'gaps': self.gaps,
                'publishers': self.publishers, 'duplicates': self.duplicates,
                'first_gaps': [list(g) for g in self.first_gaps],
                'end': self.end_reason}


class _Run:
    """One publisher's numbers as seen so far."""

    __slots__ = ('last_seq', 'last_stamp', 'period')

    def __init__(self, seq: int, stamp: int | None):
        self.last_seq = seq
        self.last_stamp = stamp
        self.period: int | None = None    # ns between its last two consecutive samples


class SequenceCounter:
    """Streaming count by publication sequence numbers (see the module docstring).

    Feed the numbers (and, for stamped messages, the stamps [ns]) batch by batch in
    receive order; :meth:`report` gives the :class:`Loss` at any time. A sequence number
    of 0 means the middleware gives none: :attr:`unavailable` is then True and nothing is
    counted by this counter.
    """

    def __init__(self):
        self._runs: list[_Run] = []
        self._last: _Run | None = None      # the run of the last sample received
        self.received = 0
        self.at_start = 0
        self.in_gaps = 0
        self.gaps = 0
        self.duplicates = 0
        self.publishers = 0
        self.unavailable = False
        self.first_gaps: list[tuple[int, int]] = []
        self._before_first = 0

    @property
    def last_stamp(self) -> int | None:
        """Stamp [ns] of the last sample received (None: none, or fed without stamps)."""
        return None if self._last is None else self._last.last_stamp

    @property
    def lost(self) -> int:
        """Samples known missing so far (start of every publisher + gaps)."""
        return self.at_start + self.in_gaps

    @property
    def before_first(self) -> int:
        """Count what the first publisher sent before the first sample received.

        A reader that starts late never saw them: part of :attr:`lost`, apart from the
        later losses.
        """
        return self._before_first

    @property
    def lost_since_first(self) -> int:
        """Samples missing after the first one received (gaps, later publishers' starts)."""
        return self.lost - self._before_first

    def feed(self, seq, stamps=None) -> int:
        """Count one batch; returns the samples newly found missing."""
        s = np.asarray(seq, dtype=np.int64)
        if not s.size:
            return 0
        st = None if stamps is None else np.asarray(stamps, dtype=np.int64)
        before = self.lost
        self.received += int(s.size)
        if self.unavailable or np.any(s <= 0):
            self.unavailable = True
            return 0
        # A new segment wherever the numbers do not go on by one (or the stamp goes back).
        step = np.diff(s) != 1
        if st is not None:
            step |= np.diff(st) <= 0
        starts = np.concatenate([[0], np.flatnonzero(step) + 1])
        ends = np.concatenate([starts[1:], [s.size]])
        for a, b in zip(starts.tolist(), ends.tolist()):
            run = self._take(int(s[a]), None if st is None else int(st[a]))
            run.last_seq = int(s[b - 1])
            if st is not None:
                run.last_stamp = int(st[b - 1])
                if b - a >= 2:
                    run.period = int(st[b - 1] - st[b - 2])
            self._last = run
        return self.lost - before

    def _take(self, seq: int, stamp: int | None) -> _Run:
        """Find the run that ``seq`` continues (counting its gap), or start a new one."""
        best = None
        for run in self._runs:
            if run.last_seq == seq and (stamp is None or run.last_stamp == stamp):
                self.duplicates += 1     # the segment goes on from there
                return run
            if seq > run.last_seq and (stamp is None or run.last_stamp is None
                                       or stamp > run.last_stamp):
                if best is None or run.last_seq > best.last_seq:
                    best = run
        if best is not None:
            missing = seq - best.last_seq - 1
            if missing:
                self.in_gaps += missing
                self.gaps += 1
                if len(self.first_gaps) < MAX_EVENTS:
                    self.first_gaps.append((best.last_seq, missing))
            if stamp is not None and best.last_stamp is not None and missing == 0:
                best.period = stamp - best.last_stamp
            best.last_seq, best.last_stamp = seq, stamp
            return best
        run = _Run(seq, stamp)
        self.at_start += seq - 1
        if not self.publishers:
            self._before_first = seq - 1
        self.publishers += 1
        if len(self._runs) >= _MAX_PUBLISHERS:
            self._runs.pop(0)
        self._runs.append(run)
        return run

    def report(self, last_clock_ns: int | None = None, clock_known: bool = True) -> Loss:
        """Report the loss so far; the end is checked against the simulator's last /clock.

        ``clock_known`` False: no clock could be seen at all (say so rather than guess).
        """
        if self.unavailable:
            return Loss(SEQUENCE, self.received, None, 0, None,
                        end_reason='no sequence numbers (0) from the middleware')
        last = self._last
        at_end, why = tail(None if last is None else last.last_stamp,
                           None if last is None else last.period, last_clock_ns, clock_known)
        return Loss(SEQUENCE, self.received, self.at_start, self.in_gaps, at_end,
                    self.publishers, self.gaps, self.duplicates, list(self.first_gaps), why)


def tail(last_stamp_ns: int | None, period_ns: int | None, last_clock_ns: int | None,
         clock_known: bool = True) -> tuple[int | None, str]:
    """Count the samples after the last one received, from the simulator's last /clock.

    The simulator publishes /clock after each chunk with the stamp of its last published
    sample, so the samples stamped after ``last_stamp_ns`` up to ``last_clock_ns`` were
    published and are missing. Returns (count or None, how that was decided).
    """
    if last_stamp_ns is None:
        return None, 'the samples carry no stamp to compare with /clock'
    if not clock_known or last_clock_ns is None:
        return None, 'cannot be known (no /clock to compare with)'
    if last_clock_ns < last_stamp_ns - (period_ns or 2) // 2:
        return None, ('cannot be known (the last /clock is older than the last sample: the '
                      'record ends in the middle of a simulator step)')
    if last_clock_ns <= last_stamp_ns:
        return 0, 'the last sample is the one of the last /clock'
    if not period_ns:
        return None, 'cannot be known (no sample period to count with)'
    n = int(round((last_clock_ns - last_stamp_ns) / period_ns))
    return n, f'{n} sample(s) up to the last /clock'


def count_by_stamps(stamps_ns, last_clock_ns: int | None = None,
                    clock_known: bool = True) -> Loss:
    """Fallback without sequence numbers: gaps in the stamps (receive order).

    A spacing is a gap when it exceeds 1.5 times the local sample period, the larger of
    the shortest spacings just before and just after it: a change of the sample rate
    moves both sides, a gap only itself. A stamp going back starts a new publisher run.
    """
    st = np.asarray(stamps_ns, dtype=np.int64)
    loss = Loss(STAMPS, int(st.size), None, 0, None)
    if not st.size:
        loss.end_reason = 'no samples'
        return loss
    d = np.diff(st)
    back = np.flatnonzero(d <= 0)
    loss.publishers = 1 + int(np.count_nonzero(d < 0))
    loss.duplicates = int(np.count_nonzero(d == 0))
    bounds = np.concatenate([[0], back + 1, [st.size]])
    period = None
    for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
        seg = np.diff(st[a:b])
        if not seg.size:
            continue
        k = _NEIGHBOURS
        # candidates first (cheap): longer than 1.5x a neighbour
        left = np.concatenate([[seg[0]], seg[:-1]])
        right = np.concatenate([seg[1:], [seg[-1]]])
        cand = np.flatnonzero((seg > 1.5 * left) | (seg > 1.5 * right))
        for i in cand.tolist():
            lo = seg[max(0, i - k):i]
            hi = seg[i + 1:i + 1 + k]
            ref = max(int(lo.min()) if lo.size else 0, int(hi.min()) if hi.size else 0)
            if ref <= 0 or seg[i] <= 1.5 * ref:
                continue
            n = int(round(seg[i] / ref)) - 1
            loss.in_gaps += n
            loss.gaps += 1
            if len(loss.first_gaps) < MAX_EVENTS:
                loss.first_gaps.append((int(st[a + i]), n))
        period = int(seg[-1])
    loss.at_end, loss.end_reason = tail(int(st[-1]), period, last_clock_ns, clock_known)
    return loss


def count(seq, stamps_ns, last_clock_ns: int | None = None, clock_known: bool = True) -> Loss:
    """Count a whole recorded stream: by sequence numbers, or by stamps when it has none."""
    s = np.asarray(seq, dtype=np.int64)
    if s.size and np.all(s > 0):
        c = SequenceCounter()
        c.feed(s, stamps_ns)
        return c.report(last_clock_ns, clock_known)
    return count_by_stamps(stamps_ns, last_clock_ns, clock_known)


def stamp_ns(data: bytes) -> int:
    """Return the leading time [ns] of a CDR message.

    That is ``header.stamp`` of a stamped message (sensor_msgs/Imu), ``clock`` of
    rosgraph_msgs/Clock (int32 sec, uint32 nanosec after the 4-byte encapsulation header).
    """
    if len(data) < 12 or bytes(data[:2]) not in (b'\x00\x00', b'\x00\x01'):
        raise CdrError(f'{len(data)} bytes starting 0x{bytes(data[:4]).hex()}: not the CDR of a '
                       'stamped message or a clock')
    sec, nsec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nsec
