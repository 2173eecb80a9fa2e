"""An independent reference implementation of the caster model, for the correctness tests.

Written from ``docs/model.md`` (and the paper, Ioi et al., eqs. (1) to (4)) alone, without
looking at ``caster_sim.physics.model`` or ``integrator``: a plain-Python right-hand side
for :func:`scipy.integrate.solve_ivp`, an independent hand-derived linearisation, and the
critical speed found from it. Slow on purpose: clarity over speed. The equations are
integrated one smooth branch at a time (rolling or sliding, slipping or sticking) by
:func:`caster_sim.physics.switched_ivp.solve_switched`, plain scipy that knows nothing of
the equations and is shared with the benchmark's scipy solution of the compiled model.

State ``z = [y_A, theta, y_A_dot, theta_dot]`` (docs/model.md, "Degrees of freedom").
Parameters are a plain dict with the paper's values (Tables I to III, typed in here again,
not taken from ``caster_sim.physics.params``; ``test_params.py`` checks that the two agree).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.optimize import brentq

from caster_sim.physics import switched_ivp as sw
from caster_sim.physics.switched_ivp import ROLL, SLIDE_NEG, SLIDE_POS, SLIP_NEG, SLIP_POS, STICK

# Table II of the paper: case -> (eccentric length r_a + r_p [m], r_a [m], I_C [kg m^2]).
PAPER_TABLE_II = {
    1: (0.020, 0.00371, 0.0004495),
    2: (0.025, 0.00685, 0.0004511),
    3: (0.030, 0.00999, 0.0004585),
    4: (0.035, 0.01313, 0.0004717),
    5: (0.040, 0.01672, 0.0004908),
    6: (0.045, 0.01941, 0.0005158),
    7: (0.050, 0.02254, 0.0005466),
}

# Table I (mass), Table III (measured), and the values docs/model.md decides.
PAPER_DEFAULTS = {
    'm_C': 0.709,       # kg, Table I
    'W': 57.7,          # N, Table III
    'K_Ay': 32400.0,    # N/m, Table III
    'c_A': 0.0139,      # N m s, Table III
    'mu_R': 0.00784,    # Table III
    'mu_theta': 0.00128,  # Table III
    'K': 34400.0,       # N/rad, Table III
    'mu_S': 0.34,       # Table III
    'l_N': 0.015,       # m, docs/model.md: N_W = W l_N
    'eps_v': 1.0e-3,    # m/s, docs/model.md
}


def case_params(case: int, **overrides) -> dict:
    """Return the reference's parameter dict for Table II case ``case``."""
    e, r_a, I_C = PAPER_TABLE_II[case]
    p = dict(PAPER_DEFAULTS, eccentric_length=e, r_a=r_a, I_C=I_C)
    unknown = set(overrides) - set(p)
    if unknown:
        raise KeyError(f'unknown reference parameter(s) {sorted(unknown)}')
    p.update(overrides)
    return p


def half_sine(t: float, t0: float, peak: float, tau: float) -> float:
    """Return the pendulum's lateral force at A [N] (docs/model.md, "disturbance")."""
    if t0 <= t <= t0 + tau:
        return peak * math.sin(math.pi * (t - t0) / tau)
    return 0.0


