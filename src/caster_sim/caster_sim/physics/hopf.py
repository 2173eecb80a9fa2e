"""The Hopf crossing of straight running in closed form, for many designs at once.

The linearised caster (docs/model.md, "Linear stability") is ``z_ddot = P z + D z_dot`` with
``z = [y_A, theta]``; its characteristic polynomial is

    det(s^2 I - s D - P) = s^4 + c1 s^3 + c2 s^2 + c3 s + c4
    c1 = -(D_yy + D_tt)                      c2 = D_yy D_tt - D_yt D_ty - P_yy - P_tt
    c3 = D_yy P_tt + P_yy D_tt - D_yt P_ty - P_yt D_ty      c4 = P_yy P_tt - P_yt P_ty

(y = y_A row/column, t = theta). By Routh-Hurwitz straight running is stable iff c1, c3,
c4 > 0 and ``delta = c1 c2 c3 - c3^2 - c1^2 c4 > 0``; a pair of eigenvalues crosses the
imaginary axis (Hopf) where delta = 0, at the frequency ``omega^2 = c3 / c1``. Every
function takes the parameters as a mapping of names (those of
:data:`caster_sim.physics.params.SPECS`) to floats or numpy arrays that broadcast, so a whole
map of designs is one array expression: no eigenvalue solver, no Python loop per design.

``critical_speeds`` scans speed like :func:`caster_sim.physics.stability.critical_speed`
(same geometric grid) and bisects the first stable-to-unstable bracket; ``continue_speeds``
follows the crossing from a neighbouring design by Newton's method on delta (continuation),
with a guard that falls back to the scan where a lower crossing may have appeared.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from .params import SPEED_MAX_MPS, SPEED_MIN_MPS

SCAN_POINTS = 240      # as stability.critical_speed: the same brackets, the same crossing
_BISECT_STEPS = 48     # a 2.5 % bracket halved 48 times: below 1e-15 relative
_NEWTON_STEPS = 12
_NEWTON_RTOL = 1e-13
_GUARD_POINTS = 12     # speeds below a continued crossing checked for a lower one


def linear_rows(p: Mapping, v):
    """Rows of the linearised accelerations, eqs. (1)-(4) about straight running.

    Returns ``(ydd, thdd)``, each the 4 coefficients of y_A_ddot [m/s^2] and theta_ddot
    [rad/s^2] on ``[y_A, theta, y_A_dot, theta_dot]``. ``p`` maps parameter names to floats
    or arrays, ``v`` is the roller speed [m/s] (float or array). docs/model.md:
    F_C = K (y_A_dot - e theta_dot - v theta) / q with q = sqrt(v^2 + eps_v^2).
    """
    m, I, r_a, e = p['m_C'], p['I_C'], p['r_a'], p['eccentric_length']
    r_p = e - r_a
    k = p['K'] / np.sqrt(v * v + p['eps_v'] ** 2)
    # x rolling friction -mu_R W sgn(x_C_dot) makes F_ax = mu_R W at equilibrium.
    pull = p['mu_R'] * p['W'] * np.tanh(v / p['eps_v'])
    fc = (0.0 * k, -k * v, k, -k * e)        # F_C on [y_A, theta, y_A_dot, theta_dot]
    own = (-r_a * p['K_Ay'], -r_a * pull, 0.0, -p['c_A'])
    thdd = tuple((a + r_p * f) / I for a, f in zip(own, fc))
    ydd = tuple((a - f) / m + r_a * t
                for a, f, t in zip((-p['K_Ay'], 0.0, 0.0, 0.0), fc, thdd))
    return ydd, thdd


def char_poly(p: Mapping, v):
    """(c1, c2, c3, c4) of the monic characteristic polynomial at speed v (module doc)."""
    (Pyy, Pyt, Dyy, Dyt), (Pty, Ptt, Dty, Dtt) = linear_rows(p, v)
    c1 = -(Dyy + Dtt)
    c2 = Dyy * Dtt - Dyt * Dty - Pyy - Ptt
    c3 = Dyy * Ptt + Pyy * Dtt - Dyt * Pty - Pyt * Dty
    c4 = Pyy * Ptt - Pyt * Pty
    return c1, c2, c3, c4


def hurwitz(p: Mapping, v):
    """Return (stable, delta): Routh-Hurwitz stability of straight running at v.

    delta [1/s^6] is zero at the Hopf crossing (module doc).
    """
    c1, c2, c3, c4 = char_poly(p, v)
    delta = c1 * c2 * c3 - c3 * c3 - c1 * c1 * c4
    return (c1 > 0) & (c3 > 0) & (c4 > 0) & (delta > 0), delta


def _stable(p, v):
    return hurwitz(p, v)[0]


def _broadcast(p: Mapping) -> tuple[dict, tuple]:
    arrays = {k: np.asarray(x, dtype=float) for k, x in p.items()}
    shape = np.broadcast_shapes(*(a.shape for a in arrays.values()))
    return {k: np.broadcast_to(a, shape).ravel() for k, a in arrays.items()}, shape


def _take(p: dict, idx) -> dict:
    return {k: a[idx] for k, a in p.items()}


def _bisect(p: dict, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Bisect for the stable-to-unstable switch in [lo, hi] (lo stable, hi not)."""
    for _ in range(_BISECT_STEPS):
        mid = np.sqrt(lo * hi)
        s = _stable(p, mid)
        lo, hi = np.where(s, mid, lo), np.where(s, hi, mid)
    return hi


