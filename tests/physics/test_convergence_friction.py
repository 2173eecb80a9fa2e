"""Convergence at every swivel friction of the model's range (Coulomb stick-slip).

The swivel's Coulomb moment switches between slipping either way and sticking
(docs/model.md); the integrator locates those switches as events. What must hold over
mu_theta in {0, 0.00128, 0.01, 0.05}, N_W = W l_N with l_N in {0.015, 1.0} m, cases 1, 4
and 7 and speeds 0.05 to 15 m/s: the default step (h_max = 2 ms) and one 16 times finer
give the same verdict (the paper's ten-second criterion after the hit), and for runs that
shimmy the same amplitude and frequency within 0.1 %.

Amplitude: half peak-to-peak of a_lateral over the last 3 s of 12 s; frequency: the peak
of its spectrum over the same 3 s (Hann window, interpolated). Three seconds, not one:
at 15 m/s some oscillations are modulated (case 1: several zero crossings per period;
case 7 with mu_theta = 0.05: the one-second amplitude moves by 0.6 % from one second to
the next), so a one-second measure depends on where the modulation is at the end.

The independent reference (reference_model.py, which integrates the friction's phases
with terminal events) runs at a representative set of strong-friction points.
"""

import functools
import itertools

import numpy as np
import pytest

from caster_sim.physics import shimmy
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import H_MAX_DEFAULT, simulate

from tests.physics import reference_model as rm

TOL = 1e-3
FINE = H_MAX_DEFAULT / 16
WINDOW_S = 3.0
MU_THETA = (0.0, 0.00128, 0.01, 0.05)
L_N = (0.015, 1.0)
CASES = (1, 4, 7)
SPEEDS = (0.05, 0.5, 1.5, 3.0, 7.0, 15.0)


def spectral_frequency(t, a) -> float:
    """Frequency of the largest peak of the spectrum of ``a`` [Hz] (Hann window, the peak
    refined by a parabola through the log magnitudes of its three bins)."""
    x = np.asarray(a, dtype=float)
    x = (x - x.mean()) * np.hanning(x.size)
    mag = np.log(np.abs(np.fft.rfft(x)) + 1e-300)
    k = int(np.argmax(mag[1:-1])) + 1
    d = 0.5 * (mag[k - 1] - mag[k + 1]) / (mag[k - 1] - 2.0 * mag[k] + mag[k + 1])
    return (k + d) / (x.size * (t[1] - t[0]))


def _measures(t, a):
    """(verdict, amplitude, frequency) of a 12 s run hit at 0.5 s."""
    verdict = shimmy.judge(t, a, 0.5).shimmy
    if not verdict:
        return verdict, None, None
    last = t > t[-1] - WINDOW_S
    return verdict, rm.half_peak_to_peak(a[last]), spectral_frequency(t[last], a[last])


@functools.lru_cache(maxsize=None)
def _run(case, mu_theta, l_N, speed, h_max=H_MAX_DEFAULT):
    tr = simulate(CasterParams.from_case(case, mu_theta=mu_theta, l_N=l_N), speed,
                  h_max=h_max)
    return _measures(tr.t, tr.a_lateral)


def _agree(a, b):
    return a[0] == b[0] and (not a[0] or (a[1] == pytest.approx(b[1], rel=TOL)
                                          and a[2] == pytest.approx(b[2], rel=TOL)))


def test_spectral_frequency_measures_a_known_sine():
    t = np.arange(1, 3001) * 1e-3
    a = 3.0 * np.sin(2 * np.pi * 27.3 * t) + 0.5 * np.sin(2 * np.pi * 81.9 * t)
    assert spectral_frequency(t, a) == pytest.approx(27.3, rel=2e-3)


@pytest.mark.sweep
@pytest.mark.parametrize('mu_theta,l_N', list(itertools.product(MU_THETA, L_N)))
def test_step_size_over_friction_cases_and_speeds(mu_theta, l_N):
    bad = {}
    for case, v in itertools.product(CASES, SPEEDS):
        coarse, fine = _run(case, mu_theta, l_N, v), _run(case, mu_theta, l_N, v, FINE)
        assert fine[0] is not None  # every run lasts for a verdict
        if not _agree(coarse, fine):
            bad[(case, v)] = (coarse, fine)
    assert not bad, f'default step vs 16 times finer (verdict, amplitude, frequency): {bad}'


