"""The paper's shimmy criterion and the signal measures around it (no ROS in here).

Ioi et al., Sec. IV-B: shimmy occurs when "the lateral vibrations of acceleration continue
for more [than] ten seconds after accepting the pendulum disturbance". Here the vibration
*continues* while its amplitude, half the peak-to-peak lateral acceleration over a sliding
window, stays at or above a threshold. The same :class:`ShimmyCriterion` serves the
offline simulation, the detector node (fed chunk by chunk) and the analysis of
recordings, so they cannot disagree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d

THRESHOLD_MPS2 = 1.0   # amplitude below which the vibration counts as over
DURATION_S = 10.0      # the paper's ten seconds
WINDOW_S = 0.2         # amplitude window: several periods of a 10 to 50 Hz shimmy

IDLE, WATCHING, SHIMMY, DECAYED = 'idle', 'watching', 'shimmy', 'decayed'


def amplitude(a) -> float:
    """Half the peak-to-peak value of ``a`` [same unit]; 0 for no samples."""
    a = np.asarray(a, dtype=float)
    return 0.5 * float(a.max() - a.min()) if a.size else 0.0


def _cycle_starts(t: np.ndarray, x: np.ndarray, hysteresis: float) -> np.ndarray:
    """Return the times of the upward mid-level crossings that begin a period.

    A Schmitt trigger at +-h, h = hysteresis * amplitude, finds one rising edge per
    period: the jumps of the lateral acceleration when the wheel switches from sliding to
    rolling cross the mid level too, but not both trigger levels. The period's start is
    the last upward crossing of the mid level before the edge, interpolated between
    samples (independent of the amplitude, so a growing or decaying sine is timed right).
    """
    x = x - 0.5 * (x.max() + x.min())
    h = hysteresis * 0.5 * (x.max() - x.min())
    if h <= 0.0:
        return np.empty(0)
    low = x < -h
    high = x > h
    # Index of the last "low" sample before each sample (or -1): a rising edge is a
    # sample above +h whose predecessor is not above +h and which follows a low sample.
    idx = np.where(low, np.arange(x.size), -1)
    last_low = np.maximum.accumulate(idx)
    last_high = np.maximum.accumulate(np.where(high, np.arange(x.size), -1))
    prev_high = np.concatenate([[-1], last_high[:-1]])
    i = np.nonzero(high & (last_low > prev_high) & (last_low >= 0))[0]
    last_neg = np.maximum.accumulate(np.where(x < 0.0, np.arange(x.size), -1))
    j = last_neg[i]
    j = j[(j >= 0) & (j + 1 < x.size)]
    return t[j] - x[j] * (t[j + 1] - t[j]) / (x[j + 1] - x[j])


def _cycles(t, a, hysteresis: float):
    """Return (t, a, cycle start times) as float arrays; no start times below 5 samples."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(a, dtype=float)
    if x.size < 5:
        return t, x, np.empty(0)
    return t, x, _cycle_starts(t, x, hysteresis)


def dominant_frequency(t, a, hysteresis: float = 0.5) -> float:
    """Mean frequency [Hz] of the oscillation of ``a`` (nan if fewer than 3 periods).

    Counts periods with a Schmitt trigger at +-hysteresis of the amplitude around the
    mid-range (robust to the jumps and harmonics of the shimmy waveform) and divides by
    the time between the first and last interpolated crossing: far finer than an FFT
    bin of the same record.
    """
    t, x, tc = _cycles(t, a, hysteresis)
    if tc.size < 3:
        return math.nan
    return float((tc.size - 1) / (tc[-1] - tc[0]))


def envelope_rate(t, a, hysteresis: float = 0.5) -> float:
    """Growth (+) or decay (-) rate of the oscillation envelope [1/s].

    Least-squares slope of log(amplitude) per period (periods as in
    :func:`dominant_frequency`); nan if there are fewer than 3 whole periods.
    """
    t, x, tc = _cycles(t, a, hysteresis)
    if tc.size < 4:
        return math.nan
    mid, amp = [], []
    for t0, t1 in zip(tc[:-1], tc[1:]):
        seg = x[(t >= t0) & (t < t1)]
        if seg.size >= 2 and seg.max() > seg.min():
            mid.append(0.5 * (t0 + t1))
            amp.append(0.5 * (seg.max() - seg.min()))
    if len(amp) < 3:
        return math.nan
    return float(np.polyfit(mid, np.log(amp), 1)[0])


@dataclass(frozen=True)
class Verdict:
    """The criterion's answer for one hit.

    t_hit, t_verdict [s]; shimmy: the vibration continued for the whole duration;
    amplitude [m/s^2] and frequency [Hz] over the last window before the verdict.
    """

    t_hit: float
    t_verdict: float
    shimmy: bool
    amplitude: float
    frequency: float


