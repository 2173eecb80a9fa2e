"""`caster-bench damper` and `caster-bench chart --damper-*` end to end (the installed CLI).

The critical speeds are checked against the reference's own linearisation with c_A + g
(ideal actuator), the occurrence speeds against the physics they stand for (the damped
caster shimmies later, near its critical speed), bad input against the one-line rule.
"""

import json
import math
import subprocess

import pytest

from tests.physics import reference_model as rm

# scheduled first (conftest.py): a group of a minute or more
pytestmark = pytest.mark.heavy


# The offline commands take cli_env (local part, beside the physics); only the bench test
# starts nodes (ros_env, DDS part).
def _cli(*args, env=None):
    return subprocess.run(['caster-bench', *args], capture_output=True, text=True,
                          env=env, timeout=600)


def test_damper_json_per_gain_offline(cli_env):
    res = _cli('damper', '--case', '1', '--gains', '0,0.01', '--offline', '--json',
               env=cli_env)
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)
    assert [r['gain'] for r in rows] == [0.0, 0.01]
    for r in rows:
        assert r['delay_s'] == 0.0
        for key in ('occurrence_speed_mps', 'critical_speed_mps', 'peak_torque_nm',
                    'peak_power_w'):
            assert r[key] is not None and math.isfinite(r[key]), key
        ref = rm.critical_speed(rm.case_params(1, c_A=rm.case_params(1)['c_A'] + r['gain']))
        assert r['critical_speed_mps'] == pytest.approx(ref[0], rel=1e-6)
        # the ten-second criterion with friction lies a little above the linear speed
        assert 0.0 <= r['occurrence_speed_mps'] - r['critical_speed_mps'] < 0.1
        assert r['occurrence_source'] == 'offline' and r['torque_run_shimmies'] is False
    assert rows[0]['peak_torque_nm'] == 0.0
    assert rows[1]['peak_torque_nm'] > 0.0
    assert rows[1]['occurrence_speed_mps'] > rows[0]['occurrence_speed_mps'] + 0.2


def test_damper_on_the_bench_in_lockstep(ros_env):
    """The real nodes on DDS: sim_node in lockstep, swivel_damper_node, detector."""
    res = _cli('damper', '--case', '1', '--gains', '0.01', '--resolution', '0.05',
               '--real-time-factor', '4', '--json', env=ros_env)
    assert res.returncode == 0, res.stderr
    (row,) = json.loads(res.stdout)
    assert row['occurrence_source'] == 'bench'
    ref = rm.critical_speed(rm.case_params(1, c_A=rm.case_params(1)['c_A'] + 0.01))
    assert row['critical_speed_mps'] == pytest.approx(ref[0], rel=1e-6)
    # the bench's 1 kHz hold adds half a period of delay, which up to a few ms raises the
    # critical speed a little; the dead band of the swivel friction raises it too
    assert 0.0 <= row['occurrence_speed_mps'] - ref[0] < 0.15


def test_delay_study_plot_is_a_new_file(cli_env, tmp_path):
    plot = tmp_path / 'delay.png'
    res = _cli('damper', '--case', '1', '--gains', '0.01', '--delay-study', '--plot',
               str(plot), '--json', env=cli_env)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    delays = [p['delay_s'] for p in out['points']]
    assert delays[0] == 0.0 and delays[-1] == pytest.approx(0.02) and len(delays) == 21
    assert plot.stat().st_size > 1000
    before = plot.read_bytes()
    again = _cli('damper', '--delay-study', '--plot', str(plot), env=cli_env)
    assert again.returncode == 2 and plot.read_bytes() == before
    assert 'never overwritten' in again.stderr and len(again.stderr.splitlines()) == 1


@pytest.mark.parametrize('args, words', (
    (('--gains', '0.01,-1'), ('gain=-1', '[0, 100]')),
    (('--gains', ','), ('gains=', 'no gain')),
    (('--delay', '0.2'), ('delay_s=0.2', '0.1')),
    (('--bandwidth', '0'), ('bandwidth_hz=0', '(0,')),
    (('--limit', 'nan'), ('torque_limit_nm=nan',)),
    (('--plot', 'x.png'), ('--plot', '--delay-study')),
))
def test_damper_bad_input_is_one_line_exit_2(cli_env, args, words):
    res = _cli('damper', *args, env=cli_env)
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert all(w in res.stderr for w in words), res.stderr
    assert 'Traceback' not in res.stderr


def test_chart_with_the_damper_on(cli_env, tmp_path):
    res = _cli('chart', '--eccentric-lengths', '0.02', '--speeds', '0.5:2:8', '--workers',
               '1', '--no-cache', '--no-plot', '--quiet', '--damper-gain', '0.01',
               '--out', str(tmp_path), '--json', env=cli_env)
    assert res.returncode == 0, res.stderr
    design = json.loads(res.stdout)['designs'][0]
    ref = rm.critical_speed(rm.case_params(1, c_A=rm.case_params(1)['c_A'] + 0.01))
    assert design['critical_speed_mps'] == pytest.approx(ref[0], rel=1e-6)
    assert design['occurrence_speed_mps'] > 1.0     # the open loop's is 0.72 m/s