def test_sweep_holds_shimmy_at_every_friction_reading():
    """The grid is not all decays: with N_W = W l_N, every mu_theta has runs that shimmy;
    with N_W = W (l_N = 1 m), mu_theta = 0.00128 has."""
    for mu_theta, l_N in [(m, 0.015) for m in MU_THETA] + [(0.00128, 1.0)]:
        assert sum(bool(_run(c, mu_theta, l_N, v)[0])
                   for c, v in itertools.product(CASES, SPEEDS)) >= 3, (mu_theta, l_N)


# Where friction changes the answer: (case, speed, mu_theta, l_N, duration [s]).
REFERENCE_POINTS = [
    (1, 1.6, 0.05, 0.015, 12.0),    # shimmy from 1.59 m/s (at 2 ms steps once 1.609)
    (1, 2.4, 0.00128, 1.0, 12.0),   # N_W = W: decays (once a spurious 15 Hz oscillation)
    (1, 3.0, 0.00128, 1.0, 12.0),   # N_W = W: shimmy
    (4, 3.543, 0.05, 0.015, 12.0),  # the verdict once flipped with the step size
    (7, 7.0, 0.01, 0.015, 12.0),    # large trail, moderate friction: shimmy
    (4, 1.5, 0.0, 0.015, 3.0),      # no swivel friction at all: decay
]


@functools.lru_cache(maxsize=None)
def _ref(case, speed, mu_theta, l_N, duration):
    return rm.simulate_reference(rm.case_params(case, mu_theta=mu_theta, l_N=l_N), speed,
                                 duration=duration)


@pytest.mark.sweep
@pytest.mark.parametrize('case,speed,mu_theta,l_N,duration', REFERENCE_POINTS)
def test_against_reference(case, speed, mu_theta, l_N, duration):
    ref = _ref(case, speed, mu_theta, l_N, duration)
    imp = simulate(CasterParams.from_case(case, mu_theta=mu_theta, l_N=l_N), speed,
                   duration)
    t, a_ref, a_imp = ref['t'], ref['a_lateral'], imp.a_lateral
    # the hit response sample by sample, before phases can drift apart (0.5 % of peak)
    win = (t > 0.5) & (t <= 0.6)
    peak = np.abs(a_ref[win]).max()
    assert np.abs(a_imp[win] - a_ref[win]).max() <= 5e-3 * peak
    if duration >= 12.0:
        v_ref, v_imp = _measures(t, a_ref), _measures(imp.t, a_imp)
        assert v_ref[0] == v_imp[0], (v_ref, v_imp)
        if v_ref[0]:
            assert v_imp[1] == pytest.approx(v_ref[1], rel=5e-3)
            assert v_imp[2] == pytest.approx(v_ref[2], rel=5e-3)
    else:   # a decay: the whole record sample by sample within 1 % of the hit's peak
        assert rm.half_peak_to_peak(a_ref[-500:]) < 0.1 * peak
        assert np.abs(a_imp - a_ref).max() <= 1e-2 * peak


def test_hit_response_at_strong_friction_converges_pointwise():
    """Case 4 at 1.5 times its critical speed with N_W = W and mu_theta = 0.05: the swivel
    sticks through the hit and the response is small (peak about 0.5 m/s^2), made of the
    relaxations of the rolling wheel's slip (time constant m_C v / K, about 57 us) that
    the pulse's start and end and the wheel's short sliding at the pulse's peak start.
    Sample by sample against the reference, relative to the response's own peak: within
    1 % at the default step, within 0.1 % at 16 times finer steps."""
    case, mu_theta, l_N = 4, 0.05, 1.0
    speed = 1.5 * rm.reference_critical_speed(case)
    ref = _ref(case, speed, mu_theta, l_N, 1.5)
    hit = ref['t'] > 0.5
    a_ref = ref['a_lateral'][hit]
    peak = np.abs(a_ref).max()
    assert 0.3 < peak < 1.0   # the small response this test is about
    params = CasterParams.from_case(case, mu_theta=mu_theta, l_N=l_N)
    for h_max, tol in ((H_MAX_DEFAULT, 1e-2), (FINE, 1e-3)):
        a_imp = simulate(params, speed, 1.5, h_max=h_max).a_lateral[hit]
        err = np.abs(a_imp - a_ref).max() / peak
        assert err <= tol, f'h_max={h_max} s: {100 * err:.3f} % of the peak {peak:.3f} m/s^2'
