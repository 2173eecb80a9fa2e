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
and the wheel's rolling and sliding with terminal events) runs at every friction of the
grid, for each case, and at its lowest and highest speeds (REFERENCE_POINTS).
"""

import functools
import itertools

import numpy as np
import pytest

from caster_sim.physics import shimmy
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import H_MAX_DEFAULT, simulate

from tests.physics import reference_model as rm

# scheduled first (conftest.py): a group of a minute or more
pytestmark = pytest.mark.heavy

TOL = 1e-3
FINE = H_MAX_DEFAULT / 16
WINDOW_S = 3.0
MU_THETA = (0.0, 0.00128, 0.01, 0.05)
L_N = (0.015, 1.0)
CASES = (1, 4, 7)
SPEEDS = (0.05, 0.5, 1.5, 3.0, 7.0, 15.0)


def spectral_frequency(t, a) -> float:
    """Return the frequency [Hz] of the largest peak of the spectrum of ``a``.

    Hann window, the peak refined by a parabola through the log magnitudes of its three bins.
    """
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
    """The grid is not all decays: with N_W = W l_N, every mu_theta has runs that shimmy.

    With N_W = W (l_N = 1 m), mu_theta = 0.00128 has.
    """
    for mu_theta, l_N in [(m, 0.015) for m in MU_THETA] + [(0.00128, 1.0)]:
        assert sum(bool(_run(c, mu_theta, l_N, v)[0])
                   for c, v in itertools.product(CASES, SPEEDS)) >= 3, (mu_theta, l_N)


# Where friction changes the answer, and the corners of the grid: (case, speed, mu_theta,
# l_N, duration of the reference [s]). Every friction of the grid is here (mu_theta = 0
# with l_N = 1 m is the same model as with 15 mm; Table III's values are in
# test_reference.py), and the lowest and highest speeds at the strongest friction.
REFERENCE_POINTS = [
    (1, 1.6, 0.05, 0.015, 5.0),     # shimmy from 1.59 m/s (at 2 ms steps once 1.609)
    (1, 2.4, 0.00128, 1.0, 3.0),    # N_W = W: decays (once a spurious 15 Hz oscillation)
    (1, 3.0, 0.00128, 1.0, 5.0),    # N_W = W: shimmy
    (4, 3.543, 0.05, 0.015, 3.0),   # the verdict once flipped with the step size: decays
    (7, 7.0, 0.01, 0.015, 3.0),     # large trail, moderate friction: decays within 3 s
    (4, 1.5, 0.0, 0.015, 4.0),      # no swivel friction at all: dies out at 2.9 s
    (7, 15.0, 0.05, 0.015, 5.0),    # the highest speed, the strongest friction: shimmy
    (7, 15.0, 0.05, 1.0, 3.0),      # ... with N_W = W: decays
    (4, 7.0, 0.01, 1.0, 3.0),       # N_W = W, moderate friction: decays
    (1, 0.05, 0.05, 0.015, 3.0),    # the lowest speed, the strongest friction
]


@functools.lru_cache(maxsize=None)
def _ref(case, speed, mu_theta, l_N, duration):
    return rm.simulate_reference(rm.case_params(case, mu_theta=mu_theta, l_N=l_N), speed,
                                 duration=duration)


def _cycle(t, a):
    """(amplitude, frequency) of ``a`` over its last WINDOW_S."""
    last = t > t[-1] - WINDOW_S
    return rm.half_peak_to_peak(a[last]), spectral_frequency(t[last], a[last])


def _died_out(t, a, threshold=1.0):
    """Time of the last sample with |a| >= threshold [s] (the bench's 1 m/s^2)."""
    i = np.nonzero(np.abs(a) >= threshold)[0]
    return t[i[-1]] if i.size else np.nan


@pytest.mark.sweep
@pytest.mark.parametrize('case,speed,mu_theta,l_N,duration', REFERENCE_POINTS)
def test_against_reference(case, speed, mu_theta, l_N, duration):
    """The implementation against the reference, which runs only as long as the answer needs.

    Its cost is the shimmy. Where the implementation's 12 s run shimmies, its cycle over the
    last WINDOW_S of the shorter run is the developed one of 12 s (within 0.1 %) and the
    reference's (0.5 %); where it decays, the reference has died out (below the bench's
    1 m/s^2) half a second before its end, at the same time within 2 ms plus 1.5 % of the
    time since the hit (the collapse of a shimmy into sticking at 4 / 3.543 m/s / mu_theta
    0.05 comes 11 ms early at the default step, 1 %). Either verdict of the implementation
    fails where the reference does the other.
    """
    ref = _ref(case, speed, mu_theta, l_N, duration)
    params = CasterParams.from_case(case, mu_theta=mu_theta, l_N=l_N)
    imp, full = simulate(params, speed, duration), simulate(params, speed)
    t, a_ref, a_imp = ref['t'], ref['a_lateral'], imp.a_lateral
    # the hit response sample by sample, before phases can drift apart: 0.5 % of its
    # peak, 1 % where the swivel sticks through it (the small response of the slip's
    # relaxations, as in the test below)
    win = (t > 0.5) & (t <= 0.6)
    peak = np.abs(a_ref[win]).max()
    stuck = set(ref['friction'][win]) == {rm.STICK}
    assert np.abs(a_imp[win] - a_ref[win]).max() <= (1e-2 if stuck else 5e-3) * peak
    if _measures(full.t, full.a_lateral)[0]:
        got, developed = _cycle(t, a_imp), _cycle(full.t, full.a_lateral)
        assert got == pytest.approx(developed, rel=TOL)
        assert got == pytest.approx(_cycle(t, a_ref), rel=5e-3)
    else:
        t_ref = _died_out(t, a_ref)
        assert t_ref < t[-1] - 0.5   # below the bench's threshold for the last 0.5 s
        assert abs(_died_out(t, a_imp) - t_ref) <= 2e-3 + 1.5e-2 * (t_ref - 0.5)


def test_hit_response_at_strong_friction_converges_pointwise():
    """Case 4 at 1.5 times its critical speed with N_W = W and mu_theta = 0.05.

    The swivel sticks through the hit and the response is small (peak about 0.5 m/s^2), made
    of the relaxations of the rolling wheel's slip (time constant m_C v / K, about 57 us)
    that the pulse's start and end and the wheel's short sliding at the pulse's peak start.
    Sample by sample against the reference, relative to the response's own peak: within
    1 % at the default step, within 0.1 % at 16 times finer steps.
    """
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