def _scan(p: dict, v_min: float, v_max: float) -> np.ndarray:
    """Critical speed per design of a flat parameter dict (nan: stable up to v_max)."""
    grid = np.geomspace(v_min, v_max, SCAN_POINTS)
    n = len(next(iter(p.values())))
    out = np.full(n, np.nan)
    stable = _stable({k: a[:, None] for k, a in p.items()}, grid[None, :])
    bad = ~stable
    first = np.where(bad.any(axis=1), bad.argmax(axis=1), -1)
    out[first == 0] = v_min
    inner = first > 0
    if inner.any():
        j = first[inner]
        out[inner] = _bisect(_take(p, inner), grid[j - 1], grid[j])
    return out


def critical_speeds(p: Mapping, v_min: float = SPEED_MIN_MPS,
                    v_max: float = SPEED_MAX_MPS) -> np.ndarray:
    """Return the linear critical (Hopf) speed [m/s] of every design in ``p`` (broadcast).

    The lowest speed in [v_min, v_max] above which straight running is unstable: v_min if it
    is unstable there already, nan if it is stable over the whole range. Same scan as
    :func:`caster_sim.physics.stability.critical_speed`, so the same crossing is found.
    """
    flat, shape = _broadcast(p)
    return _scan(flat, v_min, v_max).reshape(shape)


def stable_up_to(p: Mapping, v_top: float, v_min: float = SPEED_MIN_MPS,
                 v_max: float = SPEED_MAX_MPS) -> np.ndarray:
    """Tell whether straight running is stable at every speed up to ``v_top``.

    By the scan of :func:`critical_speeds` (its grid speeds up to v_top, and v_top
    itself): the same verdict as ``critical_speeds(p) > v_top`` (or nan), without locating
    the crossing.
    """
    flat, shape = _broadcast(p)
    grid = np.geomspace(v_min, v_max, SCAN_POINTS)
    speeds = np.append(grid[grid < v_top], v_top)
    ok = _stable({k: a[:, None] for k, a in flat.items()}, speeds[None, :]).all(axis=1)
    return ok.reshape(shape)


def _delta(p, v):
    return hurwitz(p, v)[1]


def _newton(p: dict, v0: np.ndarray, v_min: float, v_max: float):
    """Newton on delta(v) = 0 from v0, per design; (v, converged)."""
    v = v0.copy()
    ok = np.ones(v.shape, dtype=bool)
    for _ in range(_NEWTON_STEPS):
        # a forward difference: the slope only sets the rate of convergence, not the root
        h = 1e-7 * v
        d0 = _delta(p, v)
        slope = (_delta(p, v + h) - d0) / h
        with np.errstate(divide='ignore', invalid='ignore'):
            step = d0 / slope
        v_new = v - step
        ok &= np.isfinite(v_new) & (v_new >= v_min) & (v_new <= v_max)
        v = np.where(ok, v_new, v)
        if np.all(~ok | (np.abs(step) <= _NEWTON_RTOL * v)):
            break
    else:
        ok &= np.abs(step) <= 1e3 * _NEWTON_RTOL * v
    return v, ok


def _ladder_stable(p: dict, lo, hi, n: int) -> np.ndarray:
    """Tell whether each design is stable at n geometric speeds from lo to hi."""
    ratio = np.asarray(hi / lo, dtype=float).reshape(-1, 1)
    ladder = lo * ratio ** np.linspace(0.0, 1.0, n)[None, :]
    return _stable({k: a[:, None] for k, a in p.items()}, ladder).all(axis=1)


