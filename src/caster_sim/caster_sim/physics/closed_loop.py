"""Linear stability of straight running with the swivel damper in the loop.

The open loop is dz/dt = A(v) z + b T (:func:`caster_sim.physics.stability.linear_matrix`;
T enters eq. (1) as ``+ T``: theta_ddot gains T / I_C and y_A_ddot r_a T / I_C at
theta = 0). The controller commands u = K z (:class:`~caster_sim.physics.actuator.DamperGains`),
the actuator applies T = u(t - tau), or with a finite bandwidth the lag state
T_dot = omega_b (u(t - tau) - T) joins the state. Either way the loop is

    dx/dt = A0 x + B K x(t - tau),    characteristic function h(s) = det(sI - A0 - B K e^{-s tau})

(x = z without lag, x = [z, T] with lag). With tau = 0 the roots are the eigenvalues of
A0 + B K. With a delay h(s) is a quasi-polynomial with infinitely many roots, all but
finitely many far in the left half-plane (a retarded system): a diagonal Pade
approximant of e^{-s tau} of order ``pade_order`` gives a finite matrix whose rightmost
eigenvalues start Newton's method on h(s) itself, so each root returned is a root of the
exact h, whatever the order (checked by the tests). The torque limit is not part of the
linearisation: about straight running the torque is small.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .actuator import Actuator, DamperGains
from .params import SPEED_MAX_MPS, SPEED_MIN_MPS, CasterParams
from .stability import HopfPoint, linear_matrix, stability_boundaries

PADE_ORDER = 8        # diagonal Pade order of e^{-s tau} for the starting guesses
_CANDIDATES = 6       # rightmost eigenvalues of the Pade matrix refined by Newton
_NEWTON_STEPS = 60
_NEWTON_RTOL = 1e-13
DELAYS_S = tuple(i * 1e-3 for i in range(21))   # the delay study: 0 to 20 ms


def torque_column(params: CasterParams) -> np.ndarray:
    """b: dz/dt per unit swivel torque T [N m] about straight running, eq. (1)."""
    return np.array([0.0, 0.0, params.r_a / params.I_C, 1.0 / params.I_C])


def loop_matrices(params: CasterParams, v: float, gains: DamperGains,
                  actuator: Actuator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A0, B, K) of dx/dt = A0 x + B K x(t - tau) at roller speed v [m/s] (module doc)."""
    A = linear_matrix(params, v)
    b = torque_column(params)
    K = gains.row()
    if not actuator.has_lag:
        return A, b[:, None], K[None, :]
    wb = actuator.omega_b
    A0 = np.zeros((5, 5))
    A0[:4, :4] = A
    A0[:4, 4] = b
    A0[4, 4] = -wb
    B = np.zeros((5, 1))
    B[4, 0] = wb
    return A0, B, np.append(K, 0.0)[None, :]


