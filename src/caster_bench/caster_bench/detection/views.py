"""What the detector has of each simulator run: its samples and their interval.

One :class:`RunView` per run of ``/caster/imu`` (caster_sim.ros.runs): the kept samples
(:class:`caster_bench.detection.history.SampleHistory`), the first one this detector
had (``t_fed``: where its view of the run begins), the sample interval and where it
changed; :func:`speed_at` reads a run's roller speed from its ``/caster/state``
samples. Everything here is a function
of the run's samples in stamp order, whatever chunks they came in: the live detector and
the replay of a bag (caster_bench.detection.replay) get the same interval at the same
sample.

The interval: the median of the first N_DT_ESTIMATE spacings, then, at every sample,
the median of the last N_DT_RECENT - 1 spacings; one that differs by more than 5 % is a
new interval from that sample on.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from caster_bench.detection.history import SampleHistory
from caster_sim.ros.runs import STALE_ACK_S, Run

N_DT_ESTIMATE = 20       # samples that give a run's first interval
N_DT_RECENT = 51         # stamps whose spacings tell a changed interval
DT_CHANGE = 0.05         # relative change of the median spacing that is a new interval
HISTORY_S = 1.0          # simulated s fed to a new criterion (the frequency estimate)
# Samples are kept for this many seconds of publication time: any ack that is not stale
# finds the samples from its hit on (at any real-time factor).
KEEP_PUBLISHED_S = STALE_ACK_S + 1.0


class RunView:
    """One run as this detector has it (see the module doc)."""

    def __init__(self, run: Run):
        self.run = run
        self.hist = SampleHistory(KEEP_PUBLISHED_S, HISTORY_S)
        self.t_fed: float | None = None      # the first sample this detector had [s]
        self.pub_fed: float | None = None    # when it was published [s]
        self.t_last: float | None = None     # the last one [s]
        self.dt: float | None = None         # the sample interval [s]
        self.received = 0                    # samples taken into the view
        self._recent = np.empty(0)           # last N_DT_RECENT stamps (the interval)
        self._waiting: list[np.ndarray] = []   # the first samples, until dt is known
        self.hits: list[float] = []          # the hits placed on this run [s]

    @property
    def index(self) -> int:
        """Return the run's number."""
        return self.run.index

    def take(self, t, a, pub, seq) -> list[tuple[np.ndarray, float, bool]]:
        """Take samples (increasing stamps after the last); return them split by interval.

        A list of (rows [t, a, pub, seq] of samples, their interval, whether it is new from
        the first of them on); samples wait while fewer than N_DT_ESTIMATE give no
        interval yet (an empty list). The samples are kept at once.
        """
        rows = np.vstack([t, a, pub, seq]).astype(float)
        if self.t_fed is None:
            self.t_fed, self.pub_fed = float(t[0]), float(pub[0])
        new = False
        if self.dt is None:
            self._waiting.append(rows)
            rows = np.hstack(self._waiting)
            if rows.shape[1] < N_DT_ESTIMATE:
                return []
            self._waiting = []
            self.dt, new = float(np.median(np.diff(rows[0, :N_DT_ESTIMATE]))), True
        out = []
        pos = 0
        while pos < rows.shape[1]:
            k, dt = self._change(rows[0], pos)
            end = rows.shape[1] if k is None else k
            if end > pos:
                self._accept(rows[:, pos:end])
                out.append((rows[:, pos:end], self.dt, new))
            if k is None:
                break
            self.dt, new = dt, True
            pos = k
        return out

    def _accept(self, rows: np.ndarray) -> None:
        t = rows[0]
        self._recent = np.concatenate([self._recent, t])[-N_DT_RECENT:]
        self.hist.append(t, rows[1], rows[2], rows[3])
        self.received += t.size
        self.t_last = float(t[-1])

    def _change(self, t: np.ndarray, pos: int) -> tuple[int | None, float]:
        """Return the first sample at or after ``pos`` whose recent median spacing is new."""
        stamps = np.concatenate([self._recent, t[pos:]])
        n_before = self._recent.size
        if stamps.size < N_DT_RECENT:
            return None, self.dt
        med = np.median(sliding_window_view(np.diff(stamps), N_DT_RECENT - 1), axis=1)
        # row j ends at stamps[j + N_DT_RECENT - 1]
        ends = np.arange(med.size) + N_DT_RECENT - 1
        new = ends >= n_before
        bad = np.flatnonzero(new & (np.abs(med - self.dt) > DT_CHANGE * self.dt))
        if not bad.size:
            return None, self.dt
        return pos + int(ends[bad[0]] - n_before), float(med[bad[0]])


def speed_at(states: SampleHistory | None, t: float) -> tuple[bool, float]:
    """Return (known yet, roller speed [m/s]) of a run at ``t`` [s] from its /caster/state.

    The speed at ``t`` is that of the last state at or before ``t``, known once the state
    after it came: the very next one published (its number follows), so that none between
    was lost. A state after ``t`` with none kept at or before it, or one after a gap in the
    numbers: known, nan (the speed at ``t`` cannot be told). No state at or after ``t``
    yet: not known yet. ``states``: (stamp, roller speed [m/s]) samples; None: none.
    """
    if states is None or not len(states) or states.t[-1] < t:
        return False, math.nan
    ts = states.t
    i = int(np.searchsorted(ts, t, side='right'))
    if i == 0:
        return True, math.nan
    if ts[i - 1] == t:
        return True, float(states.a[i - 1])
    seq = states.seq
    if seq[i - 1] > 0 and seq[i] != seq[i - 1] + 1:
        return True, math.nan
    return True, float(states.a[i - 1])
