"""`design --safe-speed --uncertain ... --linear-only` against computations written here.

- One uncertain variable: the answer is exact, so it must equal the critical speed of the
  test's own A(v) (tests/design/_linear_reference.py) at the variable's quantile,
  computed here with the standard library's NormalDist: rising (c_A: the 5 % quantile),
  falling (I_C: the 95 % one), uniform, and truncated at c_A >= 0 (the quantile of the
  renormalised distribution).
- Two: the Monte Carlo answer must agree with a Monte Carlo of the test's own (other
  seed, its own draws, its own critical speeds) within the two sampling errors; the
  interval the command states must contain the test's estimate's neighbourhood.
- A file of `identify --json` (the two swivel values with their covariance): mu_theta has
  no part in A(v), so the answer is that of c_A's marginal alone (exact, from the
  test), within the sampling interval.
"""

from __future__ import annotations

import json
import math
from statistics import NormalDist

import numpy as np
import pytest

from caster_sim.physics.params import CasterParams

from tests.design._linear_reference import critical_speeds
from tests.design.test_design_cli import run_main

CASE1 = CasterParams.from_case(1).as_dict()


def safe_speed(capsys, *args, case: int = 1) -> dict:
    code, out, err = run_main(capsys, 'design', '--safe-speed', '--case', str(case),
                              '--linear-only', '--json', *args)
    assert code == 0, err
    return json.loads(out)


def reference_at(case: int = 1, **values) -> float:
    return float(critical_speeds({**CasterParams.from_case(case).as_dict(), **values})[0])


def test_one_normal_variable_rising_is_the_critical_speed_at_its_5_percent_quantile(capsys):
    res = safe_speed(capsys, '--uncertain', 'c_A=0.0139:0.002')
    c_q = NormalDist(0.0139, 0.002).inv_cdf(0.05)
    assert res['confidence'] == 0.95
    assert res['samples'] == {'linear': None} and res['method']['linear'].startswith('exact')
    assert res['safe_speed_linear_mps'] == pytest.approx(reference_at(c_A=c_q), rel=1e-8)
    assert res['nominal']['safe_speed_linear_mps'] == pytest.approx(reference_at(), rel=1e-8)


def test_one_normal_variable_falling_takes_the_other_tail(capsys):
    # v_crit falls as I_C grows: the worst 5 % are the largest I_C
    res = safe_speed(capsys, '--uncertain', 'I_C=0.0004495:0.00003', '--confidence', '0.9')
    i_q = NormalDist(0.0004495, 0.00003).inv_cdf(0.9)
    assert res['confidence'] == 0.9
    assert res['safe_speed_linear_mps'] == pytest.approx(reference_at(I_C=i_q), rel=1e-8)


def test_a_uniform_variable_is_exact_too(capsys):
    res = safe_speed(capsys, '--uncertain', 'c_A=uniform:0.008:0.02')
    c_q = 0.008 + 0.05 * (0.02 - 0.008)
    assert res['safe_speed_linear_mps'] == pytest.approx(reference_at(c_A=c_q), rel=1e-8)


def test_a_normal_cut_at_c_a_zero_is_the_truncated_quantile(capsys):
    # 3.4 % of normal(0.004, 0.0022) lies below c_A = 0: cut off, the rest renormalised
    # (case 7: at c_A near 0 it is still stable at the lowest speed)
    d = NormalDist(0.004, 0.0022)
    cut = d.cdf(0.0)
    res = safe_speed(capsys, '--uncertain', 'c_A=0.004:0.0022', case=7)
    c_q = d.inv_cdf(cut + 0.05 * (1.0 - cut))
    assert res['uncertain'][0]['truncated_mass'] == pytest.approx(cut, rel=1e-6)
    assert any('cut off' in n for n in res['notes'])
    assert res['safe_speed_linear_mps'] == pytest.approx(reference_at(7, c_A=c_q), rel=1e-7)
    # and the untruncated quantile would be another answer: the cut is not ignored
    assert abs(reference_at(7, c_A=d.inv_cdf(0.05) if d.inv_cdf(0.05) > 0 else 1e-9)
               / res['safe_speed_linear_mps'] - 1) > 0.05


def test_below_the_lowest_speed_is_said_so(capsys):
    # case 1 with c_A near 0 is unstable already at 0.05 m/s for the worst 5 %
    res = safe_speed(capsys, '--uncertain', 'c_A=0.004:0.0022')
    assert res['safe_speed_linear_mps'] is None
    assert res['criteria']['linear']['beyond_range'] == 'below'
    assert reference_at(c_A=NormalDist(0.004, 0.0022).inv_cdf(0.06)) == 0.05