def forces(p: dict, v: float, z, F_d: float = 0.0, T: float = 0.0, phase=None, sat=None):
    """Every intermediate quantity of docs/model.md at state ``z`` and roller speed ``v``.

    ``phase`` of the swivel friction: SLIP_POS, SLIP_NEG, STICK, or None (from the state:
    the sign of theta_dot, and at theta_dot = 0 :func:`phase_at_rest`). ``sat``, branch of
    the cornering force: ROLL (K beta), SLIDE_POS, SLIDE_NEG (+-F_Cmax), or None (the
    clipped K beta of eq. (3)). Returns a dict
    with beta, F_C, F_x, F_y, F_ay, M_0 (the swivel moment without the Coulomb friction),
    M_f, theta_ddot, y_A_ddot (treadmill frame).
    """
    y_A, th, yd, thd = (float(x) for x in z)
    m, I_C, r_a, e = p['m_C'], p['I_C'], p['r_a'], p['eccentric_length']
    r_p = e - r_a
    W = p['W']
    s, c = math.sin(th), math.cos(th)

    # Velocities relative to the road.
    xdot_C = v + r_a * s * thd
    ydot_C = yd - r_a * c * thd
    xdot_P = v + e * s * thd
    ydot_P = yd - e * c * thd

    # Slip angle, eq. (2), in wheel axes.
    u = c * xdot_P + s * ydot_P
    w = -s * xdot_P + c * ydot_P
    q = math.sqrt(u * u + p['eps_v'] ** 2)
    beta = math.atan2(w, q)

    # Cornering force, eq. (3), hard saturation.
    F_Cmax = p['mu_S'] * W
    F_C = {ROLL: p['K'] * beta, SLIDE_POS: F_Cmax, SLIDE_NEG: -F_Cmax}.get(
        sat, min(max(p['K'] * beta, -F_Cmax), F_Cmax))
    F_long = F_C * math.sin(beta) * u / q
    F_lat = -F_C * math.cos(beta)
    F_Px = c * F_long - s * F_lat
    F_Py = s * F_long + c * F_lat

    # Rolling friction, eq. (1), regularised sign.
    ev = p['eps_v']
    F_x = F_Px - math.tanh(xdot_C / ev) * p['mu_R'] * W * c
    F_y = F_Py - math.tanh(ydot_C / ev) * p['mu_R'] * W * s

    # Lateral support of A, eq. (4), plus the pendulum.
    F_ay = -p['K_Ay'] * y_A + F_d

    # Equations of motion (1) with F_ax eliminated by the constraint x_A = const; M_0 is
    # every moment about A but the Coulomb friction.
    M_0 = (r_a * c * F_ay - r_a * s * (m * r_a * c * thd * thd - F_x)
           + r_p * F_C * math.cos(beta) - p['c_A'] * thd + T)
    # Coulomb moment about the swivel axis, N_W = W l_N: against the rotation, or, at
    # rest, whatever holds the caster up to mu_theta N_W (sticking: theta_ddot = 0).
    if phase is None:
        phase = SLIP_POS if thd > 0 else SLIP_NEG if thd < 0 else phase_at_rest(p, M_0)
    if phase == STICK:
        M_f = -M_0
        thdd = 0.0
    else:
        M_f = -coulomb_moment(p) if phase == SLIP_POS else coulomb_moment(p)
        thdd = (M_0 + M_f) / (I_C + m * r_a * r_a * s * s)
    ydd = (F_ay + F_y) / m - r_a * s * thd * thd + r_a * c * thdd
    F_ax = m * r_a * (c * thd * thd + s * thdd) - F_x
    return {'beta': beta, 'F_C': F_C, 'F_x': F_x, 'F_y': F_y, 'F_ay': F_ay, 'F_ax': F_ax,
            'M_0': M_0, 'M_f': M_f, 'theta_ddot': thdd, 'y_A_ddot': ydd}


def slip_ratio(p: dict, v: float, z) -> float:
    """K beta / F_Cmax at state ``z``: |.| >= 1 where the cornering force saturates."""
    return p['K'] * forces(p, v, z, phase=STICK, sat=ROLL)['beta'] / (p['mu_S'] * p['W'])


def coulomb_moment(p: dict) -> float:
    """mu_theta N_W [N m], N_W = W l_N (docs/model.md)."""
    return p['mu_theta'] * p['W'] * p['l_N']


def phase_at_rest(p: dict, M_0: float) -> str:
    """Return the friction phase at theta_dot = 0: sticking while |M_0| <= mu_theta N_W."""
    if abs(M_0) <= coulomb_moment(p):
        return STICK
    return SLIP_POS if M_0 > 0 else SLIP_NEG


