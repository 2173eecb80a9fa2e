"""Fixed-step Radau IIA (3 stages, order 5) for the stiff caster equations.

Why this method: at low speed the cornering force acts like a damper of K/v on the
contact point, with time constants of microseconds, and the regularised rolling friction
is stiff too. Radau IIA is L-stable and stiffly accurate, so a step of a millisecond or two
stays accurate for the slow shimmy motion while the fast modes are damped as they are in
the continuous system. Steps end on every breakpoint of the inputs (pulse start and end,
knots of the speed and torque profiles), so a disturbance acts at its exact time with its
exact shape; output samples come from the collocation polynomial of the step that holds
them, so the step grid, and the result, do not depend on the output rate.

The collocation system is solved as scipy's ``Radau`` does (Hairer & Wanner, Solving ODEs
II, IV.8): simplified Newton in the eigenbasis of the Butcher matrix, one real and one
complex linear system per iteration (each reduced to 2 x 2 by the second-order structure
of the equations), the Jacobian kept across steps while Newton converges fast and
refreshed when it does not (the saturation of F_C switches the stiffness on and off); a
step that still fails is halved.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
from numba import njit
from numba.core.caching import Cache
from numba.core.registry import CPUDispatcher as Dispatcher

from . import inputs
from .model import (FRIC_AUTO, FRIC_NEG, FRIC_POS, FRIC_STICK, N_OUT, O_FC, O_M0, O_YDD, P_COUL,
                    P_E, P_I, P_K, P_M, SAT_CLIP, SAT_NEG, SAT_POS, SAT_ROLL,
                    friction_branch, leaves_branch, leaves_friction, outputs, rhs,
                    slip_force_ratio)

_S6 = math.sqrt(6.0)
C1 = (4.0 - _S6) / 10.0
C2 = (4.0 + _S6) / 10.0
A11 = (88.0 - 7.0 * _S6) / 360.0
A12 = (296.0 - 169.0 * _S6) / 1800.0
A13 = (-2.0 + 3.0 * _S6) / 225.0
A21 = (296.0 + 169.0 * _S6) / 1800.0
A22 = (88.0 + 7.0 * _S6) / 360.0
A23 = (-2.0 - 3.0 * _S6) / 225.0
A31 = (16.0 - _S6) / 36.0
A32 = (16.0 + _S6) / 36.0
A33 = 1.0 / 9.0
MU_REAL = 3.0 + 3.0 ** (2.0 / 3.0) - 3.0 ** (1.0 / 3.0)
MU_COMPLEX = (3.0 + 0.5 * (3.0 ** (1.0 / 3.0) - 3.0 ** (2.0 / 3.0))
              - 0.5j * (3.0 ** (5.0 / 6.0) + 3.0 ** (7.0 / 6.0)))
# Eigenvectors of the Radau IIA matrix (T) and the inverse (TI), as in scipy's radau.py.
T = np.array([[0.09443876248897524, -0.14125529502095421, 0.03002919410514742],
              [0.25021312296533332, 0.20412935229379994, -0.38294211275726192],
              [1.0, 1.0, 0.0]])
TI = np.array([[4.17871859155190428, 0.32768282076106237, 0.52337644549944951],
               [-4.17871859155190428, -0.32768282076106237, 0.47662355450055044],
               [0.50287263494578682, -2.57192694985560522, 0.59603920482822492]])
# Collocation polynomial: y(t + x h) = y + sum_k Q[:, k] x^(k+1), Q = Z^T P.
P = np.array([[13.0 / 3.0 + 7.0 * _S6 / 3.0, -23.0 / 3.0 - 22.0 * _S6 / 3.0,
               10.0 / 3.0 + 5.0 * _S6],
              [13.0 / 3.0 - 7.0 * _S6 / 3.0, -23.0 / 3.0 + 22.0 * _S6 / 3.0,
               10.0 / 3.0 - 5.0 * _S6],
              [1.0 / 3.0, -8.0 / 3.0, 10.0 / 3.0]])

# Newton stops when its predicted remaining error is below NEWTON_TOL of the scale
# ATOL + RTOL |z|: the sizes below which y_A [m], theta [rad], y_A_dot [m/s] and
# theta_dot [rad/s] differences are immaterial (shimmy moves y_A by about 1 mm).
NEWTON_TOL = 0.03
ATOL = np.array([1e-9, 1e-7, 1e-6, 1e-4])
RTOL = 1e-7
NEWTON_MAXITER = 6
EVENT_BISECTIONS = 14
TRANSIENT_STEPS = 2.0   # first step after a switch into rolling, in units of m_C v / K,
H_TUNED = 2.0e-3        # at h_max = H_TUNED [s]; proportionally shorter below it
STEP_GROWTH = 3.0       # growth of the step after a switch into rolling, back to h_max
JUMP_FRACTION = 0.005   # that jump / |y_A_ddot| (or / 2 |F_C|) above which it is resolved
MAX_GRAZES = 4
MAX_HALVINGS = 30
# Work budget: every pass of the step loop (a step tried, cut back, halved or a branch
# changed) costs one unit, and each h_max of simulated time reached or breakpoint passed
# earns WORK_PER_STEP; the integration stops once it is WORK_DEBT units behind. Bounded
# work per call, whatever the input: a motion too fast to follow (a swivel spun up to
# 1e7 rad/s by a huge torque) or steps too short to move t ends in a few milliseconds of
# CPU, not in a loop that never returns (compiled code without the GIL cannot be
# interrupted). The hardest runs the model is validated for stay far below it (the tests
# show their peak debt).
WORK_PER_STEP = 1000
WORK_DEBT = 20000
# Why an integration stopped (``stats[S_STOP]``); ``stats[S_DEBT]`` the peak work debt.
STOP_DONE, STOP_NONFINITE, STOP_SINGULAR, STOP_NEWTON, STOP_BUDGET = range(5)
S_STOP, S_DEBT = 6, 7
N_STATS = 8

# The swivel damper in the loop (physics/actuator.py): ``ctl`` = [LOOP_*, g, k_theta,
# torque limit, omega_b, tau]. The loop torque T_L joins the external torque; the command is
# u = -g theta_dot - k_theta theta. LOOP_DIRECT: T_L = sat(u(t)) inside the right-hand side
# (its Jacobian has it); LOOP_LAG: the lag state from sat(u(t)) of the Newton iterate;
# LOOP_DELAY: T_L from sat(u(t - tau)) of the stored steps, explicit since no step is longer
# than tau, lagged or not.
LOOP_OFF, LOOP_DIRECT, LOOP_LAG, LOOP_DELAY = 0, 1, 2, 3
(C_MODE, C_GAIN, C_YAW, C_LIM, C_WB, C_TAU) = range(6)
N_CTL = 6
HISTORY = 1 << 14     # steps kept for the delayed command (ring buffer)
SCAN_BACK = 16        # stored steps searched linearly from the newest before bisecting
# A lag decaying on a stuck swivel reaches subnormal numbers within seconds, each operation
# on which costs a hundred normal ones: below this torque [N m] it is zero.
TINY_TORQUE = 1e-200

# Compile time. numba inlines an ``inline='always'`` helper into its own IR at every call
# site, before typing: the integration loop then held dozens of copies of the same code
# and took about 48 s of CPU to compile, paid by the first process after every build. The
# helpers below that run only with a damper or at a switch of branch (and the model's
# ``outputs``) are compiled once each, as functions of their own without reference
# counting like the loop; LLVM still inlines where it pays. Compiling takes about a third
# of the time and a run some 3 % longer (docs/install.md); the arithmetic is unchanged
# (every sample of the open and closed loop identical, bit for bit). The helpers of the
# hot path (the collocation, the switch search, the right-hand side) stay inlined: as
# calls they cost 30 to 50 % of the run time.


@njit(cache=True, nogil=True, inline='always')
def pwl(ts, vs, t):
    """Piecewise-linear interpolation of (ts, vs) at t, held constant outside."""
    n = ts.shape[0]
    if n == 0:
        return 0.0
    if n == 1 or t <= ts[0]:
        return vs[0]
    if t >= ts[n - 1]:
        return vs[n - 1]
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ts[mid] <= t:
            lo = mid
        else:
            hi = mid
    f = (t - ts[lo]) / (ts[hi] - ts[lo])
    return vs[lo] + f * (vs[hi] - vs[lo])


# the pendulum's force, written once in inputs.py, compiled here (and inlined)
pulse_force = njit(cache=True, nogil=True, inline='always')(inputs.pulse_force)


@njit(cache=True, nogil=True, inline='always')
def _sat(u, lim):
    return min(max(u, -lim), lim)


@njit(cache=True, nogil=True, inline='always')
def _command(z, ctl):
    """Return u = -g theta_dot - k_theta theta [N m] at state z (physics/actuator.py)."""
    return -ctl[C_GAIN] * z[3] - ctl[C_YAW] * z[1]


@njit(cache=True, nogil=True, inline='always')
def _direct(z, ctl):
    """Return the loop torque computed from the state itself (LOOP_DIRECT), else 0 [N m]."""
    if ctl[C_MODE] == LOOP_DIRECT:
        return _sat(_command(z, ctl), ctl[C_LIM])
    return 0.0


@njit(cache=True, nogil=True, inline='always')
def _rhs(z, v, F_d, T, p, ctl, dz, work, mode, fric):
    """:func:`rhs` with the direct loop torque added to T."""
    rhs(z, v, F_d, T + _direct(z, ctl), p, dz, work, mode, fric)


@njit(cache=True, nogil=True, _nrt=False)
def _lag_stages(T0, ub, h, wb, out):
    """Return the Radau IIA stages of T_dot = wb (ub(t) - T) from T0 over a step h.

    ``ub`` is the input at the stage points: (I + h wb A) T = T0 + h wb A ub, solved by
    Cramer's rule.
    """
    a = h * wb
    m00, m01, m02 = 1.0 + a * A11, a * A12, a * A13
    m10, m11, m12 = a * A21, 1.0 + a * A22, a * A23
    m20, m21, m22 = a * A31, a * A32, 1.0 + a * A33
    r0 = T0 + a * (A11 * ub[0] + A12 * ub[1] + A13 * ub[2])
    r1 = T0 + a * (A21 * ub[0] + A22 * ub[1] + A23 * ub[2])
    r2 = T0 + a * (A31 * ub[0] + A32 * ub[1] + A33 * ub[2])
    det = (m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20)
           + m02 * (m10 * m21 - m11 * m20))
    out[0] = (r0 * (m11 * m22 - m12 * m21) - m01 * (r1 * m22 - m12 * r2)
              + m02 * (r1 * m21 - m11 * r2)) / det
    out[1] = (m00 * (r1 * m22 - m12 * r2) - r0 * (m10 * m22 - m12 * m20)
              + m02 * (m10 * r2 - r1 * m20)) / det
    out[2] = (m00 * (m11 * r2 - r1 * m21) - m01 * (m10 * r2 - r1 * m20)
              + r0 * (m10 * m21 - m11 * m20)) / det
    for s in range(3):
        if abs(out[s]) < TINY_TORQUE:
            out[s] = 0.0


@njit(cache=True, nogil=True, _nrt=False)
def _history_command(td, t0, u_init, hist, n_hist):
    """Return u(td) [N m] from the stored steps, ``u_init`` up to t0; nan if overwritten.

    Rows of ``hist`` are [t, h, u, q1, q2, q3]: u at t + x h is u + x (q1 + x (q2 + x q3)).
    """
    if td <= t0 or n_hist == 0:
        return u_init
    lo = max(0, n_hist - HISTORY)
    if hist[lo % HISTORY, 0] > td:
        return math.nan
    hi = n_hist - 1
    # td lies about tau back: a few steps from the newest, unless the steps are short
    stop = max(lo, hi - SCAN_BACK)
    while hi > stop and hist[hi % HISTORY, 0] > td:
        hi -= 1
    if hist[hi % HISTORY, 0] <= td:
        lo = hi
    while hi > lo:      # the last stored step starting at or before td
        mid = (lo + hi + 1) // 2
        if hist[mid % HISTORY, 0] <= td:
            lo = mid
        else:
            hi = mid - 1
    row = hist[lo % HISTORY]
    x = min((td - row[0]) / row[1], 1.0)
    return row[2] + x * (row[3] + x * (row[4] + x * row[5]))


@njit(cache=True, nogil=True, _nrt=False)
def _loop_at(x, TL0, qt, ctl, t, h, t0, u_init, hist, n_hist):
    """Return the loop torque [N m] at t + x h in a step from t (LOOP_LAG, LOOP_DELAY).

    That is the lag's collocation polynomial T_L0 + x (qt0 + x (qt1 + x qt2)), or without
    lag the delayed command itself; 0 for LOOP_OFF and LOOP_DIRECT (that one is in the state).
    """
    md = ctl[C_MODE]
    if md == LOOP_OFF or md == LOOP_DIRECT:
        return 0.0
    if md == LOOP_DELAY and not math.isfinite(ctl[C_WB]):
        return _sat(_history_command(t + x * h - ctl[C_TAU], t0, u_init, hist, n_hist),
                    ctl[C_LIM])
    return TL0 + x * (qt[0] + x * (qt[1] + x * qt[2]))


@njit(cache=True, nogil=True, inline='always')
def _factor(J, g, M):
    """Factor g I - J for the Newton solves, g = mu / h (real or complex); False if singular.

    The first two rows of the right-hand side are dz[0:2] = z[2:4], so the first two rows
    of J are [0 I]: the velocity unknowns follow from the positions (x[2:4] = g x[0:2] -
    b[0:2]) and only the 2 x 2 Schur complement (g^2 - g J_v - J_p, with J_p and J_v the
    position and velocity blocks of the accelerations) is left. ``M`` gets its inverse.
    """
    m00 = g * g - g * J[2, 2] - J[2, 0]
    m01 = -J[2, 1] - g * J[2, 3]
    m10 = -J[3, 0] - g * J[3, 2]
    m11 = g * g - g * J[3, 3] - J[3, 1]
    det = m00 * m11 - m01 * m10
    if not (abs(det) > 0.0 and math.isfinite(abs(det))):
        return False
    inv = 1.0 / det
    M[0, 0] = m11 * inv
    M[0, 1] = -m01 * inv
    M[1, 0] = -m10 * inv
    M[1, 1] = m00 * inv
    return True


@njit(cache=True, nogil=True, inline='always')
def _solve(J, g, M, b):
    """Overwrite b with the solution x of (g I - J) x = b (M from :func:`_factor`)."""
    b0 = b[0]
    b1 = b[1]
    r2 = b[2] + (g - J[2, 2]) * b0 - J[2, 3] * b1
    r3 = b[3] - J[3, 2] * b0 + (g - J[3, 3]) * b1
    x0 = M[0, 0] * r2 + M[0, 1] * r3
    x1 = M[1, 0] * r2 + M[1, 1] * r3
    b[0] = x0
    b[1] = x1
    b[2] = g * x0 - b0
    b[3] = g * x1 - b1


@njit(cache=True, nogil=True, inline='always')
def _inputs_at(t, speed_t, speed_v, torque_t, torque_v, pulse_t0, pulse_dur, pulse_peak):
    return (pwl(speed_t, speed_v, t), pulse_force(pulse_t0, pulse_dur, pulse_peak, t),
            pwl(torque_t, torque_v, t))


@njit(cache=True, nogil=True)
def _jacobian(z, v, F_d, T_ext, p, ctl, J, f0, zp, fp, work, mode, fric):
    """Forward-difference Jacobian at z of the right-hand side on branch (mode, fric)."""
    _rhs(z, v, F_d, T_ext, p, ctl, f0, work, mode, fric)
    for j in range(4):
        for i in range(4):
            zp[i] = z[i]
        dj = 1e-7 * max(abs(z[j]), ATOL[j] * 1e3)
        zp[j] = z[j] + dj
        _rhs(zp, v, F_d, T_ext, p, ctl, fp, work, mode, fric)
        for i in range(4):
            J[i, j] = (fp[i] - f0[i]) / dj


@njit(cache=True, nogil=True, inline='always')
def _collocation(z, h, sc, vin, fin, tin, p, ctl, lag, Z, W, J, Mr, Mc, F, Y, f, work, br, bc,
                 mode, fric, faccon):
    """Solve the collocation system for the stage increments Z (3 x 4, in: guess).

    Returns (converged, iterations, rate) as scipy's solve_collocation_system; like
    Hairer's RADAU5 it may stop after the first iteration when the contraction factor
    ``faccon`` of the previous step says the remaining error is below tolerance.
    With LOOP_LAG the actuator's lag joins the system: ``lag`` = [T_L0, ext0, ext1, ext2,
    ub0, ub1, ub2, TL1, TL2, TL3] holds its start, the external torque at the stages and
    the stage commands and lag values, solved exactly for each iterate (block Gauss-Seidel:
    the Jacobian J is the caster's alone).
    """
    mr = MU_REAL / h
    mc = MU_COMPLEX / h
    for s in range(3):
        for i in range(4):
            W[s, i] = TI[s, 0] * Z[0, i] + TI[s, 1] * Z[1, i] + TI[s, 2] * Z[2, i]
    norm_old = -1.0
    rate = -1.0
    for k in range(NEWTON_MAXITER):
        if ctl[C_MODE] == LOOP_LAG:
            for s in range(3):
                for i in range(4):
                    Y[i] = z[i] + Z[s, i]
                lag[4 + s] = _sat(_command(Y, ctl), ctl[C_LIM])
            _lag_stages(lag[0], lag[4:7], h, ctl[C_WB], lag[7:10])
            for s in range(3):
                tin[s] = lag[1 + s] + lag[7 + s]
        for s in range(3):
            for i in range(4):
                Y[i] = z[i] + Z[s, i]
            _rhs(Y, vin[s], fin[s], tin[s], p, ctl, f, work, mode, fric)
            for i in range(4):
                F[s, i] = f[i]
        for i in range(4):
            if not math.isfinite(F[0, i] + F[1, i] + F[2, i]):
                return False, k + 1, rate
            br[i] = TI[0, 0] * F[0, i] + TI[0, 1] * F[1, i] + TI[0, 2] * F[2, i] - mr * W[0, i]
            bc[i] = (complex(TI[1, 0] * F[0, i] + TI[1, 1] * F[1, i] + TI[1, 2] * F[2, i],
                             TI[2, 0] * F[0, i] + TI[2, 1] * F[1, i] + TI[2, 2] * F[2, i])
                     - mc * complex(W[1, i], W[2, i]))
        _solve(J, mr, Mr, br)
        _solve(J, mc, Mc, bc)
        acc = 0.0
        for i in range(4):
            acc += (br[i] / sc[i]) ** 2 + (bc[i].real / sc[i]) ** 2 + (bc[i].imag / sc[i]) ** 2
        norm = math.sqrt(acc / 12.0)
        if norm_old >= 0.0:
            rate = norm / norm_old
            if rate >= 1.0 or rate ** (NEWTON_MAXITER - k) / (1.0 - rate) * norm > NEWTON_TOL:
                return False, k + 1, rate
        for i in range(4):
            W[0, i] += br[i]
            W[1, i] += bc[i].real
            W[2, i] += bc[i].imag
        for s in range(3):
            for i in range(4):
                Z[s, i] = T[s, 0] * W[0, i] + T[s, 1] * W[1, i] + T[s, 2] * W[2, i]
        if norm == 0.0 or (norm_old >= 0.0 and rate / (1.0 - rate) * norm < NEWTON_TOL) or (
                norm_old < 0.0 and faccon * norm < NEWTON_TOL):
            return True, k + 1, rate
        norm_old = norm
    return False, NEWTON_MAXITER, rate


@njit(cache=True, nogil=True)
def _branch(r):
    """Return the branch of F_C for a ratio r = K beta / F_Cmax."""
    if r >= 1.0:
        return SAT_POS
    if r <= -1.0:
        return SAT_NEG
    return SAT_ROLL


@njit(cache=True, nogil=True)
def _load_branch(mode, fric, J_branch, have_branch, J):
    """Load the kept Jacobian of branch (mode, fric) into J; True if there is none yet."""
    if not have_branch[mode, fric]:
        return True
    for i in range(4):
        for j in range(4):
            J[i, j] = J_branch[mode, fric, i, j]
    return False


@njit(cache=True, nogil=True, _nrt=False)
def _next_friction(z, v, F_d, T_ext, p, ctl, mode, fric, work):
    """Return the Coulomb branch after the swivel left branch ``fric`` at state z.

    Slipping that reaches theta_dot = 0 sticks there (z[3] is set to exactly 0: the
    switch is located to 2^-14 of the step) or reverses; sticking that can no longer
    hold slips towards the moment M_0 that broke it loose.
    """
    if fric == FRIC_STICK:
        outputs(z, v, F_d, T_ext + _direct(z, ctl), p, work, mode, False, FRIC_STICK)
        return FRIC_POS if work[O_M0] > 0.0 else FRIC_NEG
    z[3] = 0.0
    return friction_branch(z, v, F_d, T_ext + _direct(z, ctl), p, mode, work)


@njit(cache=True, nogil=True, inline='always')
def _relaxation_step(p, v, h_max):
    """Return the first step [s] through the relaxation of a rolling wheel's slip.

    The relaxation (time constant m_C v / K) is started by a switch or a kink of the inputs;
    the steps then grow to h_max. It shrinks with h_max below H_TUNED, so that a finer h_max
    resolves the relaxation more finely too: the samples in it then converge with the step
    size.
    """
    scale = min(1.0, h_max / H_TUNED)
    return min(h_max, max(TRANSIENT_STEPS * scale * p[P_M] * v / p[P_K], 1e-3 * h_max))


@njit(cache=True, nogil=True, inline='always')
def _poly(z, Q, x, out):
    for i in range(4):
        out[i] = z[i] + x * (Q[i, 0] + x * (Q[i, 1] + x * Q[i, 2]))


@njit(cache=True, nogil=True, inline='always')
def _off_branch(Y, t, p, mode, fric, speed_t, speed_v, torque_t, torque_v, pulse_t0,
                pulse_dur, pulse_peak, work, ctl, T_loop):
    """Return (cornering force off branch ``mode``, swivel off Coulomb branch ``fric``) at Y.

    ``T_loop`` is the loop torque there unless it is direct (from Y).
    """
    v = pwl(speed_t, speed_v, t)
    sat = leaves_branch(Y, v, p, mode)
    if fric == FRIC_STICK:
        F_d = pulse_force(pulse_t0, pulse_dur, pulse_peak, t)
        T_ext = pwl(torque_t, torque_v, t) + T_loop + _direct(Y, ctl)
    else:
        F_d, T_ext = 0.0, 0.0   # slipping ends on theta_dot alone
    return sat, leaves_friction(Y, v, F_d, T_ext, p, mode, fric, work)


@njit(cache=True, nogil=True, inline='always')
def _find_switch(z, Q, t, h, mode, fric, p, speed_t, speed_v, torque_t, torque_v, pulse_t0,
                 pulse_dur, pulse_peak, Y, work, ctl, TL0, qt, t0, u_init, hist, n_hist):
    """Find where the step leaves a branch: (x, sat, fr), or (2.0, False, False) if it does not.

    x in (0, 1] is the fraction of the step where the wheel leaves its saturation branch
    (sat) or the swivel its Coulomb branch (fr). Looks at the collocation polynomial at the
    stage points and the step end, then bisects to the last point still on both branches;
    sat and fr say which one is left just after it.
    """
    lo = 0.0
    for x in (C1, C2, 1.0):
        _poly(z, Q, x, Y)
        sat, fr = _off_branch(Y, t + x * h, p, mode, fric, speed_t, speed_v, torque_t,
                              torque_v, pulse_t0, pulse_dur, pulse_peak, work, ctl,
                              _loop_at(x, TL0, qt, ctl, t, h, t0, u_init, hist, n_hist))
        if sat or fr:
            hi = x
            for _ in range(EVENT_BISECTIONS):
                mid = 0.5 * (lo + hi)
                _poly(z, Q, mid, Y)
                s_mid, f_mid = _off_branch(
                    Y, t + mid * h, p, mode, fric, speed_t, speed_v, torque_t, torque_v,
                    pulse_t0, pulse_dur, pulse_peak, work, ctl,
                    _loop_at(mid, TL0, qt, ctl, t, h, t0, u_init, hist, n_hist))
                if s_mid or f_mid:
                    hi = mid
                    sat, fr = s_mid, f_mid
                else:
                    lo = mid
            return lo, sat, fr
        lo = x
    return 2.0, False, False


@njit(cache=True, nogil=True)
def integrate(z0, t0, dt_out, n_out, h_max, p, speed_t, speed_v, torque_t, torque_v,
              pulse_t0, pulse_dur, pulse_peak, breaks, ctl, out_t, out_z, out_o, out_T,
              stats):
    """Integrate from (t0, z0) to t0 + n_out dt_out, sampling every dt_out.

    Sample k (0-based) is at t0 + (k + 1) dt_out. Writes out_t[k], out_z[k, :4],
    out_o[k, :N_OUT] (see :func:`caster_sim.physics.model.outputs`) and out_T[k], the
    torque applied about A [N m] (external plus the damper's). ``ctl`` is the damper
    (LOOP_* and the C_* entries above; LOOP_OFF: the open loop, unchanged); before t0 its
    command is held at the initial state's, the lag settled on it. ``breaks`` are the
    sorted input breakpoints where a step must end. Returns the number of samples
    written; fewer than n_out means the state stopped being finite or a step failed.
    ``stats`` (int64, N_STATS) accumulates steps, Newton iterations, Jacobians,
    factorisations, rejected steps and branch switches (rolling/sliding, slipping/sticking);
    ``stats[S_STOP]`` gets why it stopped (STOP_*), ``stats[S_DEBT]`` the peak work debt
    (see WORK_DEBT: the work is bounded whatever the input).

    The cornering force is integrated on one smooth branch at a time (rolling or
    sliding, see :data:`caster_sim.physics.model.SAT_ROLL`), and so is the swivel's
    Coulomb moment (slipping either way or sticking, :data:`~caster_sim.physics.model.
    FRIC_STICK`); a step in which the wheel or the swivel leaves its branch is cut back
    to the switch, located on the collocation polynomial, and the integration goes on
    with the next branch. Each step is then smooth: Newton converges with one Jacobian
    and the order of the method is kept, so the results converge with the step size at
    any friction.
    """
    return _integrate(z0, t0, dt_out, n_out, h_max, p, speed_t, speed_v, torque_t, torque_v,
                      pulse_t0, pulse_dur, pulse_peak, breaks, ctl, out_t, out_z, out_o,
                      out_T, stats, _workspace(HISTORY if ctl[C_MODE] == LOOP_DELAY else 1))


@njit(cache=True, nogil=True)
def _workspace(n_hist):
    """Scratch arrays of :func:`_integrate` (in the order it unpacks them)."""
    return (np.empty(4), np.empty(4),                      # z, z_old
            np.empty((4, 4)), np.empty((4, 4, 4, 4)),      # J, J_branch
            np.zeros((4, 4), dtype=np.bool_),              # have_branch
            np.empty((2, 2)), np.empty((2, 2), dtype=np.complex128),  # Mr, Mc
            np.zeros((3, 4)), np.empty((3, 4)), np.empty((3, 4)),     # Z, W, F
            np.zeros((4, 3)), np.zeros((4, 3)),            # Q, Q_prev
            np.empty((7, 4)), np.empty(4, dtype=np.complex128),       # 4-vectors, bc
            np.empty(N_OUT), np.empty((3, 3)),             # work, stage inputs
            np.empty((n_hist, 6)), np.zeros(10), np.zeros(3))  # loop: history, lag, qt


# Compiled without numba's reference counting (``_nrt=False``): the caller allocates every
# array, and the atomic increments and decrements of the arrays handed to the inlined
# helpers took about 60 % of the run time (perf: NRT_incref and NRT_decref).
@njit(cache=True, nogil=True, _nrt=False)
def _integrate(z0, t0, dt_out, n_out, h_max, p, speed_t, speed_v, torque_t, torque_v,
               pulse_t0, pulse_dur, pulse_peak, breaks, ctl, out_t, out_z, out_o, out_T,
               stats, ws):
    # J_branch: the Jacobian of each branch, kept for the next time the wheel is on it.
    (z, z_old, J, J_branch, have_branch, Mr, Mc, Z, W, F, Q, Q_prev, vec, bc, work,
     inp, hist, lag, qt) = ws
    Y, f, zp, fp, zi, sc, br = vec[0], vec[1], vec[2], vec[3], vec[4], vec[5], vec[6]
    vin, fin, tin = inp[0], inp[1], inp[2]
    for i in range(4):
        z[i] = z0[i]
        z_old[i] = z0[i]
    t = t0
    t_final = t0 + n_out * dt_out
    cs = (C1, C2, 1.0)

    # The damper: TL is the loop torque at t (LOOP_LAG, LOOP_DELAY), n_hist the steps stored.
    loop = ctl[C_MODE]
    lagged = loop == LOOP_LAG or (loop == LOOP_DELAY and math.isfinite(ctl[C_WB]))
    u_init = _command(z0, ctl) if loop != LOOP_OFF else 0.0
    TL = _sat(u_init, ctl[C_LIM]) if (loop == LOOP_LAG or loop == LOOP_DELAY) else 0.0
    n_hist = 0
    h_budget = h_max   # the work budget's unit: a delay shorter than h_max costs from it
    if loop == LOOP_DELAY:
        h_max = min(h_max, ctl[C_TAU])   # every delayed command then lies in the past
    ub = lag[4:7]

    mode = _branch(slip_force_ratio(z, pwl(speed_t, speed_v, t0), p))
    v, F_d, T_ext = _inputs_at(t0, speed_t, speed_v, torque_t, torque_v, pulse_t0, pulse_dur,
                               pulse_peak)
    fric = friction_branch(z, v, F_d, T_ext + TL + _direct(z, ctl), p, mode, work)
    has_fric = p[P_COUL] > 0.0   # without swivel friction its branches are one
    # A jump of 2 mu_theta N_W at a stick or a reversal of the swivel moves the rolling
    # wheel's slip, relaxing within m_C v / K, and with it y_A_ddot by about
    # 2 mu_theta N_W e / I_C [m/s^2] (independent of v), F_C by m_C times that.
    jump_acc = 2.0 * p[P_COUL] * p[P_E] / p[P_I]
    need_jac = True
    jac_current = False
    h_factored = -1.0
    have_poly = False
    t_old = t0
    h_old = 1.0
    k = 0
    nb = breaks.shape[0]
    ib = 0
    tiny = 1e-9 * dt_out
    halvings = 0
    grazes = 0
    h_cur = h_max
    faccon = 1.0
    cut = False       # this step was cut back to a switch of branch
    sw_sat = False    # ... of the cornering force's branch
    sw_fric = False   # ... of the swivel friction's branch
    while ib < nb and breaks[ib] <= t0 + tiny:
        ib += 1
    ib0 = ib
    spent = 0         # passes of the loop, against the work budget (WORK_DEBT)
    while k < n_out:
        spent += 1
        debt = spent - WORK_PER_STEP * ((t - t0) / h_budget + (ib - ib0))
        if debt > stats[S_DEBT]:
            stats[S_DEBT] = int(debt)
        if debt > WORK_DEBT:
            stats[S_STOP] = STOP_BUDGET
            return k
        if not cut:
            while ib < nb and breaks[ib] <= t + tiny:
                ib += 1
            t_stop = t_final
            if ib < nb and breaks[ib] < t_stop:
                t_stop = breaks[ib]
            # Steps of h_max (the factorisation is reused); the last two before a stop
            # share the rest evenly rather than leaving a sliver.
            span = t_stop - t
            h = h_cur
            if span <= h * (1.0 + 1e-9):
                h = span
            elif span < 2.0 * h:
                h = 0.5 * span
            # Initial guess: the previous step's collocation polynomial, extrapolated.
            for s in range(3):
                if have_poly:
                    _poly(z_old, Q_prev, (t + cs[s] * h - t_old) / h_old, Y)
                    for i in range(4):
                        Z[s, i] = Y[i] - z[i]
                else:
                    for i in range(4):
                        Z[s, i] = 0.0
        if need_jac:
            v, F_d, T_ext = _inputs_at(t, speed_t, speed_v, torque_t, torque_v,
                                       pulse_t0, pulse_dur, pulse_peak)
            _jacobian(z, v, F_d, T_ext + TL, p, ctl, J, f, zp, fp, work, mode, fric)
            stats[2] += 1
            for i in range(4):
                for j in range(4):
                    J_branch[mode, fric, i, j] = J[i, j]
            have_branch[mode, fric] = True
            need_jac = False
            jac_current = True
            h_factored = -1.0
        if h != h_factored:
            if not (_factor(J, MU_REAL / h, Mr) and _factor(J, MU_COMPLEX / h, Mc)):
                stats[S_STOP] = STOP_SINGULAR
                return k
            stats[3] += 1
            h_factored = h
        for s in range(3):
            vin[s], fin[s], tin[s] = _inputs_at(t + cs[s] * h, speed_t, speed_v, torque_t,
                                                torque_v, pulse_t0, pulse_dur, pulse_peak)
        if loop == LOOP_LAG:
            lag[0] = TL
            for s in range(3):
                lag[1 + s] = tin[s]
        elif loop == LOOP_DELAY:
            for s in range(3):
                ub[s] = _sat(_history_command(t + cs[s] * h - ctl[C_TAU], t0, u_init, hist,
                                              n_hist), ctl[C_LIM])
            if lagged:
                _lag_stages(TL, ub, h, ctl[C_WB], lag[7:10])
            for s in range(3):
                tin[s] += lag[7 + s] if lagged else ub[s]
        for i in range(4):
            sc[i] = ATOL[i] + RTOL * abs(z[i])
        ok, n_iter, rate = _collocation(z, h, sc, vin, fin, tin, p, ctl, lag, Z, W, J, Mr, Mc,
                                        F, Y, f, work, br, bc, mode, fric, faccon)
        stats[1] += n_iter
        if rate >= 0.0:
            faccon = rate / (1.0 - rate) if rate < 1.0 else 1.0
        if not ok:
            stats[4] += 1
            if jac_current:
                halvings += 1
                if halvings > MAX_HALVINGS:
                    stats[S_STOP] = STOP_NEWTON
                    return k
                h_cur = 0.5 * h
            need_jac = True
            cut = False
            continue
        if fric == FRIC_STICK:
            for s in range(3):
                Z[s, 3] = 0.0   # Newton leaves round-off (1e-36 rad/s) on a held swivel
        for i in range(4):
            for j in range(3):
                Q[i, j] = Z[0, i] * P[0, j] + Z[1, i] * P[1, j] + Z[2, i] * P[2, j]
        if lagged:
            if loop == LOOP_LAG:   # the lag of the converged stages
                for s in range(3):
                    for i in range(4):
                        Y[i] = z[i] + Z[s, i]
                    ub[s] = _sat(_command(Y, ctl), ctl[C_LIM])
                _lag_stages(TL, ub, h, ctl[C_WB], lag[7:10])
            for j in range(3):
                qt[j] = ((lag[7] - TL) * P[0, j] + (lag[8] - TL) * P[1, j]
                         + (lag[9] - TL) * P[2, j])
        if not cut:
            x_sw, sw_sat, sw_fric = _find_switch(
                z, Q, t, h, mode, fric if has_fric else FRIC_AUTO, p, speed_t, speed_v,
                torque_t, torque_v, pulse_t0, pulse_dur, pulse_peak, Y, work, ctl, TL, qt,
                t0, u_init, hist, n_hist)
            if x_sw <= 1.0:
                stats[5] += 1
                if x_sw * h <= tiny or grazes >= MAX_GRAZES:
                    # Already at the switch (or grazing it): change branch, no step.
                    grazes += 1
                    if sw_sat:
                        mode = SAT_CLIP if grazes > MAX_GRAZES else _branch(
                            slip_force_ratio(z, vin[0], p)) if mode != SAT_ROLL else (
                            SAT_POS if slip_force_ratio(z, vin[0], p) > 0.0 else SAT_NEG)
                    if sw_fric:
                        fric = FRIC_AUTO if grazes > MAX_GRAZES else _next_friction(
                            z, vin[0], fin[0], tin[0], p, ctl, mode, fric, work)
                    need_jac = True
                    continue
                # Redo the step up to the switch, from this step's polynomial.
                h = x_sw * h
                for s in range(3):
                    _poly(z, Q, cs[s] * h / (h / x_sw), Y)
                    for i in range(4):
                        Z[s, i] = Y[i] - z[i]
                cut = True
                continue
        halvings = 0
        stats[0] += 1
        h_cur = min(STEP_GROWTH * h_cur, h_max)
        on_break = not cut and t + h > t_stop - tiny
        t_new = t_stop if on_break else t + h
        while k < n_out:
            t_k = t0 + (k + 1) * dt_out
            if t_k > t_new + tiny:
                break
            if abs(t_k - t_new) <= tiny:
                for i in range(4):
                    zi[i] = z[i] + Z[2, i]
            else:
                _poly(z, Q, (t_k - t) / h, zi)
            for i in range(4):
                if not math.isfinite(zi[i]):
                    stats[S_STOP] = STOP_NONFINITE
                    return k
            v, F_d, T_ext = _inputs_at(t_k, speed_t, speed_v, torque_t, torque_v,
                                       pulse_t0, pulse_dur, pulse_peak)
            T_ext += (_loop_at((t_k - t) / h, TL, qt, ctl, t, h, t0, u_init, hist, n_hist)
                      + _direct(zi, ctl))
            out_t[k] = t_k
            for i in range(4):
                out_z[k, i] = zi[i]
            out_T[k] = T_ext
            outputs(zi, v, F_d, T_ext, p, out_o[k], mode, True, fric)
            k += 1
        if loop == LOOP_DELAY:   # the step's command, for the delayed ones to come
            row = hist[n_hist % HISTORY]
            row[0] = t
            row[1] = h
            row[2] = _command(z, ctl)
            for j in range(3):
                row[3 + j] = -ctl[C_GAIN] * Q[3, j] - ctl[C_YAW] * Q[1, j]
            n_hist += 1
        if lagged:
            TL = lag[9]
        elif loop == LOOP_DELAY:
            TL = _sat(_history_command(t_new - ctl[C_TAU], t0, u_init, hist, n_hist),
                      ctl[C_LIM])
        for i in range(4):
            z_old[i] = z[i]
            z[i] = z[i] + Z[2, i]
            for j in range(3):
                Q_prev[i, j] = Q[i, j]
        t_old = t
        h_old = h
        t = t_new
        have_poly = True
        jac_current = False
        faccon = max(faccon, 1e-16) ** 0.8
        if n_iter > 2 and rate > 1e-3:
            need_jac = True
        if on_break and t_stop < t_final - tiny and mode == SAT_ROLL:
            # A kink of the inputs (a pulse's start or end) starts the same relaxation.
            h_cur = min(h_cur, _relaxation_step(p, vin[2], h_max))
        if cut:
            # Cut back to the switch: go on with the other branch.
            if sw_sat:
                r = slip_force_ratio(z, vin[2], p)
                if mode == SAT_ROLL:
                    mode = SAT_POS if r > 0.0 else SAT_NEG
                else:
                    mode = SAT_ROLL
                    # Rolling begins with a fast relaxation of the slip (time constant
                    # about m_C v / K): resolve it with short steps that then grow to h_max.
                    h_cur = _relaxation_step(p, vin[2], h_max)
            if sw_fric:
                broke_loose = fric == FRIC_STICK
                fric = _next_friction(z, vin[2], fin[2], tin[2], p, ctl, mode, fric, work)
                outputs(z, vin[2], fin[2], tin[2] + _direct(z, ctl), p, work, mode, True, fric)
                if mode == SAT_ROLL and (broke_loose or jump_acc > JUMP_FRACTION * min(
                        abs(work[O_YDD]), 2.0 * abs(work[O_FC]) / p[P_M])):
                    # The jump of the Coulomb moment starts the same relaxation of the
                    # rolling wheel's slip; a swivel breaking loose does so under a
                    # rising load (the hit).
                    h_cur = min(h_cur, _relaxation_step(p, vin[2], h_max))
            need_jac = _load_branch(mode, fric, J_branch, have_branch, J)
            h_factored = -1.0
            cut = False
            grazes = 0
        elif mode == SAT_CLIP or fric == FRIC_AUTO:
            if mode == SAT_CLIP:
                mode = _branch(slip_force_ratio(z, vin[2], p))
            if fric == FRIC_AUTO:
                fric = friction_branch(z, vin[2], fin[2], tin[2] + _direct(z, ctl), p, mode,
                                       work)
            need_jac = True
            grazes = 0
    stats[S_STOP] = STOP_DONE
    return k


def _drop_cache_of_changed_model() -> None:
    """Forget the compiled integrator when model.py changed since it was cached.

    numba checks a cached function against its own source file only, but the integrator
    has the model's equations (and the inputs' pulse) compiled into it: without this, an
    edited model.py would keep running the old equations from the cache.
    """
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256(b''.join((here / name).read_bytes()
                                     for name in ('model.py', 'inputs.py',
                                                  'integrator.py'))).hexdigest()
    caches = [d._cache for d in globals().values()
              if isinstance(d, Dispatcher) and d.py_func.__module__ == __name__
              and isinstance(d._cache, Cache)]
    if not caches:
        return   # NUMBA_DISABLE_JIT: nothing is compiled, nothing cached
    try:
        stamp = Path(caches[0].cache_path) / 'integrator.sources.sha256'
        if stamp.is_file() and stamp.read_text() == digest:
            return
        for cache in caches:
            cache.flush()
        stamp.write_text(digest)
    except OSError:
        pass  # no writable cache directory: numba then compiles every time anyway


_drop_cache_of_changed_model()
