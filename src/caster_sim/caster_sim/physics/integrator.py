"""Fixed-step Radau IIA (3 stages, order 5) for the stiff caster equations.

Why this method: at low speed the cornering force acts like a damper of K/v on the
contact point, with time constants of microseconds, and the regularised Coulomb terms are
stiff too. Radau IIA is L-stable and stiffly accurate, so a step of a millisecond or two
stays accurate for the slow shimmy motion while the fast modes are damped as they are in
the continuous system. Steps end on every breakpoint of the inputs (pulse start and end,
knots of the speed and torque profiles), so a disturbance acts at its exact time with its
exact shape; output samples come from the collocation polynomial of the step that holds
them, so the step grid, and the result, do not depend on the output rate.

The collocation system is solved as scipy's ``Radau`` does (Hairer & Wanner, Solving ODEs
II, IV.8): simplified Newton in the eigenbasis of the Butcher matrix, one real and one
complex 4x4 factorisation, the Jacobian kept across steps while Newton converges fast and
refreshed when it does not (the saturation of F_C switches the stiffness on and off); a
step that still fails is halved.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .model import N_OUT, P_K, P_M, SAT_CLIP, SAT_NEG, SAT_POS, SAT_ROLL, outputs, rhs, slip_force_ratio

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
P = np.array([[13.0 / 3.0 + 7.0 * _S6 / 3.0, -23.0 / 3.0 - 22.0 * _S6 / 3.0, 10.0 / 3.0 + 5.0 * _S6],
              [13.0 / 3.0 - 7.0 * _S6 / 3.0, -23.0 / 3.0 + 22.0 * _S6 / 3.0, 10.0 / 3.0 - 5.0 * _S6],
              [1.0 / 3.0, -8.0 / 3.0, 10.0 / 3.0]])

# Newton stops when its predicted remaining error is below NEWTON_TOL of the scale
# ATOL + RTOL |z|: the sizes below which y_A [m], theta [rad], y_A_dot [m/s] and
# theta_dot [rad/s] differences are immaterial (shimmy moves y_A by about 1 mm).
NEWTON_TOL = 0.03
ATOL = np.array([1e-9, 1e-7, 1e-6, 1e-4])
RTOL = 1e-7
NEWTON_MAXITER = 6
EVENT_BISECTIONS = 14
TRANSIENT_STEPS = 2.0   # first step after a switch into rolling, in units of m_C v / K
STEP_GROWTH = 3.0       # growth of the step after a switch into rolling, back to h_max
MAX_GRAZES = 4
LU_SLOTS = 6
MAX_HALVINGS = 30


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


@njit(cache=True, nogil=True, inline='always')
def pulse_force(t0, dur, peak, t):
    """Sum of half-sine pulses peak*sin(pi (t - t0)/dur) on [t0, t0 + dur] [N]."""
    f = 0.0
    for i in range(t0.shape[0]):
        if t0[i] < t < t0[i] + dur[i]:
            f += peak[i] * math.sin(math.pi * (t - t0[i]) / dur[i])
    return f


@njit(cache=True, nogil=True, inline='always')
def _mag(x):
    """|re| + |im|: as good as the modulus for choosing a pivot, and no square root."""
    return abs(x.real) + abs(x.imag)


@njit(cache=True, nogil=True)
def _lu(a, piv, n):
    """In-place LU with partial pivoting; False if singular."""
    for k in range(n):
        imax = k
        amax = _mag(a[k, k])
        for i in range(k + 1, n):
            m = _mag(a[i, k])
            if m > amax:
                amax = m
                imax = i
        if amax == 0.0:
            return False
        piv[k] = imax
        if imax != k:
            for j in range(n):
                tmp = a[k, j]
                a[k, j] = a[imax, j]
                a[imax, j] = tmp
        inv = 1.0 / a[k, k]
        for i in range(k + 1, n):
            a[i, k] *= inv
            f = a[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    a[i, j] -= f * a[k, j]
    return True


@njit(cache=True, nogil=True)
def _lu_solve(a, piv, b, n):
    for k in range(n):
        if piv[k] != k:
            tmp = b[k]
            b[k] = b[piv[k]]
            b[piv[k]] = tmp
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= a[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= a[i, j] * b[j]
        b[i] = s / a[i, i]



@njit(cache=True, nogil=True, inline='always')
def _inputs_at(t, speed_t, speed_v, torque_t, torque_v, pulse_t0, pulse_dur, pulse_peak):
    return (pwl(speed_t, speed_v, t), pulse_force(pulse_t0, pulse_dur, pulse_peak, t),
            pwl(torque_t, torque_v, t))


@njit(cache=True, nogil=True)
def _jacobian(z, v, F_d, T_ext, p, J, f0, zp, fp, work, mode):
    """Forward-difference Jacobian at z of the right-hand side in saturation ``mode``."""
    rhs(z, v, F_d, T_ext, p, f0, work, mode)
    for j in range(4):
        for i in range(4):
            zp[i] = z[i]
        dj = 1e-7 * max(abs(z[j]), ATOL[j] * 1e3)
        zp[j] = z[j] + dj
        rhs(zp, v, F_d, T_ext, p, fp, work, mode)
        for i in range(4):
            J[i, j] = (fp[i] - f0[i]) / dj


@njit(cache=True, nogil=True)
def _factor(J, h, LUr, pivr, LUc, pivc):
    mr = MU_REAL / h
    mc = MU_COMPLEX / h
    for i in range(4):
        for j in range(4):
            LUr[i, j] = -J[i, j]
            LUc[i, j] = -J[i, j]
        LUr[i, i] += mr
        LUc[i, i] += mc
    return _lu(LUr, pivr, 4) and _lu(LUc, pivc, 4)


@njit(cache=True, nogil=True)
def _collocation(z, h, sc, vin, fin, tin, p, Z, W, LUr, pivr, LUc, pivc, F, Y, f, work,
                 br, bc, mode, faccon):
    """Solve the collocation system for the stage increments Z (3 x 4, in: guess).

    Returns (converged, iterations, rate) as scipy's solve_collocation_system; like
    Hairer's RADAU5 it may stop after the first iteration when the contraction factor
    ``faccon`` of the previous step says the remaining error is below tolerance.
    """
    mr = MU_REAL / h
    mc = MU_COMPLEX / h
    for s in range(3):
        for i in range(4):
            W[s, i] = TI[s, 0] * Z[0, i] + TI[s, 1] * Z[1, i] + TI[s, 2] * Z[2, i]
    norm_old = -1.0
    rate = -1.0
    for k in range(NEWTON_MAXITER):
        for s in range(3):
            for i in range(4):
                Y[i] = z[i] + Z[s, i]
            rhs(Y, vin[s], fin[s], tin[s], p, f, work, mode)
            for i in range(4):
                F[s, i] = f[i]
        for i in range(4):
            if not math.isfinite(F[0, i] + F[1, i] + F[2, i]):
                return False, k + 1, rate
            br[i] = TI[0, 0] * F[0, i] + TI[0, 1] * F[1, i] + TI[0, 2] * F[2, i] - mr * W[0, i]
            bc[i] = (complex(TI[1, 0] * F[0, i] + TI[1, 1] * F[1, i] + TI[1, 2] * F[2, i],
                             TI[2, 0] * F[0, i] + TI[2, 1] * F[1, i] + TI[2, 2] * F[2, i])
                     - mc * complex(W[1, i], W[2, i]))
        _lu_solve(LUr, pivr, br, 4)
        _lu_solve(LUc, pivc, bc, 4)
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
    """The branch of F_C for a ratio r = K beta / F_Cmax."""
    if r >= 1.0:
        return SAT_POS
    if r <= -1.0:
        return SAT_NEG
    return SAT_ROLL


@njit(cache=True, nogil=True, inline='always')
def _leaves(mode, r):
    """True where the wheel has left branch ``mode`` (r = K beta / F_Cmax)."""
    if mode == SAT_ROLL:
        return abs(r) >= 1.0
    if mode == SAT_POS:
        return r < 1.0
    if mode == SAT_NEG:
        return r > -1.0
    return False


@njit(cache=True, nogil=True)
def _load_branch(mode, J_branch, have_branch, J):
    """Load the kept Jacobian of branch ``mode`` into J; True if there is none yet."""
    if not have_branch[mode]:
        return True
    for i in range(4):
        for j in range(4):
            J[i, j] = J_branch[mode, i, j]
    return False


@njit(cache=True, nogil=True, inline='always')
def _poly(z, Q, x, out):
    for i in range(4):
        out[i] = z[i] + x * (Q[i, 0] + x * (Q[i, 1] + x * Q[i, 2]))


@njit(cache=True, nogil=True)
def _find_switch(z, Q, t, h, mode, p, speed_t, speed_v, Y):
    """Fraction x in (0, 1] of the step where the wheel leaves its branch, or 2.0.

    Looks at the collocation polynomial at the stage points and the step end, then
    bisects to the last point still on the branch.
    """
    lo = 0.0
    for x in (C1, C2, 1.0):
        _poly(z, Q, x, Y)
        if _leaves(mode, slip_force_ratio(Y, pwl(speed_t, speed_v, t + x * h), p)):
            hi = x
            for _ in range(EVENT_BISECTIONS):
                mid = 0.5 * (lo + hi)
                _poly(z, Q, mid, Y)
                if _leaves(mode, slip_force_ratio(Y, pwl(speed_t, speed_v, t + mid * h), p)):
                    hi = mid
                else:
                    lo = mid
            return lo
        lo = x
    return 2.0


@njit(cache=True, nogil=True)
def integrate(z0, t0, dt_out, n_out, h_max, p, speed_t, speed_v, torque_t, torque_v,
              pulse_t0, pulse_dur, pulse_peak, breaks, out_t, out_z, out_o, stats):
    """Integrate from (t0, z0) to t0 + n_out dt_out, sampling every dt_out.

    Sample k (0-based) is at t0 + (k + 1) dt_out. Writes out_t[k], out_z[k, :4] and
    out_o[k, :N_OUT] (see :func:`caster_sim.physics.model.outputs`). ``breaks`` are the
    sorted input breakpoints where a step must end. Returns the number of samples
    written; fewer than n_out means the state stopped being finite or a step failed.
    ``stats`` (int64, 6) accumulates steps, Newton iterations, Jacobians,
    factorisations, rejected steps and rolling/sliding switches.

    The cornering force is integrated on one smooth branch at a time (rolling or
    sliding, see :data:`caster_sim.physics.model.SAT_ROLL`); a step in which the wheel
    leaves its branch is cut back to the switch, located on the collocation polynomial,
    and the integration goes on with the other branch. Each step is then smooth: Newton
    converges with one Jacobian and the order of the method is kept.
    """
    z = z0.copy()
    z_old = z0.copy()
    t = t0
    t_final = t0 + n_out * dt_out
    J = np.empty((4, 4))
    LUr = np.empty((4, 4))
    LUc = np.empty((4, 4), dtype=np.complex128)
    pivr = np.empty(4, dtype=np.int64)
    pivc = np.empty(4, dtype=np.int64)
    Z = np.zeros((3, 4))
    W = np.empty((3, 4))
    F = np.empty((3, 4))
    Q = np.zeros((4, 3))
    Q_prev = np.zeros((4, 3))
    Y = np.empty(4)
    f = np.empty(4)
    zp = np.empty(4)
    fp = np.empty(4)
    zi = np.empty(4)
    sc = np.empty(4)
    br = np.empty(4)
    bc = np.empty(4, dtype=np.complex128)
    work = np.empty(N_OUT)
    vin = np.empty(3)
    fin = np.empty(3)
    tin = np.empty(3)
    cs = (C1, C2, 1.0)

    mode = _branch(slip_force_ratio(z, pwl(speed_t, speed_v, t0), p))
    # The Jacobian of each branch, kept for the next time the wheel is on it.
    J_branch = np.empty((4, 4, 4))
    have_branch = np.zeros(4, dtype=np.bool_)
    # Factorisations per branch and step size (valid for the branch's kept Jacobian).
    lu_h = np.full((4, LU_SLOTS), -1.0)
    lu_r = np.empty((4, LU_SLOTS, 4, 4))
    lu_c = np.empty((4, LU_SLOTS, 4, 4), dtype=np.complex128)
    lu_pr = np.empty((4, LU_SLOTS, 4), dtype=np.int64)
    lu_pc = np.empty((4, LU_SLOTS, 4), dtype=np.int64)
    lu_next = np.zeros(4, dtype=np.int64)
    need_jac = True
    jac_current = False
    h_lu = -1.0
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
    while k < n_out:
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
            _jacobian(z, v, F_d, T_ext, p, J, f, zp, fp, work, mode)
            stats[2] += 1
            for i in range(4):
                for j in range(4):
                    J_branch[mode, i, j] = J[i, j]
            have_branch[mode] = True
            for slot in range(LU_SLOTS):
                lu_h[mode, slot] = -1.0      # factorisations of the old Jacobian
            need_jac = False
            jac_current = True
            h_lu = -1.0
        if h != h_lu:
            # The steps after each switch repeat the same sizes: keep their factorisations.
            slot = -1
            for q in range(LU_SLOTS):
                if lu_h[mode, q] == h:
                    slot = q
            if slot >= 0:
                LUr[:, :] = lu_r[mode, slot]
                LUc[:, :] = lu_c[mode, slot]
                pivr[:] = lu_pr[mode, slot]
                pivc[:] = lu_pc[mode, slot]
            else:
                if not _factor(J, h, LUr, pivr, LUc, pivc):
                    return k
                stats[3] += 1
                slot = lu_next[mode]
                lu_next[mode] = (slot + 1) % LU_SLOTS
                lu_h[mode, slot] = h
                lu_r[mode, slot] = LUr
                lu_c[mode, slot] = LUc
                lu_pr[mode, slot] = pivr
                lu_pc[mode, slot] = pivc
            h_lu = h
        for s in range(3):
            vin[s], fin[s], tin[s] = _inputs_at(t + cs[s] * h, speed_t, speed_v, torque_t,
                                                torque_v, pulse_t0, pulse_dur, pulse_peak)
        for i in range(4):
            sc[i] = ATOL[i] + RTOL * abs(z[i])
        ok, n_iter, rate = _collocation(z, h, sc, vin, fin, tin, p, Z, W, LUr, pivr, LUc,
                                        pivc, F, Y, f, work, br, bc, mode, faccon)
        stats[1] += n_iter
        if rate >= 0.0:
            faccon = rate / (1.0 - rate) if rate < 1.0 else 1.0
        if not ok:
            stats[4] += 1
            if jac_current:
                halvings += 1
                if halvings > MAX_HALVINGS:
                    return k
                h_cur = 0.5 * h
            need_jac = True
            cut = False
            continue
        for i in range(4):
            for j in range(3):
                Q[i, j] = Z[0, i] * P[0, j] + Z[1, i] * P[1, j] + Z[2, i] * P[2, j]
        if not cut:
            x_sw = _find_switch(z, Q, t, h, mode, p, speed_t, speed_v, Y)
            if x_sw <= 1.0:
                stats[5] += 1
                if x_sw * h <= tiny or grazes >= MAX_GRAZES:
                    # Already at the switch (or grazing it): change branch, no step.
                    grazes += 1
                    mode = SAT_CLIP if grazes > MAX_GRAZES else _branch(
                        slip_force_ratio(z, vin[0], p)) if mode != SAT_ROLL else (
                        SAT_POS if slip_force_ratio(z, vin[0], p) > 0.0 else SAT_NEG)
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
        t_new = t_stop if (not cut and t + h > t_stop - tiny) else t + h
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
                    return k
            v, F_d, T_ext = _inputs_at(t_k, speed_t, speed_v, torque_t, torque_v,
                                       pulse_t0, pulse_dur, pulse_peak)
            out_t[k] = t_k
            for i in range(4):
                out_z[k, i] = zi[i]
            outputs(zi, v, F_d, T_ext, p, out_o[k], mode)
            k += 1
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
        if cut:
            # Cut back to the switch: go on with the other branch.
            r = slip_force_ratio(z, vin[2], p)
            if mode == SAT_ROLL:
                mode = SAT_POS if r > 0.0 else SAT_NEG
            else:
                mode = SAT_ROLL
                # Rolling begins with a fast relaxation of the slip (time constant about
                # m_C v / K): resolve it with short steps that then double to h_max.
                h_cur = min(h_max, max(TRANSIENT_STEPS * p[P_M] * vin[2] / p[P_K],
                                       1e-3 * h_max))
            need_jac = _load_branch(mode, J_branch, have_branch, J)
            h_lu = -1.0
            cut = False
            grazes = 0
        elif mode == SAT_CLIP:
            mode = _branch(slip_force_ratio(z, vin[2], p))
            need_jac = True
            grazes = 0
    return k
