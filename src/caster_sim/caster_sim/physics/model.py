"""Equations of motion of the caster on the roller treadmill: the paper's eqs. (1) to (4).

The state is ``z = [y_A, theta, y_A_dot, theta_dot]`` (m, rad, m/s, rad/s): the lateral
deflection of the swivel axis A and the yaw angle of the caster, in the treadmill frame
(REP-103: x along the running direction, y to the left, z up, theta counter-clockwise seen
from above). The cart holds A in x while the roller surface runs backwards at speed v, so
relative to the road A moves forward at v; ``F_ax`` is the constraint force that holds it
(docs/model.md derives it). These functions are compiled with numba and know nothing of
ROS; :mod:`caster_sim.physics.integrator` integrates them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .params import CasterParams

# Layout of the packed parameter vector used by the compiled code: the parameters it
# reads, then products and reciprocals the right-hand side would otherwise recompute at
# every call (W, mu_R, mu_theta, l_N and mu_S enter only through those).
(P_M, P_I, P_RA, P_E, P_KAY, P_CA, P_K, P_EPSV, P_INV_M, P_INV_EPSV, P_FMAX, P_K_FMAX,
 P_ROLL_R, P_COUL, P_TAN_BMAX) = range(15)

# Layout of the per-sample outputs returned by :func:`outputs`; O_M0 is the moment about
# the swivel axis of everything but the Coulomb friction, O_MF the Coulomb moment.
(O_YDD, O_THDD, O_BETA, O_FC, O_FAX, O_FAY, O_M0, O_MF) = range(8)
N_OUT = 8


def pack(params: CasterParams) -> np.ndarray:
    """Pack the parameter vector for the compiled model (order of the P_* indices)."""
    p = params
    return np.array([p.m_C, p.I_C, p.r_a, p.eccentric_length, p.K_Ay, p.c_A, p.K, p.eps_v,
                     1.0 / p.m_C, 1.0 / p.eps_v, p.F_Cmax,
                     p.K / p.F_Cmax, p.mu_R * p.W, p.mu_theta * p.N_W,
                     # tan of the slip angle where F_C saturates (beyond pi/2: never)
                     math.tan(min(p.F_Cmax / p.K, 0.5 * math.pi * (1.0 - 1e-12)))],
                    dtype=np.float64)


# How the cornering force is evaluated: the model itself (clipped, eq. (3)), or one of
# its smooth branches: rolling (F_C = K beta) or sliding (F_C = +-F_Cmax). The integrator
# follows the branch the wheel is on and locates the switches between them.
SAT_CLIP, SAT_ROLL, SAT_POS, SAT_NEG = 0, 1, 2, 3

# How the Coulomb moment about the swivel axis is evaluated (docs/model.md): the model
# itself (FRIC_AUTO: slipping while theta_dot != 0; at theta_dot = 0 sticking while the
# other moments stay within mu_theta N_W), or one of its smooth branches: slipping with
# theta_dot > 0 (FRIC_POS, M_f = -mu_theta N_W) or < 0 (FRIC_NEG), or sticking
# (FRIC_STICK: theta_dot = 0, M_f = -M_0). The integrator locates the switches.
FRIC_AUTO, FRIC_POS, FRIC_NEG, FRIC_STICK = 0, 1, 2, 3


@njit(cache=True, nogil=True, inline='always')
def sgn_eps(x, inv_eps):
    """Return the regularised sign tanh(x/eps), given 1/eps.

    Exactly +-1 beyond 20 eps, where tanh rounds to 1.
    """
    y = x * inv_eps
    if y > 20.0:
        return 1.0
    if y < -20.0:
        return -1.0
    return math.tanh(y)


@njit(cache=True, nogil=True, inline='always')
def contact_velocity(s, c, z, v, e):
    """Velocity of the contact point P over the road in wheel axes, eq. (2) [m/s].

    Returns (u, w): along the wheel heading and across it, for sin/cos of theta ``s``,
    ``c`` and the eccentric length ``e``.
    """
    xd_P = v + e * s * z[3]          # eq. (2): x_P_dot = x_C_dot + r_p sin(theta) theta_dot
    yd_P = z[2] - e * c * z[3]       # eq. (2): y_P_dot = y_C_dot - r_p cos(theta) theta_dot
    return c * xd_P + s * yd_P, -s * xd_P + c * yd_P


# Not inlined: the integrator calls it at many places, and each inlined copy costs
# seconds of compile time (integrator.py, 'Compile time'); no reference counting, as
# in the integration loop that calls it.
@njit(cache=True, nogil=True, _nrt=False)
def outputs(z, v, F_d, T, p, out, mode=SAT_CLIP, full=True, fric=FRIC_AUTO):
    """Accelerations and forces at state ``z``.

    Args:
        z: state [y_A, theta, y_A_dot, theta_dot].
        v: roller speed [m/s] (the road moves at -v in the treadmill frame).
        F_d: lateral disturbance force at A, +y [N] (the pendulum).
        T: external torque about the swivel axis, +z [N m] (zero on the paper's rig).
        p: packed parameters (see :func:`pack`).
        out: array of N_OUT filled with y_A_ddot [m/s^2], theta_ddot [rad/s^2],
            beta [rad], F_C [N], F_ax [N], F_ay [N], M_0 [N m] (the moment about the
            swivel axis without the Coulomb friction), M_f [N m] (the Coulomb moment).
        mode: SAT_CLIP (the model, eq. (3)), or one of its branches: SAT_ROLL
            (F_C = K beta), SAT_POS (F_C = +F_Cmax), SAT_NEG (F_C = -F_Cmax).
        full: False skips what only the outputs need (beta on a sliding branch is nan).
        fric: FRIC_AUTO (the model), or a branch of the Coulomb moment: FRIC_POS,
            FRIC_NEG (slipping, M_f = -+mu_theta N_W), FRIC_STICK (theta_dot held at 0).
    """
    m = p[P_M]
    r_a = p[P_RA]
    e = p[P_E]
    r_p = e - r_a
    y_A, th, yd_A, om = z[0], z[1], z[2], z[3]
    s = math.sin(th)
    c = math.cos(th)

    # Velocities relative to the road surface (the road moves at -v along x).
    xd_C = v + r_a * s * om
    yd_C = yd_A - r_a * c * om

    # Slip angle, eq. (2): tan(beta + theta) = y_P_dot / x_P_dot, written in wheel axes.
    # The rolling speed is regularised by eps_v so beta stays defined at standstill.
    u, w = contact_velocity(s, c, z, v, e)
    eps_v = p[P_EPSV]
    q = math.sqrt(u * u + eps_v * eps_v)
    inv_q = 1.0 / q
    inv_rho = 1.0 / math.sqrt(w * w + q * q)
    sin_b = w * inv_rho
    cos_b = q * inv_rho

    # Cornering force, eq. (3): F_C = K beta, saturated at F_Cmax = mu_S W. On a sliding
    # branch F_C is constant and beta itself is needed only as an output.
    F_max = p[P_FMAX]
    beta = math.atan2(w, q) if (full or mode == SAT_ROLL or mode == SAT_CLIP) else math.nan
    if mode == SAT_POS:
        F_C = F_max
    elif mode == SAT_NEG:
        F_C = -F_max
    else:
        F_C = p[P_K] * beta
        if mode == SAT_CLIP:
            if F_C > F_max:
                F_C = F_max
            elif F_C < -F_max:
                F_C = -F_max
    # Eq. (1) applies F_C perpendicular to the contact velocity: components
    # (sin(beta+theta), -cos(beta+theta)), i.e. F_C sin(beta) along the heading and
    # -F_C cos(beta) across it; u/q keeps that true for a wheel rolling backwards.
    F_long = F_C * sin_b * u * inv_q
    F_lat = -F_C * cos_b
    F_Px = c * F_long - s * F_lat
    F_Py = s * F_long + c * F_lat

    # Rolling friction as in eq. (1), with sgn regularised by tanh(./eps_v).
    R = p[P_ROLL_R]
    F_x = F_Px - sgn_eps(xd_C, p[P_INV_EPSV]) * R * c
    F_y = F_Py - sgn_eps(yd_C, p[P_INV_EPSV]) * R * s

    # Lateral support of A, eq. (4), plus the pendulum's force at A.
    F_ay = -p[P_KAY] * y_A + F_d

    # Yaw, eq. (1) with F_ax eliminated through the constraint x_A = const:
    #   F_ax = m r_a (cos(theta) theta_dot^2 + sin(theta) theta_ddot) - F_x.
    M_0 = (r_a * c * F_ay - r_a * s * (m * r_a * c * om * om - F_x)
           + r_p * F_C * cos_b - p[P_CA] * om + T)
    # Coulomb moment mu_theta N_W against the swivel's rotation; sticking, it holds the
    # caster (theta_ddot = 0) with whatever moment that takes, up to mu_theta N_W.
    C = p[P_COUL]
    if fric == FRIC_AUTO:
        fric = (FRIC_POS if om > 0.0 else FRIC_NEG if om < 0.0 else
                FRIC_STICK if abs(M_0) <= C else FRIC_POS if M_0 > 0.0 else FRIC_NEG)
    if fric == FRIC_STICK:
        M_fric = -M_0
        thdd = 0.0
    else:
        M_fric = -C if fric == FRIC_POS else C
        thdd = (M_0 + M_fric) / (p[P_I] + m * r_a * r_a * s * s)
    F_ax = m * r_a * (c * om * om + s * thdd) - F_x
    # Lateral, eq. (1): m y_C_ddot = F_ay + F_y with y_C = y_A - r_a sin(theta).
    ydd = (F_ay + F_y) * p[P_INV_M] - r_a * s * om * om + r_a * c * thdd

    out[O_YDD] = ydd
    out[O_THDD] = thdd
    out[O_BETA] = beta
    out[O_FC] = F_C
    out[O_FAX] = F_ax
    out[O_FAY] = F_ay
    out[O_M0] = M_0
    out[O_MF] = M_fric


@njit(cache=True, nogil=True, inline='always')
def slip_force_ratio(z, v, p):
    """K beta / F_Cmax at state z: |.| >= 1 where the cornering force saturates, eq. (3)."""
    u, w = contact_velocity(math.sin(z[1]), math.cos(z[1]), z, v, p[P_E])
    q = math.sqrt(u * u + p[P_EPSV] * p[P_EPSV])
    return p[P_K_FMAX] * math.atan2(w, q)


@njit(cache=True, nogil=True, inline='always')
def leaves_branch(z, v, p, mode):
    """Tell whether the wheel at state z is off saturation branch ``mode`` of eq. (3).

    The same test as |K beta| >= F_Cmax on :func:`slip_force_ratio`, written as
    |w| >= tan(F_Cmax / K) q (beta = atan2(w, q) with q > 0 is monotonic in w / q): the
    integrator asks it many times per step, and this form needs no atan2 or square root.
    """
    u, w = contact_velocity(math.sin(z[1]), math.cos(z[1]), z, v, p[P_E])
    tq2 = p[P_TAN_BMAX] * p[P_TAN_BMAX] * (u * u + p[P_EPSV] * p[P_EPSV])
    if mode == SAT_ROLL:
        return w * w >= tq2
    if mode == SAT_POS:
        return w <= 0.0 or w * w < tq2
    if mode == SAT_NEG:
        return w >= 0.0 or w * w < tq2
    return False


@njit(cache=True, nogil=True, inline='always')
def rhs(z, v, F_d, T, p, dz, work, mode=SAT_CLIP, fric=FRIC_AUTO):
    """Evaluate dz = f(z), the first-order form of eq. (1); ``work``: scratch of N_OUT."""
    outputs(z, v, F_d, T, p, work, mode, False, fric)
    dz[0] = z[2]
    dz[1] = z[3]
    dz[2] = work[O_YDD]
    dz[3] = work[O_THDD]


@njit(cache=True, nogil=True, inline='always')
def leaves_friction(z, v, F_d, T, p, mode, fric, work):
    """Tell whether the swivel at state z is off Coulomb branch ``fric`` (docs/model.md).

    Slipping ends where theta_dot reaches zero; sticking ends where the other moments
    about the swivel axis exceed what the friction can hold, |M_0| > mu_theta N_W.
    """
    if fric == FRIC_POS:
        return z[3] <= 0.0
    if fric == FRIC_NEG:
        return z[3] >= 0.0
    if fric == FRIC_STICK:
        outputs(z, v, F_d, T, p, work, mode, False, FRIC_STICK)
        return abs(work[O_M0]) > p[P_COUL]
    return False


@njit(cache=True, nogil=True, inline='always')
def friction_branch(z, v, F_d, T, p, mode, work):
    """Return the Coulomb branch the swivel takes at state z (FRIC_POS: no friction).

    Where theta_dot = 0 it sticks while |M_0| <= mu_theta N_W, else slips towards M_0.
    """
    if p[P_COUL] == 0.0 or z[3] > 0.0:
        return FRIC_POS
    if z[3] < 0.0:
        return FRIC_NEG
    outputs(z, v, F_d, T, p, work, mode, False, FRIC_STICK)
    if abs(work[O_M0]) <= p[P_COUL]:
        return FRIC_STICK
    return FRIC_POS if work[O_M0] > 0.0 else FRIC_NEG