def pade_delay(tau: float, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """State space (Ad, bd, cd, dd) of the diagonal Pade approximant of e^{-s tau}.

    Built in x = s tau (coefficients of order one) and scaled by 1/tau, so it stays well
    conditioned at small delays.
    """
    n = order
    c = [math.factorial(2 * n - k) * math.factorial(n)
         / (math.factorial(2 * n) * math.factorial(k) * math.factorial(n - k))
         for k in range(n + 1)]
    den = np.array(c[::-1]) / c[n]                      # monic D(x), highest power first
    num = np.array([ck * (-1) ** k for k, ck in enumerate(c)][::-1]) / c[n]
    dd = num[0]                                         # (-1)^n
    rem = num[1:] - dd * den[1:]                        # strictly proper part
    Ad = np.zeros((n, n))
    Ad[0, :] = -den[1:]
    Ad[1:, :-1] = np.eye(n - 1)
    bd = np.zeros(n)
    bd[0] = 1.0
    return Ad / tau, bd / tau, rem.copy(), float(dd)


def _newton(A0, BK, tau, s):
    """Find a root of h(s) = det(sI - A0 - BK e^{-s tau}) from s; None if Newton fails.

    d/ds log h = tr(M^{-1} dM/ds) with M = sI - A0 - BK e^{-s tau} (Jacobi's formula).
    """
    eye = np.eye(A0.shape[0])
    for _ in range(_NEWTON_STEPS):
        e = np.exp(-s * tau)
        M = s * eye - A0 - BK * e
        try:
            dlog = np.trace(np.linalg.solve(M, eye + tau * e * BK))
        except np.linalg.LinAlgError:
            return s                                    # M singular: s is a root
        if dlog == 0:
            return None
        step = 1.0 / dlog
        s = s - step
        if abs(step) <= _NEWTON_RTOL * (1.0 + abs(s)):
            return s
    return None


def loop_roots(params: CasterParams, v: float, gains: DamperGains, actuator: Actuator,
               pade_order: int = PADE_ORDER) -> np.ndarray:
    """Rightmost roots of the closed loop at speed v [1/s], rightmost first.

    Without delay all eigenvalues of A0 + B K; with a delay the roots of h(s) found by
    Newton from the rightmost Pade eigenvalues (module doc).
    """
    A0, B, K = loop_matrices(params, v, gains, actuator)
    BK = B @ K
    tau = actuator.delay_s
    if tau == 0.0:
        lam = np.linalg.eigvals(A0 + BK)
        return lam[np.argsort(-lam.real)]
    Ad, bd, cd, dd = pade_delay(tau, pade_order)
    n, m = A0.shape[0], Ad.shape[0]
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A0 + dd * BK
    big[:n, n:] = np.outer(B[:, 0], cd)
    big[n:, :n] = np.outer(bd, K[0])
    big[n:, n:] = Ad
    guesses = np.linalg.eigvals(big)
    roots = []
    for g in guesses[np.argsort(-guesses.real)][:_CANDIDATES]:
        r = _newton(A0, BK, tau, complex(g))
        if r is not None and all(abs(r - q) > 1e-8 * (1.0 + abs(r)) for q in roots):
            roots.append(r)
    if not roots:
        raise ArithmeticError(f'no root of the delayed loop converged at v={v:g} m/s')
    roots = np.array(roots)
    return roots[np.argsort(-roots.real)]


def loop_growth_rate(params: CasterParams, v: float, gains: DamperGains,
                     actuator: Actuator, pade_order: int = PADE_ORDER) -> float:
    """Largest real part of the closed-loop roots at speed v [1/s]: > 0 is unstable."""
    return float(loop_roots(params, v, gains, actuator, pade_order)[0].real)


def loop_critical_speed(params: CasterParams, gains: DamperGains,
                        actuator: Actuator = Actuator(), v_min: float = SPEED_MIN_MPS,
                        v_max: float = SPEED_MAX_MPS,
                        pade_order: int = PADE_ORDER) -> HopfPoint | None:
    """Lowest speed above which straight running with the damper is unstable [m/s].

    As :func:`caster_sim.physics.stability.critical_speed` (same scan, same bisection):
    None if stable over [v_min, v_max], v_min if already unstable there.
    """
    def growth(v):
        return loop_growth_rate(params, v, gains, actuator, pade_order)

    if growth(v_min) > 0.0:
        v = v_min
    else:
        ups = [s for s, unstable in stability_boundaries(params, v_min, v_max, growth)
               if unstable]
        if not ups:
            return None
        v = ups[0]
    lead = loop_roots(params, v, gains, actuator, pade_order)[0]
    lead = lead.conjugate() if lead.imag < 0 else lead   # the pair's upper root
    return HopfPoint(speed=v, frequency_hz=abs(lead.imag) / (2.0 * math.pi),
                     eigenvalue=complex(lead))


@dataclass(frozen=True)
class DelayPoint:
    """One point of the delay study: delay [s] and the closed-loop Hopf point (or None)."""

    delay_s: float
    hopf: HopfPoint | None


def delay_study(params: CasterParams, gains: DamperGains, actuator: Actuator = Actuator(),
                delays=DELAYS_S) -> list[DelayPoint]:
    """Closed-loop critical speed against the loop delay (default 0 to 20 ms), one gain.

    ``actuator`` gives the bandwidth and limit; its delay is replaced by each of ``delays``.
    """
    return [DelayPoint(float(d), loop_critical_speed(
        params, gains, Actuator(actuator.torque_limit_nm, actuator.bandwidth_hz, d)))
        for d in delays]
