"""`caster-bench chart`: bad input is refused with the value named; output and bench work."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from tests.chart._helpers import SRC

from caster_bench.cli.main import main


def run_main(capsys, *args):
    try:
        code = main(['chart', *args])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize('args, needle', [
    (['--param', 'foo=1,2'], "unknown parameter 'foo'"),
    (['--param', 'c_A=-1,0.01'], 'c_A=-1 N*m*s/rad is outside the allowed range [0, 100]'),
    (['--param', 'mu_theta=0.01,abc'], "'abc' is not a number"),
    (['--param', 'c_A'], "--param 'c_A' must be NAME=v1,v2,..."),
    (['--param', 'eccentric_length=0.02,0.03'], 'use --eccentric-lengths'),
    (['--param', 'peak=5,20', '--param', 'peak=50,80'], '--param peak given more than once'),
    (['--param', 'K_Ay=1e4,1e4'], '--param K_Ay: a value is given twice'),
    (['--speeds', ''], '--speeds: the list is empty'),
    (['--speeds', '1.0,0.5,2'], 'speeds must increase strictly: 0.5 follows 1'),
    (['--speeds', '1.0,1.0'], 'speeds must increase strictly: 1 follows 1'),
    (['--speeds', '0.5,20'], 'speed=20 m/s is outside the allowed range [0.05, 15] m/s'),
    (['--speeds', '0.5,,1'], 'an empty entry'),
    (['--speeds', '2:1:5'], 'STOP=1 must be above START=2'),
    (['--eccentric-lengths', '0.03,0.02'], 'eccentric lengths must increase strictly'),
    (['--eccentric-lengths', '0.02,0.06'], "eccentric length 0.06 m is outside Table II's range"),
    (['--workers', '0'], 'workers=0'),
    (['--duration', '5'], 'duration=5 s is too short for the ten-second criterion'),
    (['--resolution', '0'], 'resolution=0 m/s is outside the allowed range'),
    (['--threshold', '-1'], 'threshold=-1'),
    (['--scheduler', 'nonsense'], "--scheduler 'nonsense': cannot reach the Dask scheduler"),
])
def test_bad_input_exits_2_naming_the_value(capsys, tmp_path, args, needle):
    code, out, err = run_main(capsys, *args, '--out', str(tmp_path), '--no-cache', '--quiet')
    assert code == 2, (out, err)
    assert needle in err, err
    assert not list(tmp_path.iterdir())   # nothing was computed or written


def test_too_large_grid_is_refused_with_its_size(capsys, tmp_path):
    values = ','.join(f'{0.001 * (i + 1):g}' for i in range(1000))
    mus = ','.join(f'{0.0001 * (i + 1):g}' for i in range(1000))
    t0 = time.perf_counter()
    code, _, err = run_main(capsys, '--param', f'c_A={values}', '--param', f'mu_theta={mus}',
                            '--out', str(tmp_path), '--no-cache', '--quiet')
    assert code == 2
    assert '7 eccentric lengths x 1000 c_A values x 1000 mu_theta values x 60 speeds' in err
    assert '420,000,000 points' in err and 'TB of memory' in err and 'refusing' in err
    assert time.perf_counter() - t0 < 20    # refused up front, nothing built


def test_chart_json_and_files(capsys, tmp_path):
    code, out, err = run_main(
        capsys, '--eccentric-lengths', '0.02,0.0225', '--speeds', '0.5,0.65,0.8,1.0',
        '--param', 'mu_theta=0.00128,0.01', '--resolution', '0.05', '--out', str(tmp_path),
        '--cache-dir', str(tmp_path / 'cache'), '--json', '--quiet', '--workers', '2')
    assert code == 0, err
    doc = json.loads(out)
    assert len(doc['designs']) == 4
    d = doc['designs'][1]
    assert d['mu_theta'] == 0.01 and d['case'] == 1
    assert doc['designs'][2]['mass_properties'] == 'r_a, I_C interpolated linearly in Table II'
    assert 'interpolated linearly in Table II' in doc['note']
    for key in ('points_csv', 'designs_csv', 'json', 'plot'):
        assert os.path.getsize(doc['files'][key]) > 0
    # The same command again: every point from the cache.
    code, out, _ = run_main(
        capsys, '--eccentric-lengths', '0.02,0.0225', '--speeds', '0.5,0.65,0.8,1.0',
        '--param', 'mu_theta=0.00128,0.01', '--resolution', '0.05', '--out', str(tmp_path),
        '--cache-dir', str(tmp_path / 'cache'), '--json', '--quiet', '--workers', '2')
    again = json.loads(out)
    assert all(s['simulated'] == 0 for s in again['stats']['points'].values())
    assert again['stats']['points']['grid']['cached'] == 16
    assert again['designs'] == doc['designs']


def test_bench_json_prints_the_figures(capsys, tmp_path):
    code, out, err = run_main(capsys, '--bench', '--json', '--quiet', '--eccentric-lengths',
                              '0.02,0.05', '--speeds', '0.5:8:6', '--out', str(tmp_path),
                              '--no-plot')
    assert code == 0, err
    f = json.loads(out)
    for key in ('simulated_s', 'wall_s', 'baseline_wall_s', 'speedup', 'integrated_s',
                'cpu_s', 'baseline_cpu_s', 'grid_points', 'points', 'machine'):
        assert key in f, key
    assert f['grid_points'] == 12 and f['grid_simulated_s'] == 12 * 12.0
    assert f['simulated_s'] == f['points'] * 12.0
    assert f['verdicts_agree'] is True
    assert f['speedup'] == pytest.approx(f['baseline_wall_s'] / f['wall_s'])


def _env():
    env = os.environ.copy()
    env['PYTHONPATH'] = os.pathsep.join(
        [str(SRC / 'caster_sim'), str(SRC / 'caster_bench')] + (
            [env['PYTHONPATH']] if env.get('PYTHONPATH') else [])) if not _installed() \
        else env.get('PYTHONPATH', '')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _installed() -> bool:
    import caster_bench
    return 'site-packages' in caster_bench.__file__


def test_ctrl_c_keeps_finished_points_and_says_how_to_resume(tmp_path):
    cache = tmp_path / 'cache'
    # 4200 points: the sweep cannot end between its fifth point and the signal
    cmd = [sys.executable, '-m', 'caster_bench.cli.main', 'chart', '--cache-dir', str(cache),
           '--speeds', '0.5:8:600', '--out', str(tmp_path / 'out'), '--no-plot', '--quiet']
    # SIGINT as a terminal's Ctrl-C finds it: a runner started in the background passes
    # it on ignored (SIG_IGN), and Python then installs no KeyboardInterrupt for it (the
    # fresh-clone runs: the sweep ran to its end, exit 0)
    proc = subprocess.Popen(cmd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        points = cache / 'points.jsonl'
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (
                not points.exists() or len(points.read_bytes().splitlines()) < 5):
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        at = len(points.read_bytes().splitlines()) if points.exists() else 0
        running = proc.poll() is None
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, (err, out[-500:], f'{at} points when signalled', running,
                                    len(points.read_bytes().splitlines()))
    assert 'interrupted' in err and 'run the same command again to resume' in err
    kept = len(points.read_bytes().splitlines())
    assert 5 <= kept < 4200
