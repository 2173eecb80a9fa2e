"""The swivel damper inside the compiled integrator (``simulate(..., gains, actuator)``).

Checked against independent references, never against numbers printed by the code:
1. gains zero: the open loop, bit for bit, whatever the actuator;
2. ideal actuator: velocity feedback g is the open loop with c_A + g, in time (against the
   reference's solve_ivp with c_A + g and with the damper in its own right-hand side) and
   at the linear critical speed (the hit decays just below it and shimmies just above);
3. a lagged, saturated PD damper against the reference with the lag as a fifth state;
4. a delayed damper against the reference's linear delay equation at small amplitude
   (hand-derived matrix, its own exponential integrator on a grid of the delay), and its
   convergence with the step size when the hit makes it nonlinear.
"""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from caster_sim.physics import shimmy
from caster_sim.physics.actuator import Actuator, DamperGains
from caster_sim.physics.closed_loop import loop_critical_speed
from caster_sim.physics.inputs import HalfSinePulse
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import simulate

from tests.physics import reference_model as rm

# scheduled first (conftest.py): a group of a minute or more
pytestmark = pytest.mark.heavy

TRAJ_TOL = 1e-2     # sample by sample: 1 % of the record's peak (as test_reference)


def _close(a, b, tol=TRAJ_TOL):
    return np.max(np.abs(a - b)) <= tol * np.max(np.abs(b))


@pytest.mark.parametrize('actuator', (Actuator(), Actuator(bandwidth_hz=30.0),
                                      Actuator(delay_s=0.004, torque_limit_nm=0.01)),
                         ids=('ideal', 'lag', 'delay+limit'))
def test_gain_zero_is_the_open_loop_bit_for_bit(actuator):
    p = CasterParams.from_case(4)
    opened = simulate(p, 1.5, duration=2.0)
    closed = simulate(p, 1.5, duration=2.0, gains=DamperGains(), actuator=actuator)
    for name in ('y_A', 'theta', 'theta_dot', 'y_A_ddot', 'F_C'):
        assert np.array_equal(getattr(opened, name), getattr(closed, name)), name
    assert not np.any(closed.torque)


@pytest.mark.parametrize('case, g, factor', ((1, 0.01, 0.8), (1, 0.01, 1.3), (4, 0.03, 1.3)))
def test_ideal_velocity_feedback_is_c_A_plus_g_in_time(case, g, factor):
    p = CasterParams.from_case(case)
    v = round(factor * loop_critical_speed(p, DamperGains(gain=g)).speed, 4)
    sim = simulate(p, v, duration=3.0, gains=DamperGains(gain=g))
    same = simulate(p.replace(c_A=p.c_A + g), v, duration=3.0)
    pr = rm.case_params(case)
    ref = rm.simulate_reference(dict(pr, c_A=pr['c_A'] + g), v, duration=3.0)
    ref_loop = rm.simulate_reference(pr, v, duration=3.0, damper={'gain': g})
    assert _close(sim.a_lateral, same.a_lateral, 1e-6)
    assert _close(ref_loop['a_lateral'], ref['a_lateral'], 1e-6)
    # against the reference as test_reference does: the response to the hit sample by
    # sample (its first 100 ms, before a growing shimmy can drift in phase) within 0.5 %
    # of its peak, and the amplitude of the last half second
    early = sim.t <= 0.6
    assert _close(sim.a_lateral[early], ref['a_lateral'][early], 5e-3)
    assert _close(sim.torque[early], ref_loop['torque'][early], 5e-3)
    late = sim.t > 2.5
    assert rm.half_peak_to_peak(sim.a_lateral[late]) == pytest.approx(
        rm.half_peak_to_peak(ref['a_lateral'][late]), rel=TRAJ_TOL, abs=1e-3)
    assert np.allclose(sim.torque, -g * sim.theta_dot, rtol=0.0, atol=1e-12)


@pytest.mark.parametrize('case, g', ((1, 0.005), (4, 0.02)))
def test_hit_decays_below_and_shimmies_above_the_closed_loop_critical_speed(case, g):
    p = CasterParams.from_case(case)
    gains = DamperGains(gain=g)
    v_c = loop_critical_speed(p, gains).speed
    assert v_c > loop_critical_speed(p, DamperGains()).speed
    verdicts = []
    for v in (0.9 * v_c, 1.1 * v_c):
        traj = simulate(p, v, gains=gains)
        verdicts.append(shimmy.judge(traj.t, traj.a_lateral, 0.5).shimmy)
    assert verdicts == [False, True]


