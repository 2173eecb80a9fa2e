"""The Imu samples a detector keeps: stamps, accelerations and when they were published.

A simulator's acknowledgement of a hit can reach the detector after samples that follow
the hit (a reliable writer repairs a lost message on its next heartbeat, and a reader
matched late gets the transient-local history seconds after it was sent). To judge such
a hit the detector needs the samples from the hit on, and to tell which stream the hit
belongs to it needs the time each sample was published (its DDS ``source_timestamp``,
from the same simulator's clock as the acknowledgement's). :class:`SampleHistory` keeps
them for a span of publication time, appended in O(1) amortized, with their sequence
numbers (the samples missing in a hit's window are counted from them).
"""

from __future__ import annotations

import numpy as np


class SampleHistory:
    """Samples [stamp s, value, publication time s, sequence number], oldest first.

    The value is the lateral acceleration [m/s^2] of an Imu sample (or the roller speed
    [m/s] of a /caster/state). Keeps what was published within the last
    ``keep_published_s`` seconds before the newest sample, and at least the last
    ``keep_stamped_s`` simulated seconds.
    """

    def __init__(self, keep_published_s: float, keep_stamped_s: float):
        self.keep_published_s = float(keep_published_s)
        self.keep_stamped_s = float(keep_stamped_s)
        self._buf = np.empty((4, 1024))
        self._lo = self._hi = 0

    def __len__(self) -> int:
        return self._hi - self._lo

    @property
    def t(self) -> np.ndarray:
        """Stamps [s] (a view: valid until the next append)."""
        return self._buf[0, self._lo:self._hi]

    @property
    def a(self) -> np.ndarray:
        """Lateral accelerations [m/s^2] (a view)."""
        return self._buf[1, self._lo:self._hi]

    @property
    def published(self) -> np.ndarray:
        """Publication times [s] on the simulator's clock (a view)."""
        return self._buf[2, self._lo:self._hi]

    @property
    def seq(self) -> np.ndarray:
        """Publication sequence numbers (a view; exact below 2**53)."""
        return self._buf[3, self._lo:self._hi]

    def clear(self) -> None:
        """Forget every sample (a new stream)."""
        self._lo = self._hi = 0

    def append(self, t: np.ndarray, a: np.ndarray, published: np.ndarray,
               seq: np.ndarray) -> None:
        """Add samples (increasing stamps, after the kept ones), then drop the expired."""
        n = t.size
        if self._hi + n > self._buf.shape[1]:
            live = self._buf[:, self._lo:self._hi]
            size = self._buf.shape[1]
            while live.shape[1] + n > size // 2:     # room to append again before a move
                size *= 2
            buf = np.empty((4, size)) if size != self._buf.shape[1] else self._buf
            buf[:, :live.shape[1]] = live
            self._buf, self._lo, self._hi = buf, 0, live.shape[1]
        self._buf[0, self._hi:self._hi + n] = t
        self._buf[1, self._hi:self._hi + n] = a
        self._buf[2, self._hi:self._hi + n] = published
        self._buf[3, self._hi:self._hi + n] = seq
        self._hi += n
        self._expire()

    def _expire(self) -> None:
        t, pub = self.t, self.published
        # the first sample still inside either span (both arrays increase)
        i = min(int(np.searchsorted(pub, pub[-1] - self.keep_published_s)),
                int(np.searchsorted(t, t[-1] - self.keep_stamped_s)))
        self._lo += i

    def published_at(self, t_s: float) -> float | None:
        """When the first sample stamped at or after ``t_s`` was published (None: none)."""
        i = int(np.searchsorted(self.t, t_s))
        return float(self.published[i]) if i < len(self) else None
