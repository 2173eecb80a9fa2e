"""The physics core against an independent reference: correctness, shown by tests.

The reference (``reference_model.py``) re-implements docs/model.md's equations in plain
Python and integrates them with scipy's ``solve_ivp`` (BDF since the swivel friction's
stick-slip phases end on events, whose search needs a dense output through the step
points, which LSODA's is not; before: LSODA, rtol 1e-10, per-component
atol 1e-13..1e-9), split at every input breakpoint. Its own accuracy was checked when the
test was written: on the [0.6, 1.6] s amplitude of case 7 at 8 m/s (177 m/s^2), LSODA at
rtol 1e-12, Radau at 1e-9 and BDF at 1e-10 agree with LSODA at 1e-10 to 1e-9, 2e-9 and
5e-8 relative; ``test_reference_solvers_agree`` keeps checking LSODA against Radau.

What is compared (everything recomputed live, nothing cached on disk):

* Runs that shimmy (above the critical speed): the amplitude (half peak-to-peak of the
  lateral acceleration ``a_lateral`` over the last second of a 5 s run with the default
  pendulum hit: the limit cycle is developed within 2.5 s of the hit, and the
  implementation's own cycle over that second and over the last second of 12 s agree
  within 0.1 %, checked here) and the frequency (mean rate of upward zero crossings of
  it, interpolated, with a Schmitt-trigger hysteresis) within 0.5 %; and the response to
  the hit itself (the first 100 ms, before the trajectories can drift apart in phase)
  sample by sample within 0.5 % of its peak, for the state, the slip angle, the cornering
  force and the forces at A.
* Runs that decay (below the critical speed): the last-second amplitude is ~0 in both, so
  it says nothing. Instead: the amplitude over [0.6, 1.6] s within 0.5 %; the time the
  vibration dies out (last sample with |a_lateral| >= 1 m/s^2, the bench's threshold)
  within one sample plus 0.5 % of the time since the hit; and the whole 12 s of
  ``a_lateral`` sample by sample within 1 % of its peak (a decaying run cannot drift in
  phase, so a direct comparison is well conditioned; 1 %, not 0.5 %, because single
  samples of the fast transients right after the hit are off by up to 0.6 % with the
  default h_max = 2e-3 s while the amplitudes agree to 0.05 %).

The speeds are 0.8 and 1.4 times the critical speed of the reference's own linearisation
(independent of ``stability.py``), so at least 10 % away from the threshold, plus the ends
of the validated range (0.05 and 15 m/s), plus runs that exercise the other inputs
(a swivel torque, a pulse of other sign, time and length, a speed ramp).
"""

import functools

import numpy as np
import pytest

from caster_sim.physics.inputs import HalfSinePulse
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import simulate

from tests.physics import reference_model as rm

# A worker per case: the tests of a case share its cached reference solutions
xdist_group_by = ('case',)
# scheduled first (conftest.py): the reference solutions: about 150 s of CPU, grouped by case
pytestmark = pytest.mark.heavy

REL_TOL = 5e-3          # the target: amplitude and frequency within 0.5 %
TRAJ_TOL = 1e-2         # sample by sample over a whole record: 1 % of its peak
DEFAULT_PULSE = (0.5, 20.0, 0.010)
THRESHOLD = 1.0         # m/s^2, the bench's "vibration continues" threshold
BELOW, ABOVE = 0.8, 1.4  # factors on the reference critical speed
# Duration of the runs that shimmy [s] (decays run 12 s): the reference's cost is the
# shimmy, whose limit cycle is developed within 2.5 s of the hit.
SHIMMY_S = 5.0

GRID = [(case, factor) for case in (1, 4, 7) for factor in (BELOW, ABOVE)]


def _speed(case, factor):
    return round(factor * rm.reference_critical_speed(case), 4)


def _duration(factor):
    return SHIMMY_S if factor == ABOVE else 12.0


def _last_second(t, a):
    """(amplitude, frequency) of ``a`` over the last second of the record."""
    last = t > t[-1] - 1.0
    return (rm.half_peak_to_peak(a[last]), rm.upcrossing_frequency(t[last], a[last]))