@pytest.mark.filterwarnings('error::RuntimeWarning')
def test_no_crossing_over_most_of_the_support_is_said_without_a_numpy_warning(capsys):
    # c_A from 2.5 up is stable to 15 m/s (the test's own A(v)): the 5 % quantile has no
    # crossing, and equal "no crossing" neighbours must not print numpy's inf - inf warning
    res = safe_speed(capsys, '--uncertain', 'c_A=uniform:0.001:50')
    assert reference_at(c_A=0.001 + 0.05 * (50 - 0.001)) == math.inf
    assert res['safe_speed_linear_mps'] is None
    assert res['criteria']['linear']['beyond_range'] == 'above'


def test_two_variables_agree_with_a_monte_carlo_written_here(capsys):
    res = safe_speed(capsys, '--uncertain', 'c_A=0.0139:0.002',
                     '--uncertain', 'I_C=0.0004495:0.00003')
    assert res['samples']['linear'] == 100_000 and res['seed'] == 1
    lo, hi = res['sampling_interval_mps']['linear']
    est = res['safe_speed_linear_mps']
    assert lo < est < hi
    # the test's own: 10 000 draws of its own seed, its own critical speeds
    n = 10_000
    rng = np.random.default_rng(20261224)
    v = np.sort(critical_speeds({**CASE1, 'c_A': rng.normal(0.0139, 0.002, n),
                                 'I_C': rng.normal(0.0004495, 0.00003, n)},
                                scan=60, steps=40))
    k = n - math.ceil(0.95 * n)             # 0-based: the 5 % order statistic
    half = math.ceil(3.29 * math.sqrt(n * 0.05 * 0.95))     # 99.9 % in rank
    mine_lo, mine, mine_hi = v[k - half], v[k], v[k + half]
    assert mine_lo - (hi - lo) <= est <= mine_hi + (hi - lo), (est, mine, mine_lo, mine_hi)
    # and the sampling error is stated, narrower than the test's own
    assert 0 < hi - lo < mine_hi - mine_lo


def test_a_file_of_identify_keeps_the_covariance_and_its_marginal(capsys, tmp_path):
    sd_c, sd_m, rho = 0.0012, 0.00015, -0.76
    doc = {'method': 'free-decay fit', 'c_A': 0.0139, 'mu_theta': 0.00128,
           'c_A_ci95': [0.0139 - 1.959963984540054 * sd_c, 0.0139 + 1.959963984540054 * sd_c],
           'mu_theta_ci95': [0.00128 - 1.959963984540054 * sd_m,
                             0.00128 + 1.959963984540054 * sd_m],
           'correlation': rho, 'warnings': [],
           'covariance': {'names': ['c_A', 'mu_theta'], 'space': 'linear',
                          'matrix': [[sd_c ** 2, rho * sd_c * sd_m],
                                     [rho * sd_c * sd_m, sd_m ** 2]]}}
    path = tmp_path / 'swivel.json'
    path.write_text(json.dumps(doc))
    res = safe_speed(capsys, '--uncertain-from', str(path))
    g = res['uncertain'][0]
    assert g['names'] == ['c_A', 'mu_theta'] and g['kind'] == 'normal'
    assert g['sd']['c_A'] == pytest.approx(sd_c, rel=1e-12)
    assert g['correlation'][0][1] == pytest.approx(rho, rel=1e-12)
    exact = reference_at(c_A=NormalDist(0.0139, sd_c).inv_cdf(0.05))
    lo, hi = res['sampling_interval_mps']['linear']
    assert lo <= exact <= hi, (lo, exact, hi)
    assert res['safe_speed_linear_mps'] == pytest.approx(exact, rel=2e-3)


def test_the_paper_criterion_answer_against_the_tests_own_hits(capsys):
    """At the answer a hit shimmies for about 1 - P of the casters, far more above it.

    The test's own draws of c_A and its own simulate() + judge() runs (at a speed V the
    caster that is safe up to V does not shimmy at V: P(shimmy at V) <= 1 - P).
    """
    from tests.design.test_design_cli import shimmies
    code, out, err = run_main(capsys, 'design', '--safe-speed', '--case', '1', '--json',
                              '--uncertain', 'c_A=0.0139:0.002', '--mc-sim-samples', '72',
                              '--no-persistence', '--workers', '1')
    assert code == 0, err
    res = json.loads(out)
    assert res['samples'] == {'linear': None, 'hit': 72} and 'safe_speed_persistent_mps' \
        not in res
    v = res['safe_speed_hit_mps']
    lo, hi = res['sampling_interval_mps']['hit']
    assert lo <= v <= hi
    assert res['nominal']['safe_speed_hit_mps'] > v
    draws = np.random.default_rng(99).normal(0.0139, 0.002, 60)
    at = sum(shimmies(CasterParams.from_case(1, c_A=float(c)), v) for c in draws)
    above = sum(shimmies(CasterParams.from_case(1, c_A=float(c)), 1.3 * v) for c in draws)
    assert at <= 9 < 12 <= above, (at, above)     # binomial(60, 0.05): <= 9 at p > 0.999