def rhs(p: dict, v: float, z, F_d: float = 0.0, T: float = 0.0, phase=None,
        sat=None) -> np.ndarray:
    """dz/dt of docs/model.md at constant speed ``v`` and pendulum force ``F_d``."""
    f = forces(p, v, z, F_d, T, phase, sat)
    return np.array([z[2], z[3], f['y_A_ddot'], f['theta_ddot']])


def linear_matrix(p: dict, v: float) -> np.ndarray:
    """A(v) of the linearisation about straight running, derived by hand (not by code).

    Small angles and rates, no saturation, no Coulomb moment, no y rolling friction
    (docs/model.md, "Linear stability"); the x rolling friction gives F_x = -mu_R W:

        F_C   = K ((y_A_dot - e theta_dot) - v theta) / q,   q = sqrt(v^2 + eps_v^2)
        I_C theta_ddot = -r_a K_Ay y_A - r_a mu_R W theta + r_p F_C - c_A theta_dot
        m_C y_A_ddot   = -K_Ay y_A - F_C + m_C r_a theta_ddot

    docs/model.md writes F_C = K ((y_A_dot - e theta_dot)/v - theta), i.e. q = v; the
    exact derivative of beta = atan2(w, q) has q (a relative difference (eps_v/v)^2 / 2,
    2e-4 at 0.05 m/s), and that is what is used here.
    """
    m, I_C, r_a, e = p['m_C'], p['I_C'], p['r_a'], p['eccentric_length']
    r_p = e - r_a
    K, KA, cA = p['K'], p['K_Ay'], p['c_A']
    q = math.sqrt(v * v + p['eps_v'] ** 2)
    muRW = p['mu_R'] * p['W'] * math.tanh(v / p['eps_v'])
    # F_C = a_yd * y_A_dot + a_th * theta + a_thd * theta_dot
    a_yd, a_th, a_thd = K / q, -K * v / q, -K * e / q
    # theta_ddot row: coefficients of [y_A, theta, y_A_dot, theta_dot]
    th_row = np.array([-r_a * KA, -r_a * muRW + r_p * a_th, r_p * a_yd, r_p * a_thd - cA]) / I_C
    y_row = np.array([-KA, -a_th, -a_yd, -a_thd]) / m + r_a * th_row
    A = np.zeros((4, 4))
    A[0, 2] = 1.0
    A[1, 3] = 1.0
    A[2] = y_row
    A[3] = th_row
    return A


def jacobian_fd(p: dict, v: float, h: float = 1e-7) -> np.ndarray:
    """Central finite-difference Jacobian of :func:`rhs` at straight running."""
    J = np.zeros((4, 4))
    for j in range(4):
        dz = np.zeros(4)
        dz[j] = h
        J[:, j] = (rhs(p, v, dz) - rhs(p, v, -dz)) / (2.0 * h)
    return J


def leading_eigenvalue(p: dict, v: float) -> complex:
    lam = np.linalg.eigvals(linear_matrix(p, v))
    return complex(lam[np.argmax(lam.real)])


def critical_speed(p: dict, v_lo: float = 0.05, v_hi: float = 15.0, n: int = 300):
    """Lowest speed where the leading real part crosses zero (stable -> unstable).

    Returns (speed [m/s], frequency [Hz]) or None. Scans a log grid, then brentq.
    """
    vs = np.geomspace(v_lo, v_hi, n)
    g = np.array([leading_eigenvalue(p, v).real for v in vs])
    for i in range(n - 1):
        if g[i] < 0.0 <= g[i + 1]:
            vc = brentq(lambda x: leading_eigenvalue(p, x).real, vs[i], vs[i + 1],
                        xtol=1e-12, rtol=1e-12)
            return vc, abs(leading_eigenvalue(p, vc).imag) / (2.0 * math.pi)
    return None


