"""The swivel damper in the loop: linear critical speed with actuator lag and delay.

Checked against independent references, never against numbers printed by the code:
1. the torque input column is the finite-difference derivative of the reference's
   nonlinear right-hand side with respect to T;
2. with an ideal actuator, velocity feedback g is the open loop with c_A + g
   (``stability.critical_speed`` and the reference's own scan);
3. with a delay (and a lag) the crossing found is a root of the exact characteristic
   function on the imaginary axis, built from the reference's hand-derived matrix and
   e^{-i omega tau} itself (no Pade), and it does not move with the Pade order;
4. a time-domain integration of the linear delay equation (the reference's matrix, its
   own RK4 on a delay grid) decays below and grows above the critical speed.
"""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from caster_sim.physics.actuator import Actuator, ActuatorLine, DamperGains
from caster_sim.physics.closed_loop import (
    DELAYS_S, delay_study, loop_critical_speed, torque_column)
from caster_sim.physics.params import CasterParams, ParameterError
from caster_sim.physics.stability import critical_speed

from tests.physics import reference_model as rm

CASE = 1


def _ref_torque_column(p, v, h=1e-4):
    """Return d(dz/dt)/dT of the reference at straight running, swivel Coulomb friction off.

    The friction is left out of the linearisation (docs/model.md), and at rest it would hold
    the swivel.
    """
    z = np.zeros(4)
    p = dict(p, mu_theta=0.0)
    return (rm.rhs(p, v, z, T=h) - rm.rhs(p, v, z, T=-h)) / (2.0 * h)


def _ref_loop_function(case, gains, actuator, v, omega):
    """1 - G(i omega) e^{-i omega tau} K (i omega I - A)^{-1} b with the reference's A, b."""
    p = rm.case_params(case)
    A = rm.linear_matrix(p, v)
    b = _ref_torque_column(p, v)
    s = 1j * omega
    lag = 1.0 if not actuator.has_lag else actuator.omega_b / (s + actuator.omega_b)
    K = np.array([0.0, -gains.yaw_gain, 0.0, -gains.gain])
    return 1.0 - lag * np.exp(-s * actuator.delay_s) * (K @ np.linalg.solve(s * np.eye(4) - A, b))


@pytest.mark.parametrize('v', (0.3, 1.0, 5.0))
def test_torque_column_is_the_reference_derivative(v):
    p = CasterParams.from_case(CASE)
    ref = _ref_torque_column(rm.case_params(CASE), v)
    assert np.allclose(torque_column(p), ref, rtol=1e-7, atol=0.0)


@pytest.mark.parametrize('case', (1, 4, 7))
@pytest.mark.parametrize('g', (0.002, 0.01, 0.05))
def test_ideal_velocity_feedback_is_added_damping(case, g):
    p = CasterParams.from_case(case)
    closed = loop_critical_speed(p, DamperGains(gain=g))
    opened = critical_speed(p.replace(c_A=p.c_A + g))
    ref = rm.critical_speed(rm.case_params(case, c_A=rm.case_params(case)['c_A'] + g))
    if opened is None:      # the added damping makes straight running stable up to 15 m/s
        assert closed is None and ref is None
        return
    assert closed is not None and ref is not None
    assert closed.speed == pytest.approx(opened.speed, rel=1e-9)
    assert closed.frequency_hz == pytest.approx(opened.frequency_hz, rel=1e-9)
    assert closed.speed == pytest.approx(ref[0], rel=1e-6)
    # and the damper does raise the critical speed
    assert closed.speed > critical_speed(p).speed


@pytest.mark.parametrize('actuator', (Actuator(delay_s=0.004), Actuator(delay_s=0.015),
                                      Actuator(bandwidth_hz=40.0),
                                      Actuator(bandwidth_hz=60.0, delay_s=0.008)),
                         ids=('4ms', '15ms', 'lag40Hz', 'lag60Hz+8ms'))
def test_delayed_crossing_is_an_exact_root_and_order_independent(actuator):
    p = CasterParams.from_case(CASE)
    gains = DamperGains(gain=0.01, yaw_gain=0.05)
    hopf = [loop_critical_speed(p, gains, actuator, pade_order=n) for n in (4, 8, 12)]
    assert all(h is not None for h in hopf)
    for h in hopf[1:]:
        assert h.speed == pytest.approx(hopf[0].speed, rel=1e-8)
    h = hopf[1]
    assert abs(h.eigenvalue.real) < 1e-6 * abs(h.eigenvalue.imag)
    omega = 2.0 * math.pi * h.frequency_hz
    assert abs(_ref_loop_function(CASE, gains, actuator, h.speed, omega)) < 1e-7
    # the exact function is far from zero a little off the crossing: the check can fail
    assert abs(_ref_loop_function(CASE, gains, actuator, h.speed, 1.05 * omega)) > 1e-3


