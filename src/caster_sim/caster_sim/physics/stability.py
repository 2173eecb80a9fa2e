"""Linear stability of straight running: eigenvalues versus speed and the Hopf speed.

About straight running (z = 0, constant roller speed v) the cornering force is below its
saturation and the smooth part of eqs. (1) to (4) linearises to dz/dt = A(v) z, with
z = [y_A, theta, y_A_dot, theta_dot] (docs/model.md, "Linear stability"):

    F_C   = K (y_A_dot - e theta_dot - v theta) / q,    q = sqrt(v^2 + eps_v^2)
    I_C theta_ddot = -r_a K_Ay y_A - r_a mu_R W theta + r_p F_C - c_A theta_dot
    m_C y_A_ddot   = -K_Ay y_A - F_C + m_C r_a theta_ddot

The Coulomb moment mu_theta N_W and the lateral rolling friction are non-smooth at the
equilibrium and are not part of A(v); they only act in the nonlinear simulation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .hopf import linear_rows
from .params import SPEED_MAX_MPS, SPEED_MIN_MPS, CasterParams

_SCAN_POINTS = 240  # geometric speed grid used to bracket the crossings


def linear_matrix(params: CasterParams, v: float) -> np.ndarray:
    """A(v), the 4 x 4 state matrix of straight running at roller speed v [m/s]."""
    ydd, thdd = linear_rows(params.as_dict(), v)
    A = np.zeros((4, 4))
    A[0, 2] = 1.0
    A[1, 3] = 1.0
    A[2] = ydd
    A[3] = thdd
    return A


def eigenvalues(params: CasterParams, speeds) -> np.ndarray:
    """Eigenvalues of A(v) for each speed, (n, 4) complex, sorted by real part (largest first)."""
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    out = np.empty((speeds.size, 4), dtype=complex)
    for i, v in enumerate(speeds):
        lam = np.linalg.eigvals(linear_matrix(params, v))
        out[i] = lam[np.lexsort((-np.abs(lam.imag), -lam.real))]
    return out


def growth_rate(params: CasterParams, v: float) -> float:
    """Largest real part of the eigenvalues at speed v [1/s]: > 0 means unstable."""
    return float(np.linalg.eigvals(linear_matrix(params, v)).real.max())


@dataclass(frozen=True)
class HopfPoint:
    """Where straight running loses stability: speed [m/s], frequency [Hz], eigenvalue."""

    speed: float
    frequency_hz: float
    eigenvalue: complex


def stability_boundaries(params: CasterParams, v_min: float = SPEED_MIN_MPS,
                         v_max: float = SPEED_MAX_MPS,
                         growth=None) -> list[tuple[float, bool]]:
    """Every speed in [v_min, v_max] where the largest real part crosses zero.

    ``growth(v)`` [1/s] replaces :func:`growth_rate` of ``params`` (a closed loop's).
    Returns (speed, becomes_unstable) pairs, increasing in speed.
    """
    if growth is None:
        def growth(v):
            return growth_rate(params, v)
    grid = np.geomspace(v_min, v_max, _SCAN_POINTS)
    g = np.array([growth(v) for v in grid])
    out = []
    for i in np.nonzero(np.sign(g[:-1]) != np.sign(g[1:]))[0]:
        v = brentq(growth, grid[i], grid[i + 1], xtol=1e-10, rtol=1e-12)
        out.append((float(v), bool(g[i + 1] > 0)))
    return out


def critical_speed(params: CasterParams, v_min: float = SPEED_MIN_MPS,
                   v_max: float = SPEED_MAX_MPS) -> HopfPoint | None:
    """Return the lowest speed above which straight running is unstable (Hopf speed).

    None if straight running is stable over the whole range; ``v_min`` itself if it is
    already unstable there.
    """
    if growth_rate(params, v_min) > 0.0:
        v = v_min
    else:
        ups = [s for s, unstable in stability_boundaries(params, v_min, v_max) if unstable]
        if not ups:
            return None
        v = ups[0]
    lam = np.linalg.eigvals(linear_matrix(params, v))
    lead = lam[np.argmax(lam.real + 1e-9 * np.abs(lam.imag))]
    return HopfPoint(speed=v, frequency_hz=abs(lead.imag) / (2.0 * math.pi),
                     eigenvalue=complex(lead))
