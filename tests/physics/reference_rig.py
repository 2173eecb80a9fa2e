"""An independent reference of the swivel pendulum rig, from docs/model.md alone.

Written from "The swivel pendulum rig": eq. (R1) with scipy's solve_ivp (DOP853, tight
tolerances) from one zero of phi_dot to the next (a terminal event), the friction band
deciding at each zero whether the pendulum sticks or swings back; the accelerometer's
position and axes of (R2) (the test differentiates the position numerically). Parameters
are a plain dict (defaults typed in again from the docs).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

G = 9.80665
RIG_DEFAULTS = {'m_P': 0.5, 'l_P': 0.15, 'I_P': 5e-4, 'r_s': 0.05, 'release_angle': 0.35,
                'W': 57.7, 'l_N': 0.015, 'c_A': 0.0139, 'mu_theta': 0.00128}


def free_swing(p: dict, t_release: float, t_end: float):
    """Release the rig at rest at t_release and return (events, sample).

    events is [(t, phi)]; sample(t) -> (phi, phi_dot, phi_ddot), valid for
    t_release <= t <= t_end.
    """
    J = p['I_P'] + p['m_P'] * p['l_P'] ** 2
    Gm = p['m_P'] * G * p['l_P']
    M = p['mu_theta'] * p['W'] * p['l_N']
    t, phi = t_release, p['release_angle']
    pieces = []          # (t0, t1, dense solution or None (at rest), sign, phi at rest)
    events = []
    while t < t_end:
        g = Gm * math.sin(phi)
        if abs(g) <= M:
            pieces.append((t, math.inf, None, 0.0, phi))
            break
        s = -1.0 if g > 0 else 1.0       # moving the way gravity pulls

        def f(_, z, s=s):
            return [z[1], -(Gm * math.sin(z[0]) + p['c_A'] * z[1] + s * M) / J]

        def stop(_, z, s=s):
            return z[1]
        stop.terminal, stop.direction = True, -s
        # leave phi_dot = 0 of the start: the event must not fire there
        sol = solve_ivp(f, (t, t_end + 1.0), [phi, 0.0], method='DOP853', rtol=1e-12,
                        atol=1e-15, events=stop, dense_output=True,
                        first_step=1e-9)
        t1 = sol.t_events[0][0] if sol.t_events[0].size else sol.t[-1]
        pieces.append((t, t1, sol.sol, s, None))
        if not sol.t_events[0].size:
            break
        phi = float(sol.y_events[0][0][0])
        events.append((float(t1), phi))
        t = float(t1)

    def sample(tt: float):
        for t0, t1, sol, s, rest in pieces:
            if t0 <= tt <= t1:
                if sol is None:
                    return rest, 0.0, 0.0
                ph, om = sol(tt)
                return ph, om, -(Gm * math.sin(ph) + p['c_A'] * om + s * M) / J
        raise ValueError(f't={tt} outside the solution')
    return events, sample


def sensor_position(phi: float, r_s: float) -> np.ndarray:
    """Return the accelerometer's position in the rig frame.

    At r_s from the axis along the pendulum, which hangs along -z at phi = 0 and turns about
    +y by phi.
    """
    return r_s * np.array([-math.sin(phi), 0.0, -math.cos(phi)])


def sensor_axes(phi: float) -> np.ndarray:
    """Rows x_s, y_s, z_s of the accelerometer frame in the rig frame (docs/model.md)."""
    s, c = math.sin(phi), math.cos(phi)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