@functools.lru_cache(maxsize=None)
def reference_critical_speed(case: int, **overrides) -> float:
    """Critical speed [m/s] of Table II ``case`` (cached), from :func:`critical_speed`."""
    result = critical_speed(case_params(case, **overrides))
    if result is None:
        raise ValueError(f'reference: case {case} has no critical speed in 0.05..15 m/s')
    return result[0]


def damper_command(damper, z) -> float:
    """Return the swivel damper's command u = -g theta_dot - k_theta theta [N m].

    Clipped at the actuator's limit (the paper's closing proposal; docs/model.md, "closed
    loop").
    """
    u = -damper.get('gain', 0.0) * z[3] - damper.get('yaw_gain', 0.0) * z[1]
    lim = damper.get('limit', math.inf)
    return min(max(u, -lim), lim)


def simulate_reference(p: dict, speed, duration: float = 12.0, dt_out: float = 1e-3,
                       pulse=(0.5, 20.0, 0.010), torque: float = 0.0, rtol: float = 1e-10,
                       atol=None, method: str = 'BDF', z0=None, damper=None):
    """Integrate with scipy's solve_ivp at tight tolerance, split at every breakpoint.

    ``speed``: a number [m/s] or (times, speeds), piecewise linear, held outside the knots.
    ``pulse``: (t_start, peak, duration) or None. ``torque``: constant [N m]. The segments
    end on the pulse's start and end and the speed knots, so the integrator never steps
    across a kink of the input. Samples at dt_out, 2 dt_out, ..., duration (as
    ``caster_sim.physics.simulate`` documents). The swivel friction's phases (slipping
    either way, sticking) and the cornering force's branches (rolling, sliding either
    way) are integrated one at a time, each ending on a terminal event (theta_dot = 0;
    |M_0| = mu_theta N_W; |K beta| = F_Cmax). Returns a dict of arrays: t, z (n, 4),
    y_A_ddot, theta_ddot, beta, F_C, F_ay, F_ax, M_f, a_lateral, speed, and the branch
    of each sample: friction (SLIP_POS, SLIP_NEG, STICK), cornering (ROLL, SLIDE_POS,
    SLIDE_NEG).

    ``damper``: a dict with gain, yaw_gain, limit and bandwidth_hz (absent: 0, 0, inf,
    inf), the damper without delay: its torque is the clipped command itself, or with a
    finite bandwidth a fifth state T_dot = 2 pi f_b (u - T), starting at u(z0). Adds the
    key 'torque' (external plus the damper's) to the result.
    """
    lagged = damper is not None and math.isfinite(damper.get('bandwidth_hz', math.inf))
    wb = 2.0 * math.pi * damper['bandwidth_hz'] if lagged else 0.0

    def total_torque(y):
        if damper is None:
            return torque
        return torque + (y[4] if lagged else damper_command(damper, y))

    def deriv(t, y, ph, sat):
        dz = rhs(p, v_of(t), y[:4], force(t), total_torque(y), ph, sat)
        if not lagged:
            return dz
        return np.append(dz, wb * (damper_command(damper, y) - y[4]))

    if atol is None:
        # state scales: y_A ~ 1e-4..1e-3 m, theta ~ 1e-2..1 rad, rates x 300 /s
        atol = np.array([1e-13, 1e-11, 1e-11, 1e-9])
    if np.ndim(speed) == 0:
        sp_t, sp_v = np.array([0.0]), np.array([float(speed)])
    else:
        sp_t, sp_v = (np.asarray(x, dtype=float) for x in speed)

    def v_of(t):
        return float(np.interp(t, sp_t, sp_v))

    def force(t):
        return half_sine(t, *pulse) if pulse is not None else 0.0

    n = int(math.floor(duration / dt_out + 1e-9))
    t_out = dt_out * np.arange(1, n + 1)
    breaks = [0.0, duration] + list(sp_t)
    if pulse is not None:
        breaks += [pulse[0], pulse[0] + pulse[2]]
    breaks = sorted(set(b for b in breaks if 0.0 <= b <= duration))

    z = np.zeros(4) if z0 is None else np.asarray(z0, dtype=float)
    if lagged:
        z = np.append(z, damper_command(damper, z))
        atol = np.append(atol, 1e-12)     # T [N m]
    model = sw.Model(
        rhs=lambda t, y, sat, fric: deriv(t, y, fric, sat),
        slip_ratio=lambda t, y: slip_ratio(p, v_of(t), y[:4]),
        moment_0=lambda t, y, sat: forces(p, v_of(t), y[:4], force(t), total_torque(y),
                                          STICK, sat)['M_0'],
        coulomb=coulomb_moment(p))
    sol = sw.solve_switched(model, z, t_out, breaks, method=method, rtol=rtol, atol=atol)
    zs = sol.z
    keys = ('y_A_ddot', 'theta_ddot', 'beta', 'F_C', 'F_ay', 'F_ax', 'M_f')
    cols = {key: np.empty(n) for key in keys}
    cols['torque'] = np.empty(n)
    for i, (t, zi) in enumerate(zip(t_out, zs)):
        cols['torque'][i] = total_torque(zi)
        fo = forces(p, v_of(t), zi[:4], force(t), cols['torque'][i], sol.fric[i], sol.sat[i])
        for key in keys:
            cols[key][i] = fo[key]
    zs = zs[:, :4]
    out = {'t': t_out, 'z': zs, **cols, 'friction': sol.fric, 'cornering': sol.sat}
    out['a_lateral'] = np.cos(zs[:, 1]) * cols['y_A_ddot']
    out['speed'] = np.interp(t_out, sp_t, sp_v)
    return out


