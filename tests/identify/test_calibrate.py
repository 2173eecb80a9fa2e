"""Calibration round trip: K_Ay and mu_S recovered from a simulated shimmy.

A shimmy simulated with K_Ay and mu_S off Table III, written by `caster-bench simulate
--csv`, calibrated by `caster-bench calibrate` from Table III.
"""

from __future__ import annotations

import pytest
import yaml

from tests.identify._cli import caster_bench, in_process, json_of

# scheduled first (conftest.py): a calibration run of about 70 s of CPU
pytestmark = pytest.mark.heavy

K_AY, MU_S = 32400.0 * 0.82, 0.34 * 1.15      # -18 % and +15 % off Table III


def test_calibration_recovers_k_ay_and_mu_s_from_a_csv(tmp_path):
    csv = tmp_path / 'shimmy.csv'
    json_of(caster_bench('simulate', '--case', '1', '--speed', '2', '--set', f'K_Ay={K_AY}',
                         '--set', f'mu_S={MU_S}', '--csv', str(csv), '--json'))
    head = csv.read_text().splitlines()[:2]
    assert head[0] == 'time_s,accel_y_mps2' and len(head[1].split(',')) == 2
    out = json_of(caster_bench('calibrate', str(csv), '--case', '1', '--speed', '2',
                               '--fit', 'K_Ay,mu_S', '--json', '--write-params',
                               str(tmp_path / 'caster.yaml')))
    assert out['start'] == {'K_Ay': 32400.0, 'mu_S': 0.34}
    assert out['fitted']['K_Ay'] == pytest.approx(K_AY, rel=0.02)
    assert out['fitted']['mu_S'] == pytest.approx(MU_S, rel=0.02)
    for name, true in (('K_Ay', K_AY), ('mu_S', MU_S)):
        lo, hi = out['ci95'][name]
        assert lo < out['fitted'][name] < hi
    before, after = out['mismatch_before'], out['mismatch_after']
    assert abs(before['frequency_rel']) > 0.05 and abs(before['amplitude_rel']) > 0.1
    assert abs(after['frequency_rel']) < 1e-3 and abs(after['amplitude_rel']) < 1e-3
    assert after['waveform_rms'] < before['waveform_rms']
    assert out['warnings'] == []
    params = yaml.safe_load((tmp_path / 'caster.yaml').read_text())['/**']['ros__parameters']
    assert params == {k: pytest.approx(v, rel=1e-12) for k, v in out['fitted'].items()}

    # all four from Table III: this record does not pin K and c_A as well; the command
    # must say so rather than print wrong values as if they were measured
    four = json_of(in_process('calibrate', str(csv), '--case', '1', '--speed', '2', '--fit',
                              'K_Ay,mu_S,K,c_A', '--json'))
    exact = abs(four['fitted']['K'] / 34400.0 - 1) < 0.02 and \
        abs(four['fitted']['c_A'] / 0.0139 - 1) < 0.02
    assert exact or four['warnings'], four
