"""Lost samples: one definition, per simulator run, for every receiver of a stream.

A simulator run (:mod:`caster_sim.ros.runs`) numbers its samples 1, 2, 3, ... (the DDS
publication sequence number; the recorder stores it as the MCAP ``sequence``). For one
receiver (the detector, the recorder, a bag read back) and one run, the samples lost are
those the run published and the receiver does not have:

- at the start: the first sequence number received - 1 (published before the receiver
  was there, or lost on the way);
- in gaps: the jumps of the sequence numbers (exact at any rate, also across run-time
  changes of the simulator's ``imu_rate_hz``);
- at the end: the samples stamped after the last one received up to the run's last
  ``/clock`` (by contract the stamp of its last published sample), counted at the run's
  last sample interval. It is known for a run that ended (a newer run began) once a
  ``/clock`` of it at or after its last sample was seen, and for the run still going at
  the end of a recording only when that recording ended cleanly (the recorder waits for
  the ``/clock`` of its last samples); a killed recorder's bag says "at least N lost, end
  unknown", never "0 lost".

The same numbers serve the detector's verdicts (the samples missing in a hit's window:
:func:`window_missing`), its state and ``/diagnostics`` (its run's total), the recorder's
``metadata.yaml``, ``caster-bench info`` and ``run --benchmark``.

Fallback, for recordings without sequence numbers (0: other recorders): gaps in the
header stamps, each spacing compared with the spacings around it (so a change of the
sample rate is not a gap); the start and the end cannot be known that way.

Stamps and clock values are integers in nanoseconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import struct

import numpy as np

from caster_sim.ros.cdr import CdrError
from caster_sim.ros.runs import MAX_EVENTS, Run, RunSplitter, pair

SEQUENCE = 'sequence numbers'
STAMPS = 'header stamps'
_NEIGHBOURS = 5         # spacings on each side that give the local sample period (stamps)
END_OPEN = 'unknown (the recording did not end cleanly: samples may have come after it)'


@dataclass
class Loss:
    """What one simulator run lost for one receiver, and how that was counted."""

    method: str                  # SEQUENCE or STAMPS
    received: int
    at_start: int | None         # None: cannot be known
    in_gaps: int
    at_end: int | None           # None: cannot be known
    run: int = 1                 # the run's number in its stream (1, 2, ...)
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

    def headline(self) -> str:
        """Say the count alone: 'N lost', or 'at least N lost, end unknown'."""
        if self.received == 0:
            return 'no samples received: losses cannot be counted'
        if self.total is not None:
            return f'{self.total} lost'
        unknown = [w for w, x in (('start', self.at_start), ('end', self.at_end)) if x is None]
        # never "0 lost" when not every sample is known to be there
        head = f'at least {self.known} lost' if self.known else 'no sample missing seen'
        return f"{head}, {' and '.join(unknown)} unknown"

    def describe(self) -> str:
        """One line: the count, its parts and the method ('0 lost' only if all is there)."""
        head = self.headline()
        if self.received == 0:
            return head
        how = f'counted by {self.method}'
        end = f'; end: {self.end_reason}' if self.end_reason else ''
        if self.total == 0:
            return f'{head} ({how}){end}'
        parts = [f"{'?' if self.at_start is None else self.at_start} before the first "
                 'received', f'{self.in_gaps} in {self.gaps} gap(s)',
                 f"{'?' if self.at_end is None else self.at_end} after the last received"]
        return f'{head} ({", ".join(parts)}; {how}){end}'

    def as_dict(self) -> dict:
        """Return the counts as a dict (JSON, metadata.yaml)."""
        return {'run': self.run, 'method': self.method, 'received': self.received,
                'lost': self.total, 'lost_at_least': self.known, 'at_start': self.at_start,
                'in_gaps': self.in_gaps, 'at_end': self.at_end, 'gaps': self.gaps,
                'duplicates': self.duplicates,
                'first_gaps': [list(g) for g in self.first_gaps], 'end': self.end_reason}


@dataclass
class StreamLoss:
    """The losses of a stream, one :class:`Loss` per simulator run."""

    runs: list[Loss]

    @property
    def received(self) -> int:
        """Count the samples received in all runs."""
        return sum(r.received for r in self.runs)

    @property
    def total(self) -> int | None:
        """Every sample missing in all runs, or None when some run's count is not known."""
        totals = [r.total for r in self.runs]
        return None if any(t is None for t in totals) or not totals else sum(totals)

    @property
    def known(self) -> int:
        """The samples known to be missing in all runs (a lower bound)."""
        return sum(r.known for r in self.runs)

    @property
    def method(self) -> str:
        """Return how the runs were counted (that of the first)."""
        return self.runs[0].method if self.runs else SEQUENCE

    def describe(self) -> str:
        """One line: the whole, then each run when there are several."""
        if not self.runs:
            return 'no samples received: losses cannot be counted'
        if len(self.runs) == 1:
            return self.runs[0].describe()
        total = self.total
        head = (f'{total} lost' if total is not None else
                f"{f'at least {self.known} lost' if self.known else 'no sample missing seen'}"
                ', end unknown')
        return (f'{head} in {len(self.runs)} simulator runs: '
                + '; '.join(f'run {r.run}: {r.describe()}' for r in self.runs))

    def as_dict(self) -> dict:
        """Return the totals and each run's counts (JSON, metadata.yaml)."""
        def whole(name):
            parts = [getattr(r, name) for r in self.runs]
            return None if any(p is None for p in parts) else sum(parts)
        return {'received': self.received, 'lost': self.total, 'lost_at_least': self.known,
                'at_start': whole('at_start'), 'in_gaps': whole('in_gaps'),
                'at_end': whole('at_end'), 'method': self.method,
                'runs': [r.as_dict() for r in self.runs]}


