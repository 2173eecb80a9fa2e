"""Linear theory: correctness, shown by tests.

1. The reference's hand-derived linearisation (``reference_model.linear_matrix``) is the
   Jacobian of the reference's nonlinear right-hand side (central finite differences), so
   the reference is consistent with itself.
2. ``stability.linear_matrix`` is that same Jacobian: with friction off, and with the
   default friction (docs/model.md: the x rolling friction enters as F_x = -mu_R W, the
   Coulomb moment and the y rolling friction are left out of the linearisation).
3. ``stability.eigenvalues`` and ``stability.critical_speed`` agree with the reference's
   eigenvalues and critical speed.
4. The nonlinear simulation at small amplitude (a 1 mN pulse, so F_C stays far below its
   saturation; mu_theta = mu_R = 0 so the model is smooth) grows or decays at the rate and
   oscillates at the frequency of the leading eigenvalue, at 0.9 and 1.1 times the
   critical speed (growth rate within 2 %, frequency within 0.2 %). The growth rate is
   the least-squares slope of log |peak| of a_lateral over [1.5, 8] s, each peak refined by
   a parabola through its three samples (the fast real modes have died out by 1.5 s).
"""

import importlib
import math

import numpy as np
import pytest

from caster_sim.physics.inputs import HalfSinePulse
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import simulate
from caster_sim.physics.shimmy import dominant_frequency, envelope_rate

from tests.physics import reference_model as rm

FRICTION_OFF = {'mu_theta': 0.0, 'mu_R': 0.0}
SPEEDS = (0.3, 1.0, 3.0, 10.0)


@pytest.fixture(scope='module')
def stability():
    # not importorskip: the module is part of the physics core, its absence is a failure
    return importlib.import_module('caster_sim.physics.stability')


