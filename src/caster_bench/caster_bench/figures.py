"""Figures in the style of the paper: lateral acceleration against time (Figs. 10 to 12)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')  # files only; no display on a bench machine
import matplotlib.pyplot as plt  # noqa: E402


def save_figure(fig, path, dpi=None, folder=None) -> Path:
    """Lay out ``fig``, write it whole to ``path`` and close it (caster_bench.outputs).

    ``folder`` (an :class:`caster_bench.outputs.OutputFolder`, the folder of ``path``): the
    command's output folder, where its own earlier figure of that name is replaced. Without
    it ``path`` is a new file: an existing one is never overwritten.
    """
    from . import outputs
    if folder is not None:
        return folder.save_figure(fig, Path(path).name, dpi=dpi)
    return outputs.save_figure(fig, path, dpi=dpi)


def plain_log_ticks(axis) -> None:
    """Label a log ``axis`` 0.5, 1, 2, 5 (not 4x10^0, 6x10^-1), the minor ticks bare."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter
    axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f'{v:g}'))
    axis.set_minor_formatter(NullFormatter())


def plot_lateral_acceleration(t, a, path, title: str, t_hit: float | None = None,
                              threshold: float | None = None, note: str = '',
                              t_verdict: float | None = None, folder=None) -> Path:
    """Lateral acceleration at the swivel axis [m/s^2] against time [s], as a PNG.

    With the hit, the ten seconds after it, the threshold and the verdict at ``t_verdict``
    (``note`` says which), each in the legend below the axes (never on the data).
    ``folder``: see :func:`save_figure`.
    """
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=120)
    ax.plot(t, a, lw=0.6, color='tab:blue')
    if t_hit is not None:
        ax.axvline(t_hit, color='tab:red', lw=0.8, ls='--', zorder=1, label='pendulum hit')
        ax.axvspan(t_hit, t_hit + 10.0, color='tab:orange', alpha=0.08, zorder=0,
                   label='ten seconds after the hit')
    if threshold is not None:
        for s in (1, -1):
            ax.axhline(s * threshold, color='gray', lw=0.6, ls=':',
                       label=f'±{threshold:g} m/s² (threshold)' if s > 0 else None)
    if t_verdict is not None:
        ax.axvline(t_verdict, color='k', lw=1.0, ls='-.',
                   label=f'verdict{f" ({note})" if note else ""} at t={t_verdict:.3f} s')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('lateral acceleration [m/s²]')
    ax.set_title(title + (f': {note}' if note and t_verdict is None else ''), fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.2), ncol=4, fontsize=7,
                  frameon=False)
    ax.grid(alpha=0.3)
    return save_figure(fig, path, folder=folder)


def plot_occurrence_speeds(eccentric_lengths_m, critical_mps, series, path,
                           critical_label: str = 'linear critical speed',
                           folder=None) -> Path:
    """Plot the paper's Fig. 13: occurrence speed against eccentric length.

    With the linear critical speed (labelled ``critical_label``); ``series``: (label, speeds
    [m/s] or None, matplotlib format) each.
    """
    e = [1000.0 * x for x in eccentric_lengths_m]
    fig, ax = plt.subplots(figsize=(6, 4.6), dpi=120)
    ax.plot(e, [float('nan') if v is None else v for v in critical_mps], 'k--', marker='_',
            ms=14, mew=1.5, label=critical_label)     # the mark: seen with one case too
    for label, speeds, fmt in series:
        ax.plot(e, [float('nan') if v is None else v for v in speeds], fmt, ms=7,
                mfc='none' if fmt.startswith('s') else None, label=label)
    ax.set_xlabel('eccentric length [mm]')
    ax.set_ylabel('speed [m/s]')
    ax.set_title("Occurrence speed of shimmy (cf. the paper's Fig. 13)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc='upper center', bbox_to_anchor=(0.5, -0.16), frameon=False)
    return save_figure(fig, path, folder=folder)
