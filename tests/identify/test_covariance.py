"""The covariance identify and calibrate print, and `--uncertain-from` reading it back.

identify: the covariance of (c_A, mu_theta) has the intervals' variances on its diagonal
(interval = value +- 1.96 sd) and the printed correlation off it. calibrate: the log
parameters' covariance from a Jacobian whose covariance is known here. Read back by
`load_uncertain_file`, each is the distribution the design commands sample.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from caster_bench.chart.uncertain_input import load_uncertain_file
from caster_bench.identify.calibrate import Z95, log_covariance
from caster_bench.identify.records import Swing
from caster_bench.identify.swivel import identify
from caster_sim.physics.swivel_rig import RigParams, simulate_rig


def test_identify_prints_a_covariance_consistent_with_its_intervals(tmp_path):
    tr = simulate_rig(RigParams(c_A=0.0095, mu_theta=0.0021), 10.0, t_release=0.3)
    acc = tr.accel + 0.05 * np.random.default_rng(4).standard_normal(tr.accel.shape)
    best, paper = identify(Swing(tr.t, acc, np.zeros_like(acc), None, 'simulated'),
                           RigParams())
    for est in (best, paper):
        d = est.as_dict()
        c = np.array(d['covariance']['matrix'])
        assert d['covariance']['names'] == ['c_A', 'mu_theta']
        for i, name in enumerate(('c_A', 'mu_theta')):
            lo, hi = d[f'{name}_ci95']
            assert c[i, i] == pytest.approx(((hi - lo) / (2 * Z95)) ** 2, rel=1e-9)
        assert c[0, 1] / np.sqrt(c[0, 0] * c[1, 1]) == pytest.approx(d['correlation'],
                                                                     rel=1e-9)
    path = tmp_path / 'swivel.json'
    path.write_text(json.dumps(best.as_dict()))
    g, notes = load_uncertain_file(str(path))
    assert g.names == ('c_A', 'mu_theta') and not g.log and notes == []
    assert np.allclose(g.cov, best.as_dict()['covariance']['matrix'], rtol=1e-9, atol=0)
    assert g.mean == (best.c_A, best.mu_theta)


def test_calibrate_covariance_is_the_fits_correlation_scaled_by_its_intervals(tmp_path):
    rng = np.random.default_rng(0)
    jac = rng.standard_normal((40, 3)) @ np.array([[1, 0.5, 0], [0, 1, 0.2], [0, 0, 0.3]])
    s2 = 2.0
    ref = s2 * np.linalg.inv(jac.T @ jac)
    sd_ref = np.sqrt(np.diag(ref))
    sd = sd_ref * np.array([1.0, 1.5, 1.0])       # a wider interval, as intervals() reports
    cov = log_covariance(jac, s2, sd, ['K_Ay', 'mu_S', 'K'])
    c = np.array(cov['matrix'])
    assert cov['space'] == 'log' and cov['names'] == ['K_Ay', 'mu_S', 'K']
    assert np.allclose(np.diag(c), sd ** 2, rtol=1e-12)
    assert np.allclose(c / np.outer(sd, sd), ref / np.outer(sd_ref, sd_ref), rtol=1e-9)
    assert np.linalg.eigvalsh(c).min() > 0
    fitted = {'K_Ay': 30000.0, 'mu_S': 0.4, 'K': 34000.0}
    ci = {n: [v * np.exp(-Z95 * s), v * np.exp(Z95 * s)] for (n, v), s in
          zip(fitted.items(), sd)}
    path = tmp_path / 'caster.json'
    path.write_text(json.dumps({'fitted': fitted, 'ci95': ci, 'covariance': cov,
                                'warnings': ['K is not determined by the record']}))
    g, notes = load_uncertain_file(str(path))
    assert g.log and g.names == ('K_Ay', 'mu_S', 'K')
    assert np.allclose(np.exp(g.mean), list(fitted.values()), rtol=1e-12)
    assert np.allclose(g.cov, c, rtol=1e-9)
    assert notes and 'K is not determined' in notes[0]