class ShimmyCriterion:
    """Streaming form of the ten-second criterion.

    Feed it samples with :meth:`update` (any chunk size, uniformly sampled at ``dt``)
    and hit times with :meth:`hit`. After a hit it watches, from ``window`` after the
    hit on; the verdict is *decayed* as soon as the amplitude over the last ``window``
    drops below ``threshold``, and *shimmy* once the amplitude has stayed at or above it
    until ``duration`` after the hit. A hit that comes before the verdict of the previous
    one restarts the watch (the previous hit gets no verdict).
    """

    def __init__(self, threshold: float = THRESHOLD_MPS2, duration: float = DURATION_S,
                 window: float = WINDOW_S, dt: float = 1.0e-3, history: float = 1.0):
        for name, value in (('threshold', threshold), ('duration', duration),
                            ('window', window), ('dt', dt), ('history', history)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name}={value!r} must be a finite number > 0')
        if window < dt:
            raise ValueError(f'window={window} s must be at least one sample dt={dt} s')
        self.threshold = float(threshold)
        self.duration = float(duration)
        self.window = float(window)
        self._n_win = max(1, int(round(window / dt)))
        self._half_dt = 0.5 * float(dt)
        self._n_keep = max(self._n_win, int(round(max(history, window) / dt)))
        self._t = np.empty(0)
        self._a = np.empty(0)
        self.state = IDLE
        self.t_hit: float | None = None
        self.amplitude = 0.0   # over the last window, as of the last sample

    def hit(self, t_hit: float) -> None:
        """Start watching the hit at t_hit [s]."""
        self.t_hit = float(t_hit)
        self.state = WATCHING

    @property
    def last_t(self) -> float | None:
        """Return the time of the last sample fed [s], or None."""
        return float(self._t[-1]) if self._t.size else None

    @property
    def frequency(self) -> float:
        """Dominant frequency over the kept history [Hz] (nan if not oscillating)."""
        return dominant_frequency(self._t, self._a)

    def update(self, t, a) -> list[Verdict]:
        """Add samples (arrays of times [s] and lateral accelerations [m/s^2])."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        a = np.atleast_1d(np.asarray(a, dtype=float))
        if t.shape != a.shape:
            raise ValueError(f'{t.size} times but {a.size} accelerations')
        if not t.size:
            return []
        n_old = self._t.size
        t_all = np.concatenate([self._t, t])
        a_all = np.concatenate([self._a, a])
        amp = _window_amplitude(a_all, self._n_win)[n_old:]
        self._t = t_all[-self._n_keep:]
        self._a = a_all[-self._n_keep:]
        self.amplitude = float(amp[-1])
        if self.state != WATCHING:
            return []
        # Half a sample of slack: stamps are sums of floats, and t_hit + 10 s must count as
        # reached at the sample stamped there.
        judged = t >= self.t_hit + self.window - self._half_dt
        low = np.nonzero(judged & (amp < self.threshold))[0]
        done = np.nonzero(judged & (t >= self.t_hit + self.duration - self._half_dt))[0]
        i_low = low[0] if low.size else t.size
        i_done = done[0] if done.size else t.size
        if i_low == t.size and i_done == t.size:
            return []
        i = min(i_low, i_done)
        self.state = DECAYED if i_low <= i_done else SHIMMY
        keep = t_all[: n_old + i + 1][-self._n_keep:], a_all[: n_old + i + 1][-self._n_keep:]
        return [Verdict(self.t_hit, float(t[i]), self.state == SHIMMY, float(amp[i]),
                        dominant_frequency(*keep))]


def _window_amplitude(a: np.ndarray, n: int) -> np.ndarray:
    """Half peak-to-peak over the trailing ``n`` samples (fewer at the start), O(len(a))."""
    padded = np.concatenate([np.full(n - 1, a[0]), a])
    # The filters centre their window; index j covers [j - n//2, j + (n-1)//2], so
    # j = i - (n-1)//2 is the trailing window ending at i.
    j = np.arange(n - 1, padded.size) - (n - 1) // 2
    return 0.5 * (maximum_filter1d(padded, n)[j] - minimum_filter1d(padded, n)[j])


def judge(t, a, t_hit: float, threshold: float = THRESHOLD_MPS2,
          duration: float = DURATION_S, window: float = WINDOW_S) -> Verdict | None:
    """Judge one hit over a whole record (None if the record ends first)."""
    t = np.asarray(t, dtype=float)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0e-3
    crit = ShimmyCriterion(threshold, duration, window, dt)
    crit.update(t[t < t_hit], np.asarray(a)[t < t_hit])
    crit.hit(t_hit)
    verdicts = crit.update(t[t >= t_hit], np.asarray(a)[t >= t_hit])
    return verdicts[0] if verdicts else None
