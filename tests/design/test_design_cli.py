"""`caster-bench design` and `chart --x/--y`: answers checked by independent forward runs.

- The map's linear boundary at the Table II points equals `caster-bench stability --json`.
- At both edges of a reported safe interval of the paper's criterion, a plain simulate()
  + judge() run agrees with the verdict on either side (safe at the edge, shimmy one
  tolerance beyond); the linear edges agree with stability.critical_speed.
- `--safe-speed`: the hit at the safe speed decays, at the occurrence speed it shimmies.
- Bad input: one line naming the value and the limit, exit status 2.
"""

from __future__ import annotations

import json

import pytest

from caster_sim.physics import shimmy
from caster_sim.physics.cycle import H_MAX_CYCLE, developed_shimmy
from caster_sim.physics.design import Design
from caster_sim.physics.inputs import HalfSinePulse
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import simulate
from caster_sim.physics.stability import critical_speed

from caster_bench.cli.main import main


def run_main(capsys, *args):
    try:
        code = main(list(args))
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def shimmies(params, v) -> bool:
    traj = simulate(params, v, 12.0, pulses=[HalfSinePulse(t_start=0.5, peak=20.0,
                                                           duration=0.010)])
    return shimmy.judge(traj.t, traj.a_lateral, 0.5).shimmy


def stability_json(capsys, *args):
    code, out, _ = run_main(capsys, 'stability', '--json', *args)
    assert code == 0
    return json.loads(out)


def test_map_with_speed_axis_equals_stability_at_table_ii(capsys, tmp_path):
    code, out, err = run_main(capsys, 'chart', '--x', 'e=0.02:0.05', '--y', 'speed=0.2:10',
                              '--points', '7', '--samples', '0', '--no-plot',
                              '--out', str(tmp_path), '--json')
    assert code == 0, err
    doc = json.loads((tmp_path / 'map.json').read_text())
    rows = stability_json(capsys)
    assert [r['case'] for r in rows] == list(range(1, 8))
    for vc, r in zip(doc['critical_speed_mps'], rows):
        assert vc == pytest.approx(r['critical_speed_mps'], rel=1e-9)


def test_two_parameter_map_equals_stability_at_its_table_point(capsys, tmp_path):
    code, _, err = run_main(capsys, 'chart', '--case', '4', '--x', 'c_A=0.0039:0.0239',
                            '--y', 'K_Ay=22400:42400', '--points', '3', '--no-plot',
                            '--out', str(tmp_path), '--json')
    assert code == 0, err
    doc = json.loads((tmp_path / 'map.json').read_text())
    ref = stability_json(capsys, '--case', '4')[0]['critical_speed_mps']
    assert doc['critical_speed_mps'][1][1] == pytest.approx(ref, rel=1e-9)
    # and another grid point against stability with --set
    ref2 = stability_json(capsys, '--case', '4', '--set', 'c_A=0.0239', '--set',
                          'K_Ay=22400')[0]['critical_speed_mps']
    assert doc['critical_speed_mps'][2][0] == pytest.approx(ref2, rel=1e-9)


def test_vary_edges_agree_with_forward_runs(capsys):
    code, out, err = run_main(capsys, 'design', '--case', '1', '--vary', 'e=0.02:0.05',
                              '--max-speed', '2', '--workers', '1', '--json')
    assert code == 0, err
    res = json.loads(out)
    assert set(res) >= {'parameter', 'max_speed_mps', 'safe_linear', 'safe_hit',
                        'safe_persistent', 'speed_limit_at_lo_mps', 'speed_limit_at_hi_mps'}
    assert res['parameter'] == 'e' and res['max_speed_mps'] == 2.0
    design = Design(CasterParams.from_case(1))
    tol = 0.01 * (0.05 - 0.02)
    (lo, hi), = res['safe_hit']
    assert 0.02 < lo < 0.05 and hi == 0.05
    assert not shimmies(design.caster(e=lo), 2.0)
    assert shimmies(design.caster(e=lo - tol), 2.0)
    (llo, lhi), = res['safe_linear']
    assert critical_speed(design.caster(e=llo)).speed > 2.0
    assert critical_speed(design.caster(e=llo - 1e-6)).speed < 2.0
    lim = res['speed_limit_at_lo_mps']
    assert lim['linear'] == pytest.approx(critical_speed(CasterParams.from_case(1)).speed)
    assert shimmies(design.caster(e=0.02), lim['hit'])
    assert res['safe_persistent'] is None or isinstance(res['safe_persistent'], list)