def _dde_amplitude_ratio(case, gains, tau, v, t_end=3.0, n_per_delay=40):
    """|theta| over the last 0.5 s / over [1, 1.5] s of dz/dt = A z + b K z(t - tau).

    Exponential integrator (the caster's fast real modes make explicit steps unstable):
    exact for A, with the delayed term linear over each step of tau / n_per_delay.
    """
    p = rm.case_params(case)
    A = rm.linear_matrix(p, v)
    bK = np.outer(_ref_torque_column(p, v), [0.0, -gains.yaw_gain, 0.0, -gains.gain])
    dt = tau / n_per_delay
    big = np.zeros((12, 12))
    big[:4, :4] = A
    big[:4, 4:8] = np.eye(4)
    big[4:8, 8:] = np.eye(4)
    E = expm(big * dt)
    phi, g1, g2 = E[:4, :4], E[:4, 4:8], E[:4, 8:]
    n = int(round(t_end / dt))
    z = np.zeros((n + 1, 4))
    z[0] = [0.0, 1e-3, 0.0, 0.0]
    for k in range(n):
        # z(t - tau) at both ends of the step, zero before the start (history at rest)
        w0 = bK @ z[k - n_per_delay] if k >= n_per_delay else np.zeros(4)
        w1 = bK @ z[k + 1 - n_per_delay] if k + 1 >= n_per_delay else np.zeros(4)
        z[k + 1] = phi @ z[k] + g1 @ w0 + g2 @ (w1 - w0) / dt
    t = np.arange(n + 1) * dt
    amp = np.abs(z[:, 1])
    return amp[t > t_end - 0.5].max() / amp[(t > 1.0) & (t < 1.5)].max()


def test_delayed_loop_decays_below_and_grows_above_the_critical_speed():
    tau = 0.01
    gains = DamperGains(gain=0.01)
    h = loop_critical_speed(CasterParams.from_case(CASE), gains, Actuator(delay_s=tau))
    assert _dde_amplitude_ratio(CASE, gains, tau, 0.97 * h.speed) < 0.8
    assert _dde_amplitude_ratio(CASE, gains, tau, 1.03 * h.speed) > 1.25


def test_delay_study_spans_0_to_20_ms_and_starts_at_the_ideal_damper():
    p = CasterParams.from_case(CASE)
    gains = DamperGains(gain=0.01)
    study = delay_study(p, gains, delays=DELAYS_S[::5])
    assert [d.delay_s for d in study] == pytest.approx([0.0, 0.005, 0.01, 0.015, 0.02])
    assert DELAYS_S[0] == 0.0 and DELAYS_S[-1] == pytest.approx(0.02)
    assert study[0].hopf.speed == pytest.approx(
        critical_speed(p.replace(c_A=p.c_A + 0.01)).speed, rel=1e-9)
    # a long enough delay undoes the damper (and more): velocity feedback turns destabilising
    assert study[-1].hopf.speed < critical_speed(p).speed


@pytest.mark.parametrize('kwargs, words', (
    ({'delay_s': 0.2}, ('delay_s=0.2', '0.1')),
    ({'delay_s': -1e-3}, ('delay_s=-0.001', '[0,')),
    ({'bandwidth_hz': 0.0}, ('bandwidth_hz=0', '(0,')),
    ({'torque_limit_nm': float('nan')}, ('torque_limit_nm=nan', 'not finite')),
    ({'torque_limit_nm': 'x'}, ("torque_limit_nm='x'", 'not a number')),
))
def test_bad_actuator_parameters_name_value_and_limit(kwargs, words):
    with pytest.raises(ParameterError) as err:
        Actuator(**kwargs)
    assert all(w in str(err.value) for w in words), str(err.value)


def test_bad_gains_name_value_and_limit():
    with pytest.raises(ParameterError, match=r'gain=-0\.1 .*\[0, 100\]'):
        DamperGains(gain=-0.1)
    with pytest.raises(ParameterError, match=r'yaw_gain=inf'):
        DamperGains(yaw_gain=math.inf)


def test_command_saturates_at_the_limit():
    gains = DamperGains(gain=0.5, yaw_gain=2.0)
    assert gains.command(0.01, -0.2) == pytest.approx(0.1 - 0.02)
    assert gains.command(0.0, -10.0, limit=1.5) == 1.5
    assert gains.command(0.0, 10.0, limit=1.5) == -1.5


def _continuous_mean(times_u, wb, tau, t0, t1, n=1000):
    """Return the mean over [t0, t1] of T(t), the lag's response to u(t - tau).

    u is a sum of delayed steps; the midpoint rule on n cells whose edges fall on the delayed
    switches.
    """
    t = t0 + (np.arange(n) + 0.5) * (t1 - t0) / n
    T = np.zeros_like(t)
    prev = 0.0
    for ts, u in times_u:
        s = np.clip(t - ts - tau, 0.0, None)
        resp = (s > 0) * (1.0 - (np.exp(-wb * s) if math.isfinite(wb) else 0.0))
        T += (u - prev) * resp
        prev = u
    return T.mean()


@pytest.mark.parametrize('actuator', (Actuator(), Actuator(delay_s=0.0023),
                                      Actuator(bandwidth_hz=80.0),
                                      Actuator(bandwidth_hz=80.0, delay_s=0.0037),
                                      Actuator(bandwidth_hz=80.0, delay_s=0.002,
                                               torque_limit_nm=0.6)),
                         ids=('ideal', 'delay', 'lag', 'lag+delay', 'limit'))
def test_actuator_line_is_the_continuous_actuator(actuator):
    period = 1e-3
    line = ActuatorLine(actuator, period)
    commands = [1.0] * 5 + [-0.5] * 7 + [2.0] * 8
    lim = actuator.torque_limit_nm
    steps = [(k * period, min(max(u, -lim), lim)) for k, u in enumerate(commands)]
    for k, u in enumerate(commands):
        got = line.step(u)
        want = _continuous_mean(steps[:k + 1], actuator.omega_b, actuator.delay_s,
                                k * period, (k + 1) * period)
        assert got == pytest.approx(want, abs=2e-6), k
        assert abs(got) <= lim


def test_actuator_line_refuses_a_bad_period():
    with pytest.raises(ParameterError, match='period=0'):
        ActuatorLine(Actuator(), 0.0)
