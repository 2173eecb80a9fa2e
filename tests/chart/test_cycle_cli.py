"""`caster-bench cycle`: persistence at one speed as JSON; bad input exits 2 naming the value."""

from __future__ import annotations

import json

import pytest

from tests.chart import _helpers  # noqa: F401  (source tree on sys.path if needed)

from caster_bench.cli.main import main
from caster_sim.physics import shimmy
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import simulate

KEYS = {'case', 'speed_mps', 'cycle', 'amplitude_mps2', 'frequency_hz', 'floquet_max'}


def run_cycle(capsys, *args):
    try:
        code = main(['cycle', *args])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_json_of_a_stable_cycle_matches_a_long_run(capsys):
    code, out, err = run_cycle(capsys, '--case', '4', '--speed', '2.75', '--json')
    assert code == 0, err
    doc = json.loads(out)
    assert KEYS <= set(doc)
    assert (doc['case'], doc['speed_mps'], doc['cycle']) == (4, 2.75, 'stable')
    traj = simulate(CasterParams.from_case(4), 2.75, 60.0)
    last = traj.t > 59.0
    assert doc['amplitude_mps2'] == pytest.approx(
        shimmy.amplitude(traj.a_lateral[last]), rel=1e-3)
    assert doc['frequency_hz'] == pytest.approx(
        shimmy.dominant_frequency(traj.t[last], traj.a_lateral[last]), rel=1e-3)
    assert 0.0 < doc['floquet_max'] < 1.0


def test_json_without_a_cycle(capsys):
    code, out, err = run_cycle(capsys, '--case', '4', '--speed', '1.7', '--json')
    assert code == 0, err
    doc = json.loads(out)
    assert doc['cycle'] == 'none'
    assert doc['amplitude_mps2'] is None and doc['floquet_max'] is None


@pytest.mark.parametrize('args, needle', [
    (['--case', '4', '--speed', '20'], 'speed=20 m/s is outside the allowed range'),
    (['--case', '8', '--speed', '2'], 'case=8 is not a Table II case'),
    (['--case', '4', '--speed', '2', '--set', 'l_N=-1'], 'l_N=-1 m is outside'),
    (['--case', '4', '--speed', '2', '--set', 'foo=1'], "unknown parameter 'foo'"),
])
def test_bad_input_exits_2_naming_the_value(capsys, args, needle):
    code, out, err = run_cycle(capsys, *args, '--json')
    assert code == 2
    assert needle in err and len(err.strip().splitlines()) == 1, err
    assert out == ''