def test_safe_speed_agrees_with_forward_runs(capsys):
    code, out, err = run_main(capsys, 'design', '--case', '2', '--safe-speed', '--workers', '1',
                              '--json')
    assert code == 0, err
    res = json.loads(out)
    p = CasterParams.from_case(2)
    assert res['safe_speed_linear_mps'] == pytest.approx(critical_speed(p).speed, rel=1e-9)
    assert not shimmies(p, res['safe_speed_hit_mps'])
    assert shimmies(p, res['occurrence_speed_mps'])
    assert res['occurrence_speed_mps'] - res['safe_speed_hit_mps'] <= 0.01 + 1e-9
    el = [abs(s['elasticity']) for s in res['sensitivities'] if s['elasticity'] is not None]
    assert el == sorted(el, reverse=True) and res['best']['name'] == 'e'
    if res['safe_speed_persistent_mps'] is None:
        assert any('not available yet' in n for n in res['notes'])


@pytest.mark.parametrize('args, needle', [
    (['design', '--vary', 'foo=1:2', '--max-speed', '2'], "unknown design variable 'foo'"),
    (['design', '--vary', 'c_A=0.05:0.01', '--max-speed', '2'], 'HI=0.01 must be above LO=0.05'),
    (['design', '--vary', 'c_A=-1:0.1', '--max-speed', '2'], 'c_A=-1 N*m*s/rad is outside'),
    (['design', '--vary', 'c_A=0:0.1', '--max-speed', '20'], 'max-speed=20 m/s is outside'),
    (['design', '--vary', 'c_A=0:0.1'], '--vary needs --max-speed'),
    (['design', '--vary', 'c_A', '--max-speed', '2'], 'must be NAME=LO:HI'),
    (['design', '--safe-speed', '--set', 'e=abc'], "e='abc' is not a number"),
    (['design', '--safe-speed', '--params', '/nonexistent.yaml'], 'no such file'),
    (['design', '--safe-speed', '--case', '9'], 'not a Table II case'),
    (['design', '--vary', 'r_a=0.001:0.03', '--max-speed', '2'], 'must lie inside'),
    (['design', '--set', 'e=0.03', '--vary', 'I_C=4e-4:5e-4', '--max-speed', '2'],
     'e sets eccentric_length, r_a, I_C through the mass-property fit'),
    (['chart', '--x', 'r_a=0.001:0.01', '--y', 'e=0.02:0.05'], 'cannot go with r_a'),
    (['chart', '--x', 'c_A=0.01:0.02'], 'needs both --x NAME=LO:HI and --y'),
    (['chart', '--x', 'speed=1:2', '--y', 'speed=1:3'], 'both speed'),
    (['chart', '--x', 'c_A=0.01:0.02', '--y', 'K=1:2', '--points', '1'], 'points=1'),
])
def test_bad_input_one_line_exit_2(capsys, args, needle):
    code, out, err = run_main(capsys, *args)
    assert code == 2
    assert needle in err, err
    assert len(err.strip().splitlines()) == 1 and 'Traceback' not in err


@pytest.mark.parametrize('case', ['1', '4'])
def test_persistence_edges_agree_with_the_cycle_module(capsys, case):
    from caster_bench.chart.inverse import persists
    from caster_sim.physics.cycle import find_cycle

    def test(params, speed):
        return persists(find_cycle(params, speed).kind)
    code, out, err = run_main(capsys, 'design', '--case', case, '--safe-speed', '--workers',
                              '1', '--no-cache', '--json')
    assert code == 0, err
    res = json.loads(out)
    p = CasterParams.from_case(int(case))
    assert res['persistence_speed_mps'] - res['safe_speed_persistent_mps'] <= 0.01 + 1e-9
    assert test(p, res['safe_speed_persistent_mps']) is False
    assert test(p, res['persistence_speed_mps']) is not False
    assert not any('not available yet' in n for n in res['notes'])
    # Independent paths: at Table III friction the cycle is born within 3 % of the Hopf
    # speed (stability.critical_speed), not at the bottom of the speed range, and a plain
    # simulate() from the developed shimmy at the persistence speed keeps shimmying.
    v_p = res['persistence_speed_mps']
    assert v_p == pytest.approx(critical_speed(p).speed, rel=0.05)
    traj = simulate(p, v_p, 60.0, pulses=[], z0=developed_shimmy(p, v_p), h_max=H_MAX_CYCLE)
    assert shimmy.amplitude(traj.a_lateral[traj.t > 59.0]) > 1.0
