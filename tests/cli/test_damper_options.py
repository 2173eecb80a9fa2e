"""The damper options of `run` and `occurrence`: bad values stop the command before any node.

Each row runs the installed `caster-bench` in a scratch folder: exit 2, one line on stderr
naming the value and its limit (or what is missing), no traceback, nothing written. And the
report refuses the JSON of an occurrence run with the damper.
"""

from __future__ import annotations

import json
import subprocess

import pytest

ROWS = [
    (['run', '--damper', '-1'], ('gain=-1', '[0, 100]')),
    (['run', '--damper', 'nan'], ('gain=nan',)),
    (['run', '--damper', '0.01', '--yaw-gain', '2000'], ('yaw_gain=2000', '[0, 1000]')),
    (['run', '--yaw-gain', '1'], ('--yaw-gain 1', '--damper')),
    (['run', '--loop-delay', '0.1'], ('loop_delay_s=0.1', '[0, 0.05]')),
    (['run', '--loop-delay', '-0.001'], ('loop_delay_s=-0.001',)),
    (['occurrence', '--damper', 'x'], ("gain='x'",)),
    (['occurrence', '--loop-delay', '0.002'], ('--loop-delay 0.002', '--damper')),
    (['occurrence', '--yaw-gain', '0.5'], ('--yaw-gain 0.5', '--damper')),
    (['occurrence', '--damper', '0.01', '--loop-delay', 'inf'], ('loop_delay_s=inf',)),
]


def _cli(args, cwd):
    return subprocess.run(['caster-bench', *args], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


@pytest.mark.parametrize('args, words', ROWS, ids=[' '.join(r[0]) for r in ROWS])
def test_a_bad_damper_option_is_one_line_and_exit_2(tmp_path, args, words):
    res = _cli(args, tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and all(w in lines[0] for w in words), res.stderr
    assert 'Traceback' not in res.stderr and not list(tmp_path.iterdir())


def test_the_report_refuses_occurrence_speeds_measured_with_the_damper(tmp_path):
    bench = tmp_path / 'damped.json'
    bench.write_text(json.dumps([{'case': 1, 'occurrence_speed_mps': 1.25,
                                  'damper': {'gain': 0.01, 'yaw_gain': 0.0,
                                             'loop_delay_s': 0.001}}]))
    res = _cli(['report', '--bench-json', str(bench), '--out', str(tmp_path / 'r.md')],
               tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    assert 'with the swivel damper' in res.stderr and len(res.stderr.splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ['damped.json']
