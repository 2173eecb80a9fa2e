"""Convergence: results depend neither on the step size nor on the output rate.

* h_max = 2e-3, 1e-3, 5e-4 s: for runs that shimmy, the amplitude (half peak-to-peak of
  a_lateral over the last second of 12 s) and the frequency (upward zero crossings) agree
  within 0.1 % with those of the finest step; for runs that decay, the amplitude over
  [0.6, 1.6] s within 0.1 %, the time the vibration dies out (last |a_lateral| >= 1 m/s^2)
  within one sample, and the whole record sample by sample within 1 % of its peak.
* dt_out = 2.5e-4 s against 1e-3 s: at the instants both have, the samples agree within
  0.1 % of the peak; and the amplitude and frequency of the 4 kHz record agree within
  0.1 % with those of the 1 kHz record.

Scenarios: cases 1 and 7 at 1.4 times their critical speed and case 7 at 15 m/s (shimmy,
the highest frequency and the highest speed), case 4 at 0.8 times its critical speed and
case 1 at 0.05 m/s (decay; the stiffest point of the range).
"""

import functools

import numpy as np
import pytest

from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import simulate

from tests.physics import reference_model as rm

TOL = 1e-3
H_MAX = (2e-3, 1e-3, 5e-4)


def _v(case, factor):
    return round(factor * rm.reference_critical_speed(case), 4)


SHIMMY = [(1, 1.4), (7, 1.4), (7, None)]  # None: 15 m/s
DECAY = [(4, 0.8), (1, None)]            # None: 0.05 m/s


def _speed(case, factor, default):
    return default if factor is None else _v(case, factor)


@functools.lru_cache(maxsize=None)
def _run(case, speed, h_max=1e-3, dt_out=1e-3):
    return simulate(CasterParams.from_case(case), speed, h_max=h_max, dt_out=dt_out)


def _measures(tr):
    last = tr.t > tr.t[-1] - 1.0
    a = tr.a_lateral[last]
    return rm.half_peak_to_peak(a), rm.upcrossing_frequency(tr.t[last], a)


@pytest.mark.parametrize('case,factor', SHIMMY)
def test_step_size_shimmy(case, factor):
    v = _speed(case, factor, 15.0)
    amp0, f0 = _measures(_run(case, v, h_max=H_MAX[-1]))
    assert amp0 > 10.0  # it shimmies
    for h in H_MAX[:-1]:
        amp, f = _measures(_run(case, v, h_max=h))
        assert amp == pytest.approx(amp0, rel=TOL), (h, amp, amp0)
        assert f == pytest.approx(f0, rel=TOL), (h, f, f0)


def _last_above(tr, threshold=1.0):
    i = np.nonzero(np.abs(tr.a_lateral) >= threshold)[0]
    return tr.t[i[-1]]


@pytest.mark.parametrize('case,factor', DECAY)
def test_step_size_decay(case, factor):
    v = _speed(case, factor, 0.05)
    fine = _run(case, v, h_max=H_MAX[-1])
    a0 = fine.a_lateral
    win = (fine.t > 0.6) & (fine.t <= 1.6)
    amp0, peak, t0 = rm.half_peak_to_peak(a0[win]), np.abs(a0).max(), _last_above(fine)
    assert amp0 > 2.0 and rm.half_peak_to_peak(a0[-1000:]) < 1e-3 * peak  # hit, then decay
    for h in H_MAX[:-1]:
        tr = _run(case, v, h_max=h)
        assert rm.half_peak_to_peak(tr.a_lateral[win]) == pytest.approx(amp0, rel=TOL), h
        assert abs(_last_above(tr) - t0) <= 1e-3 + TOL * (t0 - 0.5), h
        # sample by sample: looser (1 %), the fastest transients right after the hit are
        # where the steps differ most (0.6 % of the peak at 0.05 m/s with h_max = 2e-3)
        err = np.abs(tr.a_lateral - a0).max()
        assert err <= 10 * TOL * peak, (h, err, peak)


@pytest.mark.parametrize('case,factor', SHIMMY + DECAY)
def test_output_rate(case, factor):
    v = _speed(case, factor, 15.0 if (case, factor) in SHIMMY else 0.05)
    slow, fast = _run(case, v), _run(case, v, dt_out=2.5e-4)
    assert len(fast) == 4 * len(slow)
    common = fast.t[3::4]
    np.testing.assert_allclose(common, slow.t, rtol=0, atol=1e-9)
    peak = np.abs(slow.a_lateral).max()
    for name in ('a_lateral', 'theta', 'y_A', 'F_C'):
        s, f = getattr(slow, name), getattr(fast, name)[3::4]
        assert np.abs(f - s).max() <= TOL * np.abs(s).max(), name
    if (case, factor) in SHIMMY:
        amp_s, f_s = _measures(slow)
        amp_f, f_f = _measures(fast)
        assert amp_f == pytest.approx(amp_s, rel=TOL)
        assert f_f == pytest.approx(f_s, rel=TOL)
    else:
        assert peak > 2.0