def _assert_matrix_close(A, B, rtol):
    """Assert two matrices agree entry by entry, relative to the entry.

    Plus 1e-12 of the row's largest entry, for the exact zeros.
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    assert A.shape == B.shape == (4, 4)
    scale = np.abs(B).max(axis=1, keepdims=True)
    err = np.abs(A - B) / (np.abs(B) + 1e-12 * scale)
    assert err.max() <= rtol, f'max relative error {err.max():.3g}\n{A}\n{B}'


@pytest.mark.parametrize('case', [1, 4, 7])
@pytest.mark.parametrize('friction', ['off', 'default'])
def test_reference_linearisation_is_its_jacobian(case, friction):
    over = FRICTION_OFF if friction == 'off' else {'mu_theta': 0.0}
    p = rm.case_params(case, **over)
    for v in SPEEDS:
        _assert_matrix_close(rm.linear_matrix(p, v), rm.jacobian_fd(p, v), 1e-7)


def test_reference_jacobian_sees_the_friction():
    """Guard for the test above: rolling friction changes the Jacobian (mu_R W r_a/I_C)."""
    p0, p1 = rm.case_params(7, **FRICTION_OFF), rm.case_params(7, mu_theta=0.0)
    d = rm.jacobian_fd(p1, 1.0) - rm.jacobian_fd(p0, 1.0)
    expected = -p1['r_a'] * p1['mu_R'] * p1['W'] / p1['I_C']
    assert d[3, 1] == pytest.approx(expected, rel=1e-4)


@pytest.mark.parametrize('case', [1, 4, 7])
def test_linear_matrix_friction_off(stability, case):
    params = CasterParams.from_case(case, **FRICTION_OFF)
    p = rm.case_params(case, **FRICTION_OFF)
    for v in SPEEDS:
        _assert_matrix_close(stability.linear_matrix(params, v), rm.jacobian_fd(p, v), 1e-7)


@pytest.mark.parametrize('case', [1, 4, 7])
def test_linear_matrix_default_friction(stability, case):
    """Default parameters: the Coulomb moment is left out (docs/model.md), mu_R is in."""
    params = CasterParams.from_case(case)
    p = rm.case_params(case, mu_theta=0.0)
    for v in SPEEDS:
        _assert_matrix_close(stability.linear_matrix(params, v), rm.jacobian_fd(p, v), 1e-7)


@pytest.mark.parametrize('case', [1, 7])
def test_linear_matrix_rolling_friction_term(stability, case):
    """The x rolling friction's share, -r_a mu_R W / I_C in d(theta_ddot)/d(theta).

    It is 1e-5 of that entry: check it by difference, where it is not drowned by the
    cornering term.
    """
    p = CasterParams.from_case(case)
    d = stability.linear_matrix(p, 2.0) - stability.linear_matrix(p.replace(mu_R=0.0), 2.0)
    share = -p.r_a * p.mu_R * p.W / p.I_C
    assert d[3, 1] == pytest.approx(share, rel=1e-6)
    assert d[2, 1] == pytest.approx(p.r_a * share, rel=1e-6)
    d[3, 1] = d[2, 1] = 0.0
    assert np.abs(d).max() <= 1e-9


@pytest.mark.parametrize('case', [1, 7])
def test_eigenvalues(stability, case):
    params = CasterParams.from_case(case)
    speeds = np.array([0.05, 0.5, 2.0, 15.0])
    lam = np.asarray(stability.eigenvalues(params, speeds))
    assert lam.shape == (4, 4) and np.iscomplexobj(lam)
    for row, v in zip(lam, speeds):
        ref = np.linalg.eigvals(rm.linear_matrix(rm.case_params(case), v))
        # match each reference eigenvalue to the nearest one (any order is allowed)
        for r in ref:
            assert np.min(np.abs(row - r)) <= 1e-7 * abs(r), (v, row, ref)


@pytest.mark.parametrize('case', range(1, 8))
def test_critical_speed(stability, case):
    res = stability.critical_speed(CasterParams.from_case(case))
    vc, f = rm.critical_speed(rm.case_params(case))
    assert res is not None
    assert res.speed == pytest.approx(vc, rel=1e-4)
    assert res.frequency_hz == pytest.approx(f, rel=1e-4)
    lam = complex(res.eigenvalue)
    assert abs(lam.real) <= 1e-3 * abs(lam.imag)
    assert abs(lam.imag) / (2 * math.pi) == pytest.approx(f, rel=1e-4)


def test_critical_speed_none_when_always_stable(stability):
    """Strong swivel damping: stable over the whole range, so there is no Hopf speed."""
    assert rm.critical_speed(rm.case_params(1, c_A=1.0)) is None  # guard: reference agrees
    assert stability.critical_speed(CasterParams.from_case(1, c_A=1.0)) is None


# ---- small-amplitude nonlinear simulation against the eigenvalue ---------------------------

SMALL = [(case, k) for case in (1, 4, 7) for k in (0.9, 1.1)]


def _small_run(case, k, keep=False):
    v = k * rm.reference_critical_speed(case, **FRICTION_OFF)
    params = CasterParams.from_case(case, **FRICTION_OFF)
    tr = simulate(params, v, duration=8.0,
                  pulses=[HalfSinePulse(t_start=0.5, peak=1.0e-3, duration=0.010)])
    # linear regime: the cornering force stays far from its saturation mu_S W = 19.6 N
    assert np.abs(tr.F_C).max() < 0.1 * params.F_Cmax
    w = tr.t > 1.5
    out = (v, rm.peak_growth_rate(tr.t[w], tr.a_lateral[w]),
           rm.upcrossing_frequency(tr.t[w], tr.a_lateral[w]))
    return out + (tr,) if keep else out


def _check(sigma, freq, lam):
    assert np.sign(sigma) == np.sign(lam.real)
    assert sigma == pytest.approx(lam.real, rel=0.02)
    assert freq == pytest.approx(abs(lam.imag) / (2 * math.pi), rel=0.002)


@pytest.mark.parametrize('case,k', SMALL)
def test_small_amplitude_matches_reference_eigenvalue(case, k):
    v, sigma, freq = _small_run(case, k)
    _check(sigma, freq, rm.leading_eigenvalue(rm.case_params(case, **FRICTION_OFF), v))


@pytest.mark.parametrize('case,k', SMALL)
def test_small_amplitude_matches_stability_eigenvalue(stability, case, k):
    """Also with the bench's own measures, shimmy.envelope_rate and dominant_frequency."""
    v, sigma, freq, tr = _small_run(case, k, keep=True)
    params = CasterParams.from_case(case, **FRICTION_OFF)
    lam = np.linalg.eigvals(stability.linear_matrix(params, v))
    lead = complex(lam[np.argmax(lam.real)])
    _check(sigma, freq, lead)
    w = tr.t > 1.5
    _check(envelope_rate(tr.t[w], tr.a_lateral[w]),
           dominant_frequency(tr.t[w], tr.a_lateral[w]), lead)
