"""The paper's findings hold in the simulated model (Ioi et al., Sec. IV-B, Fig. 13).

* "the vibration amplitude and frequency increase when the eccentric length of the caster
  becomes longer": shimmy frequency and amplitude (12 s runs with the default hit, measured
  over the last second) at 1.5 times each case's critical speed, over the cases.
* "The longer the eccentric length is, the larger the occurrence speed becomes
  nonlinearly": the critical (Hopf) speed of the linearisation, and the occurrence speed
  by the paper's own definition (the smallest speed at which the vibration continues for
  ten seconds after the hit; found by bisection with ``shimmy.judge``), grow with the
  eccentric length and faster than linearly: convex in it (second differences > 0 over the
  equally spaced cases) and v(7)/v(1) > e(7)/e(1) = 2.5.

The speeds at which the runs are made come from the reference's own linearisation, not
from ``stability.py``.

Known exception, kept visible as a strict xfail: the lateral-acceleration amplitude of case
7 is below that of case 6 at every matched relative speed from 1.05 to 2 times critical
(e.g. 208 vs 149 m/s^2 at 1.5x), in the implementation and identically in the independent
reference, so it is a property of the model as docs/model.md states it, not of the code.
Over the cases the paper plots (Figs. 10 to 12: cases 1, 4 and 7) the amplitude does grow.
"""

import functools
import importlib

import numpy as np
import pytest

from caster_sim.physics.params import TABLE_II, CasterParams
from caster_sim.physics.simulate import simulate
from caster_sim.physics.shimmy import judge

from tests.physics import reference_model as rm

CASES = tuple(range(1, 8))
FACTOR = 1.5
T_HIT = 0.5


def _e(case):
    return rm.PAPER_TABLE_II[case][0]


@functools.lru_cache(maxsize=None)
def _shimmy_measures(case):
    v = FACTOR * rm.reference_critical_speed(case)
    tr = simulate(CasterParams.from_case(case), v)
    verdict = judge(tr.t, tr.a_lateral, T_HIT)
    assert verdict is not None and verdict.shimmy, f'case {case} at {v:.3f} m/s must shimmy'
    last = tr.t > tr.t[-1] - 1.0
    return (rm.half_peak_to_peak(tr.a_lateral[last]),
            rm.upcrossing_frequency(tr.t[last], tr.a_lateral[last]))


def _increasing(x):
    return bool(np.all(np.diff(np.asarray(x, dtype=float)) > 0.0))


def _faster_than_linear(v):
    v = np.asarray(v, dtype=float)
    return bool(np.all(np.diff(v, 2) > 0.0)) and v[-1] / v[0] > _e(7) / _e(1)


def test_cases_are_equally_spaced_in_eccentric_length():
    """Precondition of 'convex = second differences > 0'."""
    e = np.array([TABLE_II[c][0] for c in CASES])
    np.testing.assert_allclose(np.diff(e), 0.005, rtol=1e-9)


def test_shimmy_frequency_grows_with_eccentric_length():
    f = [_shimmy_measures(c)[1] for c in CASES]
    assert _increasing(f), f


def test_shimmy_amplitude_grows_over_the_papers_plotted_cases():
    amp = [_shimmy_measures(c)[0] for c in (1, 4, 7)]
    assert _increasing(amp), amp


def test_shimmy_amplitude_grows_over_cases_1_to_6():
    amp = [_shimmy_measures(c)[0] for c in CASES[:-1]]
    assert _increasing(amp), amp


@pytest.mark.xfail(strict=True, reason='model property: a_lateral amplitude of case 7 < case 6 '
                   'at matched relative speeds (also in the independent reference)')
def test_shimmy_amplitude_grows_over_all_seven_cases():
    amp = [_shimmy_measures(c)[0] for c in CASES]
    assert _increasing(amp), amp


def test_critical_speed_grows_faster_than_linearly():
    stability = importlib.import_module('caster_sim.physics.stability')
    v = []
    for c in CASES:
        res = stability.critical_speed(CasterParams.from_case(c))
        assert res is not None, c
        v.append(res.speed)
    assert _increasing(v), v
    assert _faster_than_linear(v), v


def test_reference_critical_speed_grows_faster_than_linearly():
    v = [rm.reference_critical_speed(c) for c in CASES]
    assert _increasing(v) and _faster_than_linear(v), v


def _shimmies(params, v):
    tr = simulate(params, v)
    verdict = judge(tr.t, tr.a_lateral, T_HIT)
    assert verdict is not None
    return verdict.shimmy


def _occurrence_speed(case, rel=2e-3):
    """Bisection for the smallest speed with the paper's ten-second shimmy (geometric)."""
    params = CasterParams.from_case(case)
    vc = rm.reference_critical_speed(case)
    lo, hi = 0.7 * vc, 1.3 * vc
    assert not _shimmies(params, lo) and _shimmies(params, hi), case
    while hi / lo - 1.0 > rel:
        mid = (lo * hi) ** 0.5
        if _shimmies(params, mid):
            hi = mid
        else:
            lo = mid
    return hi


def test_occurrence_speed_grows_faster_than_linearly():
    v = [_occurrence_speed(c) for c in CASES]
    assert _increasing(v), v
    assert _faster_than_linear(v), v
