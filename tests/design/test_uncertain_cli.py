"""`design --vary` and `chart` with uncertain variables; bad distributions refused.

- `--vary` with one uncertain variable is exact: at the reported edge the test's own
  critical speed at the variable's quantile is the required speed. With two, the test's
  own Monte Carlo at the edge gives the probability P within its sampling error.
- The probability map over e x speed: at a grid point the probability of shimmy is the
  normal CDF at the c_A whose critical speed (the test's own) is that speed; the map's
  safe speed per e is the critical speed at the quantile; the PNG is written.
- Bad input (negative STD, LO >= HI, unknown NAME, NaN, a file without intervals,
  confidence outside (0, 1), too much cut off, ...): exit 2, one line naming the value
  and the limit, nothing written.
"""

from __future__ import annotations

import json
import math
from statistics import NormalDist

import numpy as np
import pytest

from caster_sim.physics.design import Design
from caster_sim.physics.params import CasterParams

from tests.design._linear_reference import critical_speeds
from tests.design.test_design_cli import run_main

DESIGN = Design(CasterParams.from_case(1))


def ref_crit(e: float, **values) -> np.ndarray:
    """Return the test's critical speeds of case 1 at eccentric length e (mass fit)."""
    p = DESIGN.caster(e=e).as_dict()
    return critical_speeds({**p, **values}, scan=60, steps=45)


def design_json(capsys, *args):
    code, out, err = run_main(capsys, 'design', '--case', '1', '--json', *args)
    assert code == 0, err
    return json.loads(out)


def test_vary_with_one_uncertain_variable_is_exact(capsys):
    res = design_json(capsys, '--vary', 'e=0.02:0.05', '--max-speed', '1', '--linear-only',
                      '--uncertain', 'c_A=0.0139:0.002')
    assert res['confidence'] == 0.95 and res['samples'] == {'linear': None}
    (edge, top), = res['safe_linear']
    assert top == 0.05 and 0.02 < edge < 0.05
    c_q = NormalDist(0.0139, 0.002).inv_cdf(0.05)
    assert ref_crit(edge, c_A=c_q)[0] == pytest.approx(1.0, rel=1e-6)
    # the nominal answer is today's (c_A at its mean), and it is wider
    (n_edge, _), = res['nominal']['safe_linear']
    assert ref_crit(n_edge)[0] == pytest.approx(1.0, rel=1e-6) and n_edge < edge


def test_vary_with_two_uncertain_variables_meets_p_at_its_edge(capsys):
    # (eccentric_length moves the contact point only: I_C may be uncertain beside it)
    res = design_json(capsys, '--vary', 'eccentric_length=0.02:0.05', '--max-speed', '1',
                      '--linear-only', '--uncertain', 'c_A=0.0139:0.002',
                      '--uncertain', 'I_C=0.0004495:0.00003')
    assert res['samples'] == {'linear': 4000}
    (edge, _), = res['safe_linear']
    (sure, _), = res['sampling']['linear']['surely_safe']
    (maybe, _), = res['sampling']['linear']['possibly_safe']
    assert maybe <= edge <= sure
    n = 10_000
    rng = np.random.default_rng(77)
    p = DESIGN.caster(eccentric_length=edge).as_dict()
    v = critical_speeds({**p, 'c_A': rng.normal(0.0139, 0.002, n),
                         'I_C': rng.normal(0.0004495, 0.00003, n)}, scan=60, steps=40)
    p_safe = float(np.mean(v > 1.0))
    # the command's own estimate is 0.95 at the edge; the two Monte Carlos differ by
    # their sampling errors (4000 and 10 000 samples)
    sd = math.sqrt(0.95 * 0.05 * (1 / 4000 + 1 / n))
    assert abs(p_safe - 0.95) < 4.0 * sd, p_safe


def test_probability_map_over_e_and_speed(capsys, tmp_path):
    out = tmp_path / 'map'
    code, text, err = run_main(capsys, 'chart', '--case', '1', '--x', 'e=0.025:0.045',
                               '--y', 'speed=0.5:2.5', '--points', '5', '--samples', '0',
                               '--uncertain', 'c_A=0.0139:0.002', '--out', str(out),
                               '--json')
    assert code == 0, err
    summary = json.loads(text)
    doc = json.loads((out / 'probability_map.json').read_text())
    assert (out / 'probability_map.png').stat().st_size > 10_000
    assert doc['contour_probability_of_shimmy'] == pytest.approx(0.05)
    assert doc['samples'] == 1000 and 'stratified' in doc['method']
    es, vs = np.linspace(0.025, 0.045, 5), np.linspace(0.5, 2.5, 5)
    d = NormalDist(0.0139, 0.002)
    for i, j in ((1, 1), (2, 2), (3, 3)):
        # the c_A at which the test's critical speed is this speed: P(shimmy) = F(c*)
        lo, hi = 1e-4, 0.05
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ref_crit(es[i], c_A=mid)[0] <= vs[j] else (lo, mid)
        assert doc['probability_of_shimmy'][i][j] == pytest.approx(d.cdf(lo), abs=2e-3)
    for e, row in zip(es, summary['linear_safe_speed_mps']):
        assert row[0] == pytest.approx(e)
        around = [ref_crit(e, c_A=d.inv_cdf(u))[0] for u in (0.049, 0.052)]
        assert around[0] <= row[1] <= around[1]


