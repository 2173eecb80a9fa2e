"""The linear critical speed, written here from the equations (not the code under test).

A(v) from docs/model.md "Linear stability" (z = [y_A, theta, y_A_dot, theta_dot]):
F_C = K (y_A_dot - e theta_dot - v theta) / sqrt(v^2 + eps_v^2), I_C theta_ddot =
-r_a K_Ay y_A - r_a mu_R W theta + r_p F_C - c_A theta_dot, m_C y_A_ddot = -K_Ay y_A - F_C +
m_C r_a theta_ddot. Stability by Routh-Hurwitz on the characteristic polynomial, whose
coefficients come from the principal minors of A (many designs at once); the critical
speed is the lowest speed where it is lost (a geometric scan, then bisection).
"""

from __future__ import annotations

import itertools

import numpy as np

NAMES = ('m_C', 'I_C', 'r_a', 'eccentric_length', 'W', 'K_Ay', 'c_A', 'mu_R', 'K', 'eps_v')


def a_matrix(p: dict, v) -> np.ndarray:
    """A(v) of every design in ``p`` (arrays of n; v a float or n speeds), (n, 4, 4)."""
    m, I, r_a, e = p['m_C'], p['I_C'], p['r_a'], p['eccentric_length']
    r_p = e - r_a
    k = p['K'] / np.sqrt(v * v + p['eps_v'] ** 2)
    n = np.broadcast(*p.values()).shape[0]
    A = np.zeros((n, 4, 4))
    A[:, 0, 2] = A[:, 1, 3] = 1.0
    th = [(-r_a * p['K_Ay']) / I, (-r_a * p['mu_R'] * p['W'] - r_p * k * v) / I,
          (r_p * k) / I, (-r_p * k * e - p['c_A']) / I]
    y = [-p['K_Ay'] / m, k * v / m, -k / m, k * e / m]
    for j in range(4):
        A[:, 3, j] = th[j]
        A[:, 2, j] = y[j] + r_a * th[j]
    return A


def _minors(A: np.ndarray, size: int) -> np.ndarray:
    out = 0.0
    for idx in itertools.combinations(range(4), size):
        out = out + np.linalg.det(A[:, idx][:, :, idx])
    return out


def stable(p: dict, v) -> np.ndarray:
    """Routh-Hurwitz of lambda^4 + c1 lambda^3 + c2 lambda^2 + c3 lambda + c4 from A's minors."""
    A = a_matrix(p, v)
    c1, c2, c3, c4 = -np.trace(A, axis1=1, axis2=2), _minors(A, 2), -_minors(A, 3), \
        np.linalg.det(A)
    return (c1 > 0) & (c3 > 0) & (c4 > 0) & (c1 * c2 * c3 - c3 * c3 - c1 * c1 * c4 > 0)


def critical_speeds(p: dict, v_min: float = 0.05, v_max: float = 15.0,
                    scan: int = 200, steps: int = 50) -> np.ndarray:
    """Return the lowest speed above which each design is unstable (inf: none to v_max)."""
    p = {k: np.atleast_1d(np.asarray(p[k], dtype=float)) for k in NAMES}
    n = np.broadcast(*p.values()).shape[0]
    p = {k: np.broadcast_to(a, (n,)) for k, a in p.items()}
    grid = np.geomspace(v_min, v_max, scan)
    first = np.full(n, -1)
    for i, v in enumerate(grid):
        bad = ~stable(p, v) & (first < 0)
        first[bad] = i
    out = np.full(n, np.inf)
    out[first == 0] = v_min
    inner = np.nonzero(first > 0)[0]
    lo, hi = grid[first[inner] - 1], grid[first[inner]]
    sub = {k: a[inner] for k, a in p.items()}
    for _ in range(steps):
        mid = np.sqrt(lo * hi)
        ok = stable(sub, mid)          # each design at its own speed
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    out[inner] = hi
    return out
