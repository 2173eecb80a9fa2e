"""The plots of ``design --safe-speed`` and ``design --vary`` under uncertainty (``--plot``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caster_sim.physics import hopf

_LABELS = {'linear': 'linear stability', 'hit': "paper's criterion (20 N hit, 10 s)",
           'persistent': 'persistence (no stable limit cycle)'}
_COLORS = {'linear': 'tab:blue', 'hit': 'tab:red', 'persistent': 'tab:purple'}


def _linear_cdf(unc, speeds):
    """Return the sorted Hopf speeds (exact: of 2001 stratified quantiles) and their CDF."""
    if speeds is None:
        u = (np.arange(2001) + 0.5) / 2001
        speeds = hopf.critical_speeds(unc.design.arrays(
            **{unc.single.name: unc.single.ppf(u)}))
    v = np.sort(np.where(np.isnan(speeds), np.inf, speeds))
    return v, np.arange(1, v.size + 1) / v.size


def plot_safe_speed(unc, answers: dict, nominal: dict, speeds, folder) -> Path:
    """Draw the distribution of the Hopf speed and each safe speed at P; return the path.

    ``folder``: the :class:`caster_bench.outputs.OutputFolder` of ``--plot``.
    """
    from ..figures import plt, save_figure
    P = unc.confidence
    fig, ax = plt.subplots(figsize=(6.6, 4.4), dpi=110)
    v, F = _linear_cdf(unc, speeds)
    finite = np.isfinite(v)
    ax.step(v[finite], F[finite], where='post', color='tab:blue', lw=1.4,
            label='probability that the Hopf speed is at most the speed')
    ax.axhline(1.0 - P, color='k', lw=0.8, ls='--', label=f'1 - P = {1 - P:g}')
    for key, a in answers.items():
        if a.speed is None:
            continue
        ax.axvline(a.speed, color=_COLORS[key], lw=1.6,
                   label=f'{_LABELS[key]}: {a.speed:.4g} m/s at P = {P:g}')
        if a.interval is not None and None not in a.interval:
            ax.axvspan(*a.interval, color=_COLORS[key], alpha=0.15)
    vc = nominal.get('safe_speed_linear_mps')
    if vc is not None:
        ax.axvline(vc, color='0.4', lw=1.0, ls=':', label=f'nominal critical speed {vc:.4g} m/s')
    lo = min([x for x in [v[finite].min() if finite.any() else None]
              + [a.speed for a in answers.values()] if x is not None] or [0.05])
    hi = max([x for x in [v[finite].max() if finite.any() else None, vc]
              + [a.speed for a in answers.values()] if x is not None] or [15.0])
    ax.set_xlim(0.95 * lo, 1.05 * hi)
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel('roller speed [m/s]')
    ax.set_ylabel('probability of linear instability up to the speed')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='lower right', framealpha=0.9)
    ax.set_title(f'safe speed with probability {P:g}: {", ".join(unc.names)} uncertain '
                 '(shaded: 95 % sampling interval)', fontsize=9)
    return save_figure(fig, folder.path / 'design_safe_speed_uncertain.png', folder=folder)


def plot_vary(name: str, unit: str, span, V: float, unc, answers: dict, nominal: dict,
              folder) -> Path:
    """Draw the probability of being safe up to V over ``name``; return the path.

    ``folder``: the :class:`caster_bench.outputs.OutputFolder` of ``--plot``.
    """
    from ..figures import plt, save_figure
    P = unc.confidence
    fig, ax = plt.subplots(figsize=(6.6, 4.4), dpi=110)
    for k, (key, a) in enumerate(answers.items()):
        if a.grid is None:
            continue
        x, p, lo, hi = a.grid
        how = 'exact' if a.samples is None else f'{a.samples} samples'
        style = '-' if key == 'linear' else 'o-'
        ax.plot(x, p, style, color=_COLORS[key], lw=1.3, ms=3,
                label=f'{_LABELS[key]} ({how})')
        if a.samples is not None:
            ax.fill_between(x, lo, hi, color=_COLORS[key], alpha=0.15, lw=0)
        for j, (a0, b0) in enumerate(a.safe):
            ax.plot([a0, b0], [0.02 + 0.03 * k] * 2, color=_COLORS[key], lw=5,
                    solid_capstyle='butt', alpha=0.8,
                    label=f'safe with probability >= {P:g}: {key}' if j == 0 else None)
    ax.axhline(P, color='k', lw=0.8, ls='--', label=f'P = {P:g}')
    ax.set_xlim(*span)
    ax.set_ylim(0.0, 1.02)
    ax.set_xlabel(f'{name} [{unit}]')
    ax.set_ylabel(f'probability of being safe up to {V:g} m/s')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='best', framealpha=0.9)
    ax.set_title(f'values of {name} safe up to {V:g} m/s with probability {P:g} (bars; '
                 f'shaded: 95 % interval), {", ".join(unc.names)} uncertain', fontsize=8)
    return save_figure(fig, folder.path / 'design_vary_uncertain.png', folder=folder)
