"""What `chart`'s map mode, the chart's workers and `simulate --json` tell a user.

In this process (caster_bench.cli.main), as the other CLI tests of the chart.

The map's answer in words and in JSON, checked against the independent reference's
critical speed at the design the answer names; the map benchmark runs; the workers are
named in words; the verdict times of `simulate --json` on the run's clock and after the
hit, the same wherever the hit is.
"""

from __future__ import annotations

import json
import re
from types import SimpleNamespace

import pytest

from caster_bench.chart.sweep import workers_text
from tests.design.test_design_cli import run_main
from tests.physics import reference_model as rm


def _cli(capsys, *args):
    """Run `caster-bench ARGS` in this process: returncode, stdout, stderr."""
    return SimpleNamespace(**dict(zip(('returncode', 'stdout', 'stderr'),
                                      run_main(capsys, *args))))


MAP = ('chart', '--x', 'e=0.02:0.05', '--y', 'c_A=0.005:0.05', '--points', '12')


def test_the_map_says_its_answer_in_words_and_in_json(capsys, tmp_path):
    res = _cli(capsys, *MAP, '--speed', '2.5', '--samples', '0', '--no-plot', '--out',
               str(tmp_path / 'words'))
    assert res.returncode == 0, res.stderr
    m = re.search(r'linear critical speed from ([\d.]+) m/s \(e=([\d.]+) m, '
                  r'c_A=([\d.]+) N\*m\*s/rad\) to ([\d.]+) m/s', res.stdout)
    assert m, res.stdout
    low, e, c_a = (float(g) for g in m.groups()[:3])
    assert (e, c_a) == (0.02, 0.005)       # the corner with the least damping
    ref = rm.critical_speed(rm.case_params(1, c_A=0.005))[0]
    assert low == pytest.approx(ref, abs=1e-3)       # printed to 1 mm/s
    assert re.search(r'at 2\.5 m/s: \d+ of 144 designs \([\d.]+ %\) run straight stably',
                     res.stdout), res.stdout
    assert "{'scanned'" not in res.stdout + res.stderr     # no raw dict
    js = _cli(capsys, *MAP, '--speed', '2.5', '--samples', '0', '--no-plot', '--json',
              '--out', str(tmp_path / 'json'))
    assert js.returncode == 0, js.stderr
    summary = json.loads(js.stdout)['summary']
    assert summary['critical_speed_min_mps'] == pytest.approx(ref, rel=1e-6)
    assert summary['at_min'] == {'e': 0.02, 'c_A': 0.005}
    doc = json.loads((tmp_path / 'json' / 'map.json').read_text())
    vc = [v for row in doc['critical_speed_mps'] for v in row]
    stable = sum(1 for v in vc if v is None or v > 2.5)
    assert summary['stable_at_speed'] == stable and summary['designs'] == 144
    assert summary['no_critical_speed'] == sum(v is None for v in vc)


def test_the_map_with_the_speed_axis_gives_each_sample_column(capsys, tmp_path):
    res = _cli(capsys, 'chart', '--x', 'e=0.02:0.05', '--y', 'speed=0.2:3', '--points',
               '12', '--samples', '2', '--workers', '1', '--no-cache', '--quiet', '--no-plot',
               '--out', str(tmp_path))
    assert res.returncode == 0, res.stderr
    col = re.search(r'e=0\.02 m: critical speed ([\d.]+) m/s, occurrence speed ([\d.]+) m/s, '
                    r'lowest stable limit cycle ([\d.]+) m/s', res.stdout)
    assert col, res.stdout
    crit, occ, cycle = (float(g) for g in col.groups())
    assert crit == pytest.approx(rm.reference_critical_speed(1), abs=1e-3)
    assert crit < cycle <= occ < crit + 0.1          # the bistable band, then the hit


def test_the_map_benchmark_runs_and_its_loop_agrees(capsys):
    res = _cli(capsys, *MAP[:-1], '10', '--benchmark', '--json')
    assert res.returncode == 0, res.stderr[-3000:]
    f = json.loads(res.stdout)
    assert f['points'] == 100 and f['brute_points_run'] == 100
    assert f['brute_same_stable_set'] is True and f['brute_max_rel_diff'] < 1e-6
    assert f['scan_max_rel_diff'] < 1e-6
    safe, brute = f['vary']['safe_linear'], f['vary']['brute_safe_linear']
    assert len(safe) == len(brute) >= 1
    for (lo, hi), (b_lo, b_hi) in zip(safe, brute):
        assert (lo, hi) == pytest.approx((b_lo, b_hi), rel=1e-6)


@pytest.mark.parametrize('n, kind, text', (
    (2, 'processes', '2 local worker processes'), (1, 'processes', '1 local worker process'),
    (1, 'serial', 'this process (serial)'), (3, 'dask', '3 Dask workers')))
def test_workers_are_named_in_words(n, kind, text):
    assert workers_text(n, kind) == text


def test_simulate_gives_the_verdict_on_the_runs_clock_and_after_the_hit(capsys):
    runs = []
    for hit in ('0.5', '1.25'):
        res = _cli(capsys, 'simulate', '--case', '1', '--speed', '0.5', '--duration', '4',
                   '--hit-time', hit, '--json')
        assert res.returncode == 0, res.stderr
        runs.append(json.loads(res.stdout))
    for r, hit in zip(runs, (0.5, 1.25)):
        assert r['shimmy'] is False and r['t_hit_s'] == hit
        assert r['verdict_after_hit_s'] == pytest.approx(r['verdict_time_s'] - hit, abs=1e-9)
    # straight running until the hit: the decay after it does not depend on when it comes
    assert runs[0]['verdict_after_hit_s'] == pytest.approx(runs[1]['verdict_after_hit_s'],
                                                           abs=1e-3)
    text = _cli(capsys, 'simulate', '--case', '1', '--speed', '0.5', '--duration', '4').stdout
    assert f"{runs[0]['verdict_after_hit_s']:.3f} s after the hit at t = 0.5 s" in text, text