def test_lagged_saturated_pd_damper_against_the_reference():
    case, v = 1, 1.5
    damper = {'gain': 0.02, 'yaw_gain': 0.3, 'limit': 0.02, 'bandwidth_hz': 40.0}
    # h_max 0.5 ms: the clip's kinks are not located as events; at the default 2 ms the
    # torque is within 1.1 % of the reference's, at 0.5 ms within 0.05 %
    sim = simulate(CasterParams.from_case(case), v, duration=2.0, h_max=5e-4,
                   gains=DamperGains(gain=damper['gain'], yaw_gain=damper['yaw_gain']),
                   actuator=Actuator(torque_limit_nm=damper['limit'],
                                     bandwidth_hz=damper['bandwidth_hz']))
    ref = rm.simulate_reference(rm.case_params(case), v, duration=2.0, damper=damper)
    assert np.max(np.abs(sim.torque)) == pytest.approx(damper['limit'], rel=0.05)  # it clips
    early = sim.t <= 0.6     # the shimmy grows: the hit's response, then the amplitude
    assert _close(sim.a_lateral[early], ref['a_lateral'][early], 5e-3)
    assert _close(sim.torque[early], ref['torque'][early], 5e-3)
    late = sim.t > 1.5
    assert rm.half_peak_to_peak(sim.a_lateral[late]) == pytest.approx(
        rm.half_peak_to_peak(ref['a_lateral'][late]), rel=5e-3)


def _linear_delayed(case, gains, tau, bandwidth_hz, v, z0, t_end, n_per_delay=40):
    """Return theta(t) of dz/dt = A z + b T, T = lag(K z(t - tau)), history held at z0.

    The reference's A and b (hand-derived matrix, finite-difference torque column).
    Exponential integrator: exact for the linear part, the delayed command linear over
    each step of tau / n_per_delay.
    """
    p = rm.case_params(case)
    A = rm.linear_matrix(p, v)
    h = 1e-4
    b = (rm.rhs(dict(p, mu_theta=0.0), v, np.zeros(4), T=h)
         - rm.rhs(dict(p, mu_theta=0.0), v, np.zeros(4), T=-h)) / (2 * h)
    K = np.array([0.0, -gains.yaw_gain, 0.0, -gains.gain])
    wb = 2 * math.pi * bandwidth_hz
    # x = [z, T]; input w = K z(t - tau) enters the lag
    M = np.zeros((5, 5))
    M[:4, :4] = A
    M[:4, 4] = b
    M[4, 4] = -wb
    B = np.zeros(5)
    B[4] = wb
    dt = tau / n_per_delay
    big = np.zeros((7, 7))
    big[:5, :5] = M
    big[:5, 5] = B
    big[5, 6] = 1.0
    E = expm(big * dt)
    phi, g1, g2 = E[:5, :5], E[:5, 5], E[:5, 6]
    n = int(round(t_end / dt))
    x = np.zeros((n + 1, 5))
    x[0, :4] = z0
    x[0, 4] = K @ z0

    def w(k):
        return K @ (x[k - n_per_delay, :4] if k >= n_per_delay else x[0, :4])

    for k in range(n):
        x[k + 1] = phi @ x[k] + g1 * w(k) + g2 * (w(k + 1) - w(k)) / dt
    return np.arange(n + 1) * dt, x[:, 1]


@pytest.mark.parametrize('tau, bandwidth_hz', ((0.005, 1e6), (0.008, 50.0)))
def test_delayed_damper_against_the_linear_delay_equation(tau, bandwidth_hz):
    case, v = 1, 1.0
    gains = DamperGains(gain=0.01, yaw_gain=0.05)
    z0 = np.array([0.0, 1e-4, 0.0, 0.0])
    p = CasterParams.from_case(case).replace(mu_theta=0.0)
    sim = simulate(p, v, duration=1.0, pulses=[], z0=z0, gains=gains,
                   actuator=Actuator(delay_s=tau, bandwidth_hz=bandwidth_hz))
    t, theta = _linear_delayed(case, gains, tau, bandwidth_hz, v, z0, 1.0)
    ref = np.interp(sim.t, t, theta)
    assert _close(sim.theta, ref, 5e-3)
    # the check can fail: the same damper without the delay is far from it
    undelayed = simulate(p, v, duration=1.0, pulses=[], z0=z0, gains=gains,
                         actuator=Actuator(bandwidth_hz=bandwidth_hz))
    assert not _close(undelayed.theta, ref, 5e-2)


def test_delayed_lagged_loop_converges_with_the_step_size():
    p = CasterParams.from_case(4)
    kw = dict(duration=1.5, gains=DamperGains(gain=0.02, yaw_gain=0.1),
              actuator=Actuator(delay_s=0.003, bandwidth_hz=80.0, torque_limit_nm=0.03),
              pulses=[HalfSinePulse()])
    runs = [simulate(p, 2.0, h_max=h, **kw) for h in (2e-3, 5e-4, 1.25e-4)]
    err_coarse = np.max(np.abs(runs[0].a_lateral - runs[2].a_lateral))
    err_fine = np.max(np.abs(runs[1].a_lateral - runs[2].a_lateral))
    peak = np.max(np.abs(runs[2].a_lateral))
    assert err_fine <= 5e-3 * peak
    assert err_fine < err_coarse
