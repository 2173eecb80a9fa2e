"""The parameter files in config/ say what the physics core says (no drift between them)."""

from pathlib import Path

import pytest
import yaml

from caster_sim.physics.params import SPECS, TABLE_II, CasterParams

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def _params(name: str) -> dict:
    doc = yaml.safe_load((CONFIG / name).read_text())
    return doc['/**']['ros__parameters']


def test_defaults_file_holds_every_physical_default():
    given = _params('defaults.yaml')
    expected = CasterParams().as_dict()
    assert set(SPECS) <= set(given), f'missing: {sorted(set(SPECS) - set(given))}'
    for name, value in expected.items():
        assert given[name] == pytest.approx(value, rel=1e-12), name
    assert given['case'] == 1


@pytest.mark.parametrize('case', sorted(TABLE_II))
def test_case_file_is_the_table_ii_row(case):
    given = _params(f'case{case}.yaml')
    e, r_a, I_C = TABLE_II[case]
    assert given['case'] == case
    assert given['eccentric_length'] == pytest.approx(e, rel=1e-12)
    assert given['r_a'] == pytest.approx(r_a, rel=1e-12)
    assert given['I_C'] == pytest.approx(I_C, rel=1e-12)
    # A case file changes the Table II quantities only; everything else stays default.
    assert set(given) == {'case', 'eccentric_length', 'r_a', 'I_C'}


def test_friction_moment_w_preset_is_the_n_w_equals_w_reading():
    """config/friction_moment_w.yaml: only l_N, and with it N_W = W (a moment mu_theta W)."""
    given = _params('friction_moment_w.yaml')
    assert set(given) == {'l_N'}
    p = CasterParams.from_case(4, **given)
    assert p.N_W == pytest.approx(p.W, rel=1e-12)
    assert p.replace(l_N=CasterParams().l_N).as_dict() == CasterParams.from_case(4).as_dict()
