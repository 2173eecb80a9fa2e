"""c_A and mu_theta recovered from free swings, on DDS and offline.

Recorded on DDS by the real rig node and recorder (`caster-bench rig`), identified by
`caster-bench identify`; and offline on the rig model, for the warnings and the paper's
integration step.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from caster_bench.identify.records import Swing
from caster_bench.identify.swivel import find_release, identify, integrate_swing
from caster_sim.physics.swivel_rig import RigParams, simulate_rig
from tests.identify._cli import caster_bench, json_of, record_swing

# Known friction, off Table III (c_A 0.0139, mu_theta 0.00128) by -32 % and +64 %.
C_A, MU_THETA = 0.0095, 0.0021


@pytest.fixture(scope='module')
def swing_bags(tmp_path_factory):
    """Two recorded swings: exact, and with 0.05 m/s^2 of accelerometer noise."""
    d = tmp_path_factory.mktemp('swings')
    exact = record_swing(d, f'c_A={C_A}', f'mu_theta={MU_THETA}')
    noisy = record_swing(d, f'c_A={C_A}', f'mu_theta={MU_THETA}', 'accel_noise_std=0.05',
                         'noise_seed=7')
    return exact, noisy


def test_identify_recovers_both_from_a_recorded_swing(swing_bags, tmp_path):
    exact, noisy = swing_bags
    res = json_of(caster_bench('identify', exact, '--json', '--write-params',
                               str(tmp_path / 'swivel.yaml')))
    for k in ('c_A', 'mu_theta', 'c_A_ci95', 'mu_theta_ci95', 'method', 'samples_used',
              'residual_rms'):
        assert k in res, k
    assert res['c_A'] == pytest.approx(C_A, rel=0.01)
    assert res['mu_theta'] == pytest.approx(MU_THETA, rel=0.01)
    assert res['rig_source'].startswith('recorded in the bag')
    assert not res['warnings'], res['warnings']
    assert [m['method'] for m in res['methods']][1].startswith('paper')
    # the parameter file is one sim_node takes: /**: ros__parameters, doubles
    params = yaml.safe_load((tmp_path / 'swivel.yaml').read_text())['/**']['ros__parameters']
    assert params == {'c_A': pytest.approx(res['c_A'], rel=1e-12),
                      'mu_theta': pytest.approx(res['mu_theta'], rel=1e-12)}

    res = json_of(caster_bench('identify', noisy, '--json'))
    for name, true in (('c_A', C_A), ('mu_theta', MU_THETA)):
        lo, hi = res[f'{name}_ci95']
        assert lo <= true <= hi, (name, true, lo, hi)
        assert res[name] == pytest.approx(true, rel=0.05)
    assert res['residual_rms'] == pytest.approx(0.05, rel=0.1)   # the noise, nothing else
    assert not res['warnings'], res['warnings']


def _swing(params: RigParams, duration: float, noise: float = 0.0, seed: int = 0) -> Swing:
    tr = simulate_rig(params, duration, t_release=0.3)
    acc = tr.accel + noise * np.random.default_rng(seed).standard_normal(tr.accel.shape)
    return Swing(tr.t, acc, np.zeros_like(acc), None, 'simulated')


def test_the_paper_method_integrates_the_motion_from_the_reading():
    true = RigParams(c_A=C_A, mu_theta=MU_THETA)
    tr = simulate_rig(true, 10.0, t_release=0.3)
    swing = Swing(tr.t, tr.accel, np.zeros_like(tr.accel), None, 'simulated')
    rel = find_release(swing, RigParams())
    assert rel.phi0 == pytest.approx(true.release_angle, abs=1e-12)
    t, phi, om, _ = integrate_swing(swing, RigParams(), rel)
    i = np.searchsorted(tr.t, t)
    assert np.abs(phi - tr.phi[i]).max() < 1e-4
    assert np.abs(om - tr.phi_dot[i]).max() < 2e-3     # rad/s, against 2.7 rad/s at most


def test_warns_when_the_record_cannot_separate_the_two():
    true = RigParams(c_A=C_A, mu_theta=MU_THETA)
    short = _swing(true, 1.0)             # 0.7 s of swing: one reversal
    best, _ = identify(short, RigParams())
    assert any('reversals' in w for w in best.warnings), best.warnings
    noisy = _swing(true, 10.0, noise=1.0)   # noise far above the late, small swings
    best, paper = identify(noisy, RigParams())
    assert best.warnings and paper.warnings
    clean, _ = identify(_swing(true, 10.0, noise=0.05), RigParams())
    assert not clean.warnings, clean.warnings


def test_the_warnings_say_what_is_true_of_the_record():
    # A noise-free record: the paper method's interval is wide from its own misfit (the
    # gravity moment it neglects), never from noise; a noisy one: from the noise.
    _, paper = identify(_swing(RigParams(), 10.0), RigParams())
    wide = [w for w in paper.warnings if '95 % interval' in w]
    assert wide and all("the method's own misfit on this record, not noise" in w
                        for w in wide), paper.warnings
    assert not any('too much noise' in w for w in paper.warnings)
    best, _ = identify(_swing(RigParams(c_A=C_A, mu_theta=MU_THETA), 10.0, noise=1.0),
                       RigParams())
    assert any('too much noise for this record' in w for w in best.warnings), best.warnings


def test_an_estimate_changes_with_the_friction_it_measures():
    a, _ = identify(_swing(RigParams(c_A=0.02, mu_theta=0.001), 12.0), RigParams())
    b, _ = identify(_swing(RigParams(c_A=0.005, mu_theta=0.004), 12.0), RigParams())
    assert a.c_A == pytest.approx(0.02, rel=1e-3) and a.mu_theta == pytest.approx(0.001, 1e-3)
    assert b.c_A == pytest.approx(0.005, rel=1e-3) and b.mu_theta == pytest.approx(0.004, 1e-3)
    assert math.isfinite(a.residual_rms) and a.samples_used > 1000


def test_the_intervals_cover_the_truth_as_often_as_they_say():
    """Twelve noise draws of 0.05 m/s^2 (fixed seeds): the intervals do not lie.

    A 95 % interval may miss once in twenty; missing more than twice in twelve (probability
    2 %) means the intervals lie.
    """
    true = RigParams(c_A=C_A, mu_theta=MU_THETA)
    tr = simulate_rig(true, 9.0, t_release=1.0)
    hits = {'c_A': 0, 'mu_theta': 0}
    for seed in range(12):
        acc = tr.accel + 0.05 * np.random.default_rng(seed).standard_normal(tr.accel.shape)
        best, _ = identify(Swing(tr.t, acc, np.zeros_like(acc), None, 'simulated'),
                           RigParams())
        for name, value in (('c_A', C_A), ('mu_theta', MU_THETA)):
            lo, hi = getattr(best, f'{name}_ci95')
            hits[name] += lo <= value <= hi
            assert getattr(best, name) == pytest.approx(value, rel=0.05)
    assert min(hits.values()) >= 10, hits
