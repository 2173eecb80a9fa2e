"""The closed-form Hopf crossing and the design variables, against independent references.

1. The critical speed of :mod:`caster_sim.physics.hopf` (Routh-Hurwitz, vectorised) equals
   the reference model's (its own hand-derived linearisation, eigenvalues, brentq) at the
   seven Table II cases and at designs off the table; its frequency too.
2. The 2-D map by continuation equals the reference at sample designs of the grid, and has
   the same stable set as the full scan of every design.
3. Sensitivities by implicit differentiation equal central differences of the reference's
   critical speed.
4. The mass-property fit reproduces Table II's seven rows within 1 % (the paper's values
   typed again in the reference), and e = 37.5 mm lies between its neighbours.
5. Eq. (5) for H: K_Ay at 150 mm is the design's; at 130 mm it follows fork.py's ratio.
6. Parameter files: config/case3.yaml gives case 3; a bad file is one ParameterError.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from caster_sim.physics import hopf
from caster_sim.physics.design import (TEST_CASTER, Design, fork_ratio, load_params_file,
                                       sensitivities)
from caster_sim.physics.fork import ForkGeometry
from caster_sim.physics.params import CasterParams, ParameterError

from tests.physics import reference_model as rm

CONFIG = Path(__file__).resolve().parents[2] / 'config'


@pytest.mark.parametrize('case', range(1, 8))
def test_critical_speed_equals_reference_at_table_ii(case):
    p = CasterParams.from_case(case)
    v = float(hopf.critical_speeds(p.as_dict()))
    v_ref, f_ref = rm.critical_speed(rm.case_params(case))
    assert v == pytest.approx(v_ref, rel=1e-9)
    assert float(hopf.frequencies(p.as_dict(), v)) == pytest.approx(f_ref, rel=1e-6)


@pytest.mark.parametrize('over', [{'c_A': 0.05, 'K_Ay': 15000.0}, {'W': 150.0, 'K': 9000.0},
                                  {'m_C': 2.0, 'mu_R': 0.05}, {'c_A': 0.3}])
def test_critical_speed_off_table(over):
    p = CasterParams.from_case(3, **over)
    v = float(hopf.critical_speeds(p.as_dict()))
    ref = rm.critical_speed(rm.case_params(3, **over))
    if ref is None:
        assert math.isnan(v)
    else:
        assert v == pytest.approx(ref[0], rel=1e-9)


def test_map_by_continuation_equals_reference_and_scan():
    d = Design(CasterParams.from_case(4))
    e = np.linspace(0.02, 0.05, 60)
    c_A = np.linspace(0.0, 0.4, 60)    # large c_A: stable up to 15 m/s in a corner
    p = d.arrays(e=e[:, None], c_A=c_A[None, :])
    vc, stats = hopf.critical_speed_map(p)
    assert stats['continued'] > 0.9 * vc.size
    scan = hopf.critical_speeds(p)
    assert np.array_equal(np.isnan(vc), np.isnan(scan))
    assert np.isnan(vc).any() and np.isfinite(vc).any()
    np.testing.assert_allclose(vc[np.isfinite(vc)], scan[np.isfinite(scan)], rtol=1e-9)
    for i, j in [(0, 0), (13, 41), (59, 7), (30, 30)]:
        rp = rm.case_params(4, eccentric_length=e[i], r_a=float(TEST_CASTER.r_a(e[i])),
                            I_C=float(TEST_CASTER.I_C(e[i])), c_A=c_A[j])
        ref = rm.critical_speed(rp)
        if ref is None:   # unstable from the lowest speed on (0.05 m/s), or never
            unstable = rm.leading_eigenvalue(rp, 0.05).real > 0
            assert vc[i, j] == 0.05 if unstable else math.isnan(vc[i, j])
        else:
            assert vc[i, j] == pytest.approx(ref[0], rel=1e-9)


@pytest.mark.parametrize('name', ['c_A', 'K_Ay', 'I_C', 'eccentric_length', 'm_C', 'W'])
def test_sensitivity_equals_reference_difference(name):
    d = Design(CasterParams.from_case(2))
    vc = float(hopf.critical_speeds(d.arrays()))
    s = sensitivities(d, [name], vc)[0]
    x = s.value
    h = 1e-4 * x
    up = rm.critical_speed(rm.case_params(2, **{name: x + h}))[0]
    down = rm.critical_speed(rm.case_params(2, **{name: x - h}))[0]
    assert s.dv_dx == pytest.approx((up - down) / (2 * h), rel=1e-4)
    assert s.elasticity == pytest.approx(s.dv_dx * x / vc)


@pytest.mark.parametrize('case', range(1, 8))
def test_mass_fit_reproduces_table_ii(case):
    e, r_a, I_C = rm.PAPER_TABLE_II[case]
    assert float(TEST_CASTER.r_a(e)) == pytest.approx(r_a, rel=0.01)
    assert float(TEST_CASTER.I_C(e)) == pytest.approx(I_C, rel=0.01)


def test_mass_fit_is_continuous_and_between_rows():
    e = np.linspace(0.015, 0.06, 2001)
    r_a, _ = TEST_CASTER.r_a(e), TEST_CASTER.I_C(e)
    assert np.all(np.diff(r_a) > 0) and np.max(np.abs(np.diff(r_a))) < 1e-4
    assert TEST_CASTER.extrapolated(0.06) and not TEST_CASTER.extrapolated(0.0375)
    mid = float(TEST_CASTER.r_a(0.0375))
    assert rm.PAPER_TABLE_II[4][1] < mid < rm.PAPER_TABLE_II[5][1]


def test_fork_height_scales_k_ay_by_eq5():
    d = Design(CasterParams.from_case(1))
    assert d.caster(H=0.150).K_Ay == pytest.approx(32400.0)
    g13, g15 = (ForkGeometry(height=h, eccentric_length=0.02) for h in (0.13, 0.15))
    assert d.caster(H=0.130).K_Ay == pytest.approx(32400.0 * g13.K_Ay / g15.K_Ay, rel=1e-12)
    assert float(fork_ratio(0.15, 0.04)) == pytest.approx(1.0)
    assert d.extrapolations(H=0.2) and not d.extrapolations(H=0.14)


def test_params_file(tmp_path):
    p = load_params_file(CONFIG / 'case3.yaml')
    assert p == CasterParams.from_case(3) and p.case == 3
    assert load_params_file(CONFIG / 'defaults.yaml') == CasterParams()
    own = tmp_path / 'mine.yaml'
    own.write_text('/**:\n  ros__parameters:\n    K_Ay: 20000.0\n    imu_rate_hz: 500\n')
    assert load_params_file(own).K_Ay == 20000.0
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    c_A: -1.0\n')
    with pytest.raises(ParameterError, match=r'c_A=-1 .* \[0, 100\]'):
        load_params_file(bad)
    bad.write_text('a: [1,\n')
    with pytest.raises(ParameterError, match='not valid YAML'):
        load_params_file(bad)