def _cycle_is_developed(case, speed, duration):
    """Check that the implementation's limit cycle is developed by the end of ``duration``.

    Over its last second, it is the one of a 12 s run (amplitude and frequency within
    0.1 %).
    """
    short, full = (simulate(CasterParams.from_case(case), speed, d) for d in (duration, 12.0))
    got, end = _last_second(short.t, short.a_lateral), _last_second(full.t, full.a_lateral)
    return all(_rel(x, y) <= 1e-3 for x, y in zip(got, end))


@functools.lru_cache(maxsize=None)
def _pair(case, speed, duration=12.0, pulse=DEFAULT_PULSE, torque=0.0):
    """Return (reference dict, implementation Trajectory) for one scenario, computed once.

    Once for the same arguments given the same way: lru_cache keys ``_pair(4, v)`` and
    ``_pair(4, v, 12.0)`` apart, so the tests of a scenario pass it alike.
    """
    ref = rm.simulate_reference(rm.case_params(case), speed, duration=duration, pulse=pulse,
                                torque=torque)
    imp = simulate(CasterParams.from_case(case), speed, duration=duration,
                   pulses=[HalfSinePulse(t_start=pulse[0], peak=pulse[1], duration=pulse[2])]
                   if pulse else [], torque=torque)
    return ref, imp


def _rel(a, b):
    return abs(a - b) / abs(b)


def _last_above(t, a, threshold=THRESHOLD):
    i = np.nonzero(np.abs(a) >= threshold)[0]
    return t[i[-1]] if i.size else np.nan


def test_reference_solvers_agree():
    """The reference itself: two unrelated stiff solvers agree.

    BDF (rtol 1e-10) and Radau (rtol 1e-9) agree on the hit response of case 7 at 1.4x
    critical (0.8 s).
    """
    p, v = rm.case_params(7), _speed(7, ABOVE)
    a = rm.simulate_reference(p, v, duration=0.8)
    b = rm.simulate_reference(p, v, duration=0.8, method='Radau', rtol=1e-9)
    for key in ('a_lateral', 'F_C'):
        assert np.abs(a[key] - b[key]).max() <= 1e-6 * np.abs(a[key]).max(), key
    assert np.all(np.abs(a['z'] - b['z']).max(axis=0) <= 1e-6 * np.abs(a['z']).max(axis=0))


def test_grid_speeds_are_away_from_the_threshold():
    for case, factor in GRID:
        vc = rm.reference_critical_speed(case)
        assert abs(_speed(case, factor) / vc - 1.0) >= 0.10


