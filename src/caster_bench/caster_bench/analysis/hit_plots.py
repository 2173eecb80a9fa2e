"""Plots of recorded hits: lateral acceleration against time, and the spectra.

Like Figs. 10 to 12 of the paper, one figure per hit, and the amplitude spectra of the
responses.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from .hits import HitAnalysis, Recording, response


def _verdict_text(h: HitAnalysis) -> str:
    def word(v):
        return 'n/a' if v is None else ('shimmy' if v else 'no shimmy')
    s = f'detector: {word(h.detector_shimmy)}, recomputed: {word(h.recomputed_shimmy)}'
    if h.agree is False:
        s += '  (DISAGREE)'
    return s


def plot_names(folder) -> list[str]:
    """Return the names plot_hits may write that exist in ``folder`` (and spectrum.png)."""
    return ['spectrum.png'] + sorted(p.name for p in Path(folder).glob('hit_*.png')
                                     if re.fullmatch(r'hit_\d{2,}\.png', p.name))


def _mark_verdict(ax, h: HitAnalysis) -> None:
    """Draw the end of the ten seconds and the verdict, told apart where they coincide."""
    verdict = (None if h.recomputed_verdict_time_s is None
               else h.recomputed_verdict_time_s - h.t_hit_s)
    if verdict is not None and abs(verdict - h.duration_s) < 1e-6:     # shimmy: the same
        ax.axvline(h.duration_s, color='tab:red', ls='--', lw=1.2,
                   label=f'{h.duration_s:g} s after the hit: the verdict (shimmy)')
        return
    ax.axvline(h.duration_s, color='tab:red', ls='--', lw=1.0,
               label=f'{h.duration_s:g} s after the hit')
    if verdict is not None:
        ax.axvline(verdict, color='k', ls='-.', lw=1.0,
                   label=f'verdict (decayed) at {verdict:.3f} s')


def plot_hits(rec: Recording, hits: list[HitAnalysis], folder) -> list[str]:
    """Write ``hit_NN.png`` per hit and ``spectrum.png``; returns the paths.

    ``folder``: the :class:`caster_bench.outputs.OutputFolder` of ``--plot`` (an earlier
    analysis's plots there are replaced, no other file).
    """
    # matplotlib (slow to import) only when plotting; ..figures selects the Agg backend
    from ..figures import plt, save_figure

    out_dir = folder.path
    paths = []
    for h in hits:
        t, a = response(rec, h)
        fig, (ax, zoom) = plt.subplots(2, 1, figsize=(8, 5.6),
                                       gridspec_kw={'height_ratios': [3, 2]})
        ax.plot(t, a, lw=0.5, color='tab:blue', label='lateral acceleration')
        ax.axvline(0.0, color='tab:green', lw=0.8, zorder=1, label='the hit')   # under it
        ax.axhline(h.threshold_mps2, color='gray', ls=':', lw=0.8)
        ax.axhline(-h.threshold_mps2, color='gray', ls=':', lw=0.8,
                   label=f'±{h.threshold_mps2:g} m/s² (threshold)')
        _mark_verdict(ax, h)
        speed = 'n/a' if h.roller_speed_mps is None else f'{h.roller_speed_mps:.2f} m/s'
        freq = 'n/a' if not math.isfinite(h.frequency_hz) else f'{h.frequency_hz:.1f} Hz'
        fig.suptitle(f'hit {h.index} at t={h.t_hit_s:.3f} s, roller {speed}, {freq}\n'
                     + _verdict_text(h), fontsize=9)
        ax.set_xlabel('time after the hit [s]')
        ax.set_ylabel('lateral acceleration [m/s²]')
        ax.grid(True, lw=0.3)
        # above the axes, never on the data
        ax.legend(fontsize=7, loc='lower left', bbox_to_anchor=(0.0, 1.0), ncol=3,
                  frameon=False, borderaxespad=0.2)
        sel = t <= 0.5
        zoom.plot(t[sel], a[sel], lw=0.8, color='tab:blue', marker='.', ms=1.5)
        zoom.set_xlabel('time after the hit [s] (first 0.5 s)')
        zoom.set_ylabel('[m/s²]')
        zoom.grid(True, lw=0.3)
        paths.append(str(save_figure(fig, out_dir / f'hit_{h.index:02d}.png', dpi=110,
                                     folder=folder)))

    fig, ax = plt.subplots(figsize=(8, 3.6))
    for h in hits:
        t, a = response(rec, h, before=0.0)
        sel = t >= h.pulse_duration_s
        t, a = t[sel], a[sel]
        if t.size < 16:
            continue
        dt = float(np.median(np.diff(t)))
        x = (a - a.mean()) * np.hanning(a.size)
        spec = 2.0 * np.abs(np.fft.rfft(x)) / np.sum(np.hanning(a.size))
        f = np.fft.rfftfreq(a.size, dt)
        ax.semilogy(f, np.maximum(spec, 1e-9), lw=0.8,
                    label=f'hit {h.index} (t={h.t_hit_s:.2f} s)')
    ax.set_xlim(0, 100)
    ax.set_xlabel('frequency [Hz]')
    ax.set_ylabel('amplitude [m/s²]')
    ax.set_title("lateral acceleration spectrum of each hit's response (Hann window)",
                 fontsize=9)
    ax.grid(True, which='major', lw=0.3)
    ax.grid(True, which='minor', lw=0.2, alpha=0.3)
    if hits:
        ax.legend(fontsize=7)
    paths.append(str(save_figure(fig, out_dir / 'spectrum.png', dpi=110, folder=folder)))
    return paths