# ---- signal measures, written here again (not caster_sim.physics.shimmy) ---------------------

def half_peak_to_peak(a) -> float:
    a = np.asarray(a, dtype=float)
    return 0.5 * float(a.max() - a.min())


def upcrossing_frequency(t, a, hysteresis: float = 0.5) -> float:
    """Mean rate of upward zero crossings of ``a`` (mean removed) [Hz], nan if < 3.

    Crossing times are interpolated linearly between samples. A crossing counts only if
    the signal went below ``-hysteresis`` times its half peak-to-peak value since the last
    counted one (a Schmitt trigger): the saturated shimmy waveform jumps by up to ~40 % of
    its amplitude near its zero crossings, and a bare sign test then counts some periods
    two or three times. The rate is the least-squares slope of crossing number against
    crossing time, so the jitter of a single crossing hardly matters.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(a, dtype=float)
    x = x - x.mean()
    h = hysteresis * half_peak_to_peak(x)
    armed = False
    tc = []
    for i in range(x.size - 1):
        if x[i] < -h:
            armed = True
        if armed and x[i] < 0.0 <= x[i + 1]:
            tc.append(t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i]))
            armed = False
    if len(tc) < 3:
        return float('nan')
    return float(np.polyfit(np.asarray(tc), np.arange(len(tc)), 1)[0])


def peak_growth_rate(t, a):
    """Return the least-squares slope of log|extremum| of ``a`` versus time [1/s].

    The extrema are refined by a parabola through the three samples around each.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(a, dtype=float)
    ax = np.abs(x)
    k = np.nonzero((ax[1:-1] > ax[:-2]) & (ax[1:-1] >= ax[2:]))[0] + 1
    tk, pk = [], []
    for i in k:
        y0, y1, y2 = ax[i - 1], ax[i], ax[i + 1]
        den = y0 - 2 * y1 + y2
        d = 0.5 * (y0 - y2) / den if den != 0 else 0.0
        tk.append(t[i] + d * (t[1] - t[0]))
        pk.append(y1 - 0.25 * (y0 - y2) * d)
    tk, pk = np.array(tk), np.array(pk)
    return float(np.polyfit(tk, np.log(pk), 1)[0])