@pytest.mark.parametrize('case,factor', GRID)
def test_time_base_matches(case, factor):
    ref, imp = _pair(case, _speed(case, factor), _duration(factor))
    assert len(imp) == len(ref['t']) == round(1000 * _duration(factor))
    np.testing.assert_allclose(imp.t, ref['t'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(imp.speed, _speed(case, factor), rtol=1e-12)


@pytest.mark.parametrize('case', [1, 4, 7])
def test_shimmy_amplitude_and_frequency(case):
    ref, imp = _pair(case, _speed(case, ABOVE), SHIMMY_S)
    assert _cycle_is_developed(case, _speed(case, ABOVE), SHIMMY_S)
    t = ref['t']
    last = t > t[-1] - 1.0
    a_ref, a_imp = ref['a_lateral'][last], imp.a_lateral[last]
    amp_ref = rm.half_peak_to_peak(a_ref)
    # the reference really shimmies here: F_C saturates and the amplitude is large
    assert amp_ref > 10.0 and np.abs(ref['F_C']).max() == pytest.approx(0.34 * 57.7)
    amp_imp = rm.half_peak_to_peak(a_imp)
    f_ref = rm.upcrossing_frequency(t[last], a_ref)
    f_imp = rm.upcrossing_frequency(t[last], a_imp)
    assert _rel(amp_imp, amp_ref) <= REL_TOL, (amp_imp, amp_ref)
    assert _rel(f_imp, f_ref) <= REL_TOL, (f_imp, f_ref)


@pytest.mark.parametrize('case', [1, 4, 7])
def test_decay(case):
    ref, imp = _pair(case, _speed(case, BELOW), _duration(BELOW))  # as the grid's tests
    t = ref['t']
    a_ref, a_imp = ref['a_lateral'], imp.a_lateral
    win = (t > 0.6) & (t <= 1.6)
    amp_ref = rm.half_peak_to_peak(a_ref[win])
    assert amp_ref > 2.0  # the hit is felt
    assert _rel(rm.half_peak_to_peak(a_imp[win]), amp_ref) <= REL_TOL
    t_ref, t_imp = _last_above(t, a_ref), _last_above(t, a_imp)
    assert t_ref < 10.0  # it does die out in the reference
    assert abs(t_imp - t_ref) <= 1e-3 + REL_TOL * (t_ref - DEFAULT_PULSE[0]), (t_imp, t_ref)
    peak = np.abs(a_ref).max()
    err = np.abs(a_imp - a_ref).max()
    assert err <= TRAJ_TOL * peak, (err, peak)


# signals compared over the hit response; reference key -> Trajectory attribute
_SIGNALS = {
    'y_A': lambda ref: ref['z'][:, 0], 'theta': lambda ref: ref['z'][:, 1],
    'y_A_dot': lambda ref: ref['z'][:, 2], 'theta_dot': lambda ref: ref['z'][:, 3],
    'y_A_ddot': lambda ref: ref['y_A_ddot'], 'theta_ddot': lambda ref: ref['theta_ddot'],
    'beta': lambda ref: ref['beta'], 'F_C': lambda ref: ref['F_C'],
    'F_ay': lambda ref: ref['F_ay'], 'F_ax': lambda ref: ref['F_ax'],
    'a_lateral': lambda ref: ref['a_lateral'],
}


@pytest.mark.parametrize('case,factor', GRID)
def test_hit_response_sample_by_sample(case, factor):
    ref, imp = _pair(case, _speed(case, factor), _duration(factor))
    t = ref['t']
    win = (t > DEFAULT_PULSE[0]) & (t <= DEFAULT_PULSE[0] + 0.1)
    bad = {}
    for name, get in _SIGNALS.items():
        r = get(ref)[win]
        i = getattr(imp, name)[win]
        err, peak = np.abs(i - r).max(), np.abs(r).max()
        if not err <= REL_TOL * peak:
            bad[name] = (err, peak)
    assert not bad, f'max error vs peak over the first 100 ms after the hit: {bad}'
    before = t <= DEFAULT_PULSE[0]  # straight running until the hit: nothing moves
    assert np.all(np.abs(imp.theta[before]) < 1e-12) and np.all(np.abs(imp.y_A[before]) < 1e-12)


@pytest.mark.parametrize('case,factor', [(4, ABOVE)])
def test_accelerometer_frames(case, factor):
    """a_treadmill = (0, y_A_ddot); a_caster = (sin, cos) theta * y_A_ddot (docs/model.md)."""
    ref, imp = _pair(case, _speed(case, factor), _duration(factor))
    t = ref['t']
    win = (t > 0.5) & (t <= 0.6)
    ydd, th = ref['y_A_ddot'][win], ref['z'][win, 1]
    scale = np.abs(ydd).max()
    at, ac = imp.a_treadmill[win], imp.a_caster[win]
    assert at.shape == ac.shape == (win.sum(), 2)
    np.testing.assert_allclose(at[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(at[:, 1], ydd, rtol=0, atol=REL_TOL * scale)
    np.testing.assert_allclose(ac[:, 0], np.sin(th) * ydd, rtol=0,
                               atol=REL_TOL * np.abs(np.sin(th) * ydd).max())
    np.testing.assert_allclose(ac[:, 1], np.cos(th) * ydd, rtol=0, atol=REL_TOL * scale)


def test_lowest_speed():
    """At 0.05 m/s, the stiffest point of the range (contact time constant ~ 1 us), for 3 s.

    Measured as the decaying runs are.
    """
    ref, imp = _pair(1, 0.05, duration=3.0)
    t, a_ref, a_imp = ref['t'], ref['a_lateral'], imp.a_lateral
    win = (t > 0.6) & (t <= 1.6)
    amp_ref = rm.half_peak_to_peak(a_ref[win])
    assert amp_ref > 2.0
    assert _rel(rm.half_peak_to_peak(a_imp[win]), amp_ref) <= REL_TOL
    t_ref = _last_above(t, a_ref)
    assert t_ref < 2.5
    assert abs(_last_above(t, a_imp) - t_ref) <= 1e-3 + REL_TOL * (t_ref - DEFAULT_PULSE[0])
    peak = np.abs(a_ref).max()
    assert np.abs(a_imp - a_ref).max() <= TRAJ_TOL * peak
    bad = _compare_state(ref, imp)
    assert not bad, bad


def test_highest_speed():
    """At 15 m/s, case 7 (the largest trail, far above its threshold).

    Measured as the other runs that shimmy.
    """
    ref, imp = _pair(7, 15.0, SHIMMY_S)
    assert _cycle_is_developed(7, 15.0, SHIMMY_S)
    t = ref['t']
    last = t > t[-1] - 1.0
    amp_ref = rm.half_peak_to_peak(ref['a_lateral'][last])
    assert amp_ref > 10.0
    assert _rel(rm.half_peak_to_peak(imp.a_lateral[last]), amp_ref) <= REL_TOL
    assert _rel(rm.upcrossing_frequency(t[last], imp.a_lateral[last]),
                rm.upcrossing_frequency(t[last], ref['a_lateral'][last])) <= REL_TOL


def _compare_state(ref, imp, names=('theta', 'y_A', 'theta_dot', 'y_A_dot'), tol=TRAJ_TOL):
    bad = {}
    for name in names:
        r = _SIGNALS[name](ref)
        err, peak = np.abs(getattr(imp, name) - r).max(), np.abs(r).max()
        if not err <= tol * peak:
            bad[name] = (err, peak)
    return bad


def test_swivel_torque_and_other_pulse():
    """A constant swivel torque from t = 0 and a -15 N, 20 ms pulse at 0.3 s.

    Case 4, 1.5 m/s, below its threshold: the state over 3 s within 1 % of its peak, and the
    steady yaw offset the torque leaves within 0.5 %.
    """
    ref, imp = _pair(4, 1.5, duration=3.0, pulse=(0.3, -15.0, 0.020), torque=0.02)
    # the torque turns the caster to a steady yaw offset; that is in the reference too
    assert abs(ref['z'][-1, 1]) > 1e-6
    bad = _compare_state(ref, imp)
    assert not bad, bad
    assert _rel(imp.theta[-1], ref['z'][-1, 1]) <= REL_TOL


def test_speed_ramp():
    """Roller speed ramping 0.5 -> 1.2 m/s over [0.4, 2.4] s.

    Case 1 goes through its threshold at 0.69 m/s: yaw and deflection over 3 s within 1 % of
    their peaks (the run grows through the threshold, so small phase errors are amplified:
    0.9 % with the default h_max = 2e-3 s, 0.3 % with 1e-3 s), and the amplitude over the
    last 0.5 s (constant 1.2 m/s) within 0.5 %.
    """
    ramp = ((0.0, 0.4, 2.4), (0.5, 0.5, 1.2))
    ref, imp = _pair(1, ramp, duration=3.0)
    np.testing.assert_allclose(imp.speed, ref['speed'], rtol=1e-12)
    bad = _compare_state(ref, imp, names=('theta', 'y_A'))
    assert not bad, bad
    last = ref['t'] > 2.5
    amp_ref = rm.half_peak_to_peak(ref['a_lateral'][last])
    assert amp_ref > 10.0
    assert _rel(rm.half_peak_to_peak(imp.a_lateral[last]), amp_ref) <= REL_TOL