def run_loss(run: Run, last_clock_ns: int | None, clock_known: bool = True,
             ended: bool = True, end_clean: bool = True) -> Loss:
    """Return the loss of one run (:class:`caster_sim.ros.runs.Run`) for its receiver.

    ``last_clock_ns``: the run's last ``/clock`` (None: none seen); ``clock_known``
    False: no ``/clock`` was taken at all. ``ended``: a newer run began after it;
    ``end_clean``: the receiver's record ended cleanly. A run neither ended nor cleanly
    recorded to its end has an unknown end.
    """
    if not ended and not end_clean:
        at_end, why = None, END_OPEN
    else:
        at_end, why = tail(run.last_stamp, run.period, last_clock_ns, clock_known)
    return Loss(SEQUENCE, run.received, run.at_start, run.in_gaps, at_end, run.index,
                run.gaps, run.duplicates, list(run.first_gaps), why)


def losses(samples: RunSplitter, clocks: RunSplitter | None,
           end_clean: bool = True) -> StreamLoss:
    """Return the loss of every run of a sample stream (``clocks``: None, no /clock taken)."""
    paired = pair(samples, clocks) if clocks is not None else {}
    out = []
    for r in samples.runs:
        c = paired.get(r.index)
        out.append(run_loss(r, c.last_stamp if c is not None else None,
                            clocks is not None, samples.ended(r), end_clean))
    return StreamLoss(out)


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


def _stamp_gaps(loss: Loss, st: np.ndarray) -> int | None:
    """Count the gaps of one run's stamps (increasing) into ``loss``; its last period."""
    seg = np.diff(st)
    if not seg.size:
        return None
    k = _NEIGHBOURS
    # candidates first (cheap): longer than 1.5x a neighbour
    left = np.concatenate([[seg[0]], seg[:-1]])
    right = np.concatenate([seg[1:], [seg[-1]]])
    for i in np.flatnonzero((seg > 1.5 * left) | (seg > 1.5 * right)).tolist():
        lo, hi = seg[max(0, i - k):i], seg[i + 1:i + 1 + k]
        ref = max(int(lo.min()) if lo.size else 0, int(hi.min()) if hi.size else 0)
        if ref <= 0 or seg[i] <= 1.5 * ref:
            continue
        n = int(round(seg[i] / ref)) - 1
        loss.in_gaps += n
        loss.gaps += 1
        if len(loss.first_gaps) < MAX_EVENTS:
            loss.first_gaps.append((int(st[i]), n))
    return int(seg[-1])


def count(seq, stamps_ns, pub_ns, clocks=None, end_clean: bool = True) -> StreamLoss:
    """Count a whole recorded stream, per simulator run.

    ``seq``, ``stamps_ns``, ``pub_ns``: the samples in receive order (publication times
    [ns]); ``clocks``: the ``/clock`` messages (sequence numbers, stamps, publication
    times), None when no ``/clock`` was recorded; ``end_clean``: the record ended cleanly.
    By sequence numbers, or by stamps when the stream has none.
    """
    st = np.asarray(stamps_ns, dtype=np.int64)
    split = RunSplitter()
    runs_of = split.feed(seq, st, pub_ns)
    clock_split = None
    if clocks is not None:
        clock_split = RunSplitter(strict=False)
        clock_split.feed(*clocks)
    if not split.no_sequence:
        return losses(split, clock_split, end_clean)
    paired = pair(split, clock_split) if clock_split is not None else {}
    out = []
    for r in split.runs:            # stamps only: gaps from the spacings, start unknown
        loss = Loss(STAMPS, r.received, None, 0, None, r.index, duplicates=r.duplicates)
        sel = st[runs_of == r.index]
        period = _stamp_gaps(loss, sel)
        c = paired.get(r.index)
        if not split.ended(r) and not end_clean:
            loss.end_reason = END_OPEN
        else:
            loss.at_end, loss.end_reason = tail(int(sel[-1]), period,
                                                c.last_stamp if c is not None else None,
                                                clock_split is not None)
        out.append(loss)
    return StreamLoss(out)


def window_missing(seq: np.ndarray, t: np.ndarray, i0: int, i1: int) -> int:
    """Count the samples missing by sequence number from sample ``i0`` to ``i1`` (inclusive).

    ``seq``, ``t``: one run's received samples in stamp order. A hit's window runs from
    the last sample at or before the hit (or the first after it) to the sample of the
    verdict; the detector (its kept samples) and a bag read back count it here.
    """
    if i1 < i0 or i0 < 0:
        return 0
    s = seq[i0:i1 + 1]
    if not s.size or s[0] <= 0:
        return 0
    return int(s[-1] - s[0] + 1 - s.size)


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