@pytest.mark.parametrize('args, words', [
    (['--uncertain', 'c_A=0.0139:-0.002'], ['STD=-0.002', '> 0']),
    (['--uncertain', 'c_A=uniform:0.02:0.01'], ['HI=0.01', 'above LO=0.02']),
    (['--uncertain', 'c_A=uniform:-1:0.01'], ['c_A=-1', 'allowed range']),
    (['--uncertain', 'foo=1:2'], ["'foo'", 'known:']),
    (['--uncertain', 'c_A=nan:0.001'], ['MEAN=nan', 'not finite']),
    (['--uncertain', 'c_A=0.0139:inf'], ['STD=inf', 'not finite']),
    (['--uncertain', 'c_A=0.0139'], ['NAME=MEAN:STD']),
    (['--uncertain', 'c_A=beta:1:2'], ["'beta'"]),
    (['--uncertain', 'c_A=0.0139:0.002', '--confidence', '1'],
     ['--confidence=1', 'strictly between 0 and 1']),
    (['--uncertain', 'c_A=0.0139:0.002', '--confidence', '0'], ['--confidence=0']),
    (['--uncertain', 'c_A=0.0139:0.002', '--confidence', 'nan'], ['--confidence=nan']),
    (['--uncertain', 'c_A=0.003:0.002'], ['6.68 %', '1 - confidence = 5 %']),
    (['--confidence', '0.9'], ['--confidence', 'without an uncertain variable']),
    (['--seed', '3'], ['--seed', 'without an uncertain variable']),
    (['--set', 'c_A=0.01', '--uncertain', 'c_A=0.0139:0.002'], ['c_A', 'both set']),
    (['--uncertain', 'c_A=0.0139:0.002', '--uncertain', 'c_A=uniform:0.01:0.02'],
     ['c_A', 'more than once']),
    (['--uncertain', 'c_A=0.0139:0.002', '--uncertain', 'K=34400:3000', '--mc-samples', '50'],
     ['--mc-samples 50', 'at least 72']),
    (['--uncertain', 'e=0.02:0.002', '--uncertain', 'r_a=0.004:0.0001'], ['e sets']),
])
def test_bad_distributions_are_one_line_exit_2(capsys, args, words):
    code, out, err = run_main(capsys, 'design', '--safe-speed', '--case', '1',
                              '--linear-only', '--json', *args)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and out == '', (code, out, err)
    for w in words:
        assert w in lines[0], (w, lines[0])


def _file(tmp_path, doc) -> str:
    p = tmp_path / 'fit.json'
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return str(p)


@pytest.mark.parametrize('doc, words', [
    ({'fitted': {'K_Ay': 30000.0}}, ['no 95 % intervals']),
    ({'c_A': 0.0139, 'mu_theta': 0.00128}, ['no 95 % intervals']),
    ({'c_A': 0.0139, 'mu_theta': 0.00128, 'c_A_ci95': [None, None],
      'mu_theta_ci95': [0.001, 0.0015]}, ['interval of c_A', 'not two finite numbers']),
    ({'c_A': None, 'mu_theta': 0.00128, 'c_A_ci95': [0.01, 0.02],
      'mu_theta_ci95': [0.001, 0.0015]}, ['c_A=None', 'not a finite number']),
    ({'fitted': {'K_Ay': 30000.0}, 'ci95': {'K_Ay': [31000.0, 35000.0]}},
     ['does not contain its value 30000']),
    ({'fitted': {'bogus': 1.0}, 'ci95': {'bogus': [0.5, 2.0]}}, ["'bogus'"]),
    ({'c_A': 0.0139, 'mu_theta': 0.00128, 'c_A_ci95': [0.013, 0.015],
      'mu_theta_ci95': [0.001, 0.0015],
      'covariance': {'names': ['c_A', 'mu_theta'], 'space': 'linear',
                     'matrix': [[1, 2], [2, 1]]}},
     ['not positive semi-definite']),
    ('{"c_A": ', ['not valid JSON']),
])
def test_bad_files_are_one_line_exit_2(capsys, tmp_path, doc, words):
    code, out, err = run_main(capsys, 'design', '--safe-speed', '--case', '1',
                              '--linear-only', '--uncertain-from', _file(tmp_path, doc))
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and out == '', (code, out, err)
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_a_missing_file_is_named(capsys, tmp_path):
    code, out, err = run_main(capsys, 'design', '--safe-speed', '--uncertain-from',
                              str(tmp_path / 'none.json'))
    assert code == 2 and "none.json': no such file" in err and out == ''


@pytest.mark.parametrize('args, words', [
    (['--uncertain', 'c_A=0.0139:0.002'], ['probability map', '--x e=0.02:0.05']),
    (['--x', 'e=0.02:0.05', '--y', 'c_A=0.005:0.03', '--uncertain', 'K=34400:3000'],
     ['--speed V']),
    (['--x', 'e=0.02:0.05', '--y', 'speed=0.2:3', '--uncertain', 'e=0.03:0.001'],
     ['e is both an axis']),
    (['--x', 'e=0.02:0.05', '--y', 'speed=0.2:3', '--uncertain', 'c_A=0.0139:-1'],
     ['STD=-1']),
])
def test_chart_refuses_bad_uncertainty_and_writes_nothing(capsys, tmp_path, args, words):
    out = tmp_path / 'never'
    code, text, err = run_main(capsys, 'chart', '--case', '1', '--samples', '0',
                               '--out', str(out), *args)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, (code, err)
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not out.exists() or not any(out.iterdir())


def test_vary_of_an_uncertain_variable_is_refused(capsys):
    code, out, err = run_main(capsys, 'design', '--case', '1', '--vary', 'c_A=0.005:0.03',
                              '--max-speed', '1', '--linear-only',
                              '--uncertain', 'c_A=0.0139:0.002')
    assert code == 2 and 'c_A is uncertain too' in err and out == ''