def continue_speeds(p: Mapping, v_guess, v_min: float = SPEED_MIN_MPS,
                    v_max: float = SPEED_MAX_MPS) -> tuple[np.ndarray, np.ndarray]:
    """Critical speeds continued from neighbouring designs' ``v_guess`` (nan: none there).

    Newton's method on delta from the guess; a solution is kept if straight running is
    stable just below it and unstable just above, and stable at _GUARD_POINTS speeds from
    v_min up to it (no lower crossing). A nan guess is kept as nan if straight running is
    stable at 2 _GUARD_POINTS speeds from v_min to v_max. Everything else goes to the full
    scan of :func:`critical_speeds`. Returns the speeds and the mask of scanned designs.
    """
    flat, shape = _broadcast(p)
    guess = np.broadcast_to(np.asarray(v_guess, dtype=float), shape).ravel()
    out = np.full(guess.shape, np.nan)
    scan = guess <= v_min
    none = ~np.isfinite(guess)
    if none.any():
        idx = np.nonzero(none)[0]
        scan[idx[~_ladder_stable(_take(flat, idx), v_min, v_max, 2 * _GUARD_POINTS)]] = True
    idx = np.nonzero(~scan & ~none)[0]
    if idx.size:
        sub = _take(flat, idx)
        v, ok = _newton(sub, guess[idx], v_min, v_max)
        ok &= _stable(sub, v * (1 - 1e-9)) & ~_stable(sub, v * (1 + 1e-9))
        ok &= _ladder_stable(sub, v_min, v * 0.99, _GUARD_POINTS)
        out[idx[ok]] = v[ok]
        scan[idx[~ok]] = True
    if scan.any():
        out[scan] = _scan(_take(flat, scan), v_min, v_max)
    return out.reshape(shape), scan.reshape(shape)


def _refine_guess(coarse: np.ndarray, fine_shape: tuple[int, int]) -> np.ndarray:
    """Carry a coarse grid's speeds to the grid of half its spacing.

    Fine point (i, j) sits between coarse points (i // 2 .. (i + 1) // 2, j // 2 ..
    (j + 1) // 2); its guess is the mean of those known (nan where none is).
    """
    rows = [np.arange(n) // 2 for n in fine_shape]
    ups = [np.minimum((np.arange(n) + 1) // 2, m - 1) for n, m in zip(fine_shape,
                                                                      coarse.shape)]
    corners = np.stack([coarse[np.ix_(r, c)] for r in (rows[0], ups[0])
                        for c in (rows[1], ups[1])])
    known = np.isfinite(corners)
    total = np.where(known, corners, 0.0).sum(axis=0)
    count = known.sum(axis=0)
    with np.errstate(invalid='ignore', divide='ignore'):
        return np.where(count > 0, total / count, np.nan)


def critical_speed_map(p: Mapping, coarse_stride: int = 16) -> tuple[np.ndarray, dict]:
    """Critical speed [m/s] of a 2-D grid of designs (``p``'s arrays broadcast to 2-D).

    Continuation over the two parameters, coarse to fine: the crossing is scanned on every
    ``coarse_stride``-th design of both axes, then the grid is halved again and again, each
    level's designs predicted from the level before (:func:`_refine_guess`) and corrected by
    Newton on delta (:func:`continue_speeds`, whose guard falls back to the scan). Returns the
    speeds (nan: stable up to the highest speed) and counts of the work done.
    """
    flat, shape = _broadcast(p)
    if len(shape) != 2:
        raise ValueError(f'critical_speed_map needs a 2-D grid of designs, got shape {shape}')
    grid = {k: a.reshape(shape) for k, a in flat.items()}
    stride = max(1, int(coarse_stride))
    v = critical_speeds({k: a[::stride, ::stride] for k, a in grid.items()})
    stats = {'scanned': int(v.size), 'continued': 0}
    while stride > 1:
        half = stride // 2
        sub = {k: a[::half, ::half] for k, a in grid.items()}
        guess = _refine_guess(v, sub['m_C'].shape)
        known = np.zeros(guess.shape, dtype=bool)
        known[::2, ::2] = True
        v_new = np.where(known, guess, np.nan)
        todo = ~known
        vals, scanned = continue_speeds({k: a[todo] for k, a in sub.items()}, guess[todo])
        v_new[todo] = vals
        stats['scanned'] += int(scanned.sum())
        stats['continued'] += int((~scanned).sum())
        v, stride = v_new, half
    return v, stats


def frequencies(p: Mapping, v) -> np.ndarray:
    """Frequency [Hz] of the pair crossing at speed v: omega^2 = c3 / c1 (nan where v is)."""
    c1, _, c3, _ = char_poly(p, np.asarray(v, dtype=float))
    with np.errstate(invalid='ignore', divide='ignore'):
        return np.sqrt(c3 / c1) / (2.0 * math.pi)
