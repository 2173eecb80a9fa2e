"""What a command does when its output cannot be written, or when it is stopped half-way.

* standard output on ``/dev/full``: one line on stderr, exit 1 (``--help`` too); on a pipe
  whose reader has gone (``| head -c 10``): exit 141 and no traceback;
* Ctrl-C (SIGINT) or SIGTERM in the middle of writing a file, a bag or a chart: exit 130 or
  143, one line, no file under its final name, no temporary file left, no worker process
  left, and the next run is not blocked;
* a file that cannot grow (RLIMIT_FSIZE: the write fails as on a full disk): one line
  naming the file, exit 1, nothing left under its name.

The commands run through the fork runner (tests/cli/_forkrun.py): the child is what the
console script would be, with its stdio on the files given.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from tests.bag._helpers import write_bag

MAP = ['chart', '--x', 'c_A=0.01:0.02', '--y', 'K=20000:50000', '--points', '20',
       '--samples', '0', '--no-plot', '--json']
PRINTING = [
    ['stability', '--json'],
    ['stability', '--case', '2'],
    ['simulate', '--case', '1', '--speed', '1', '--duration', '2', '--json'],
    ['simulate', '--case', '1', '--speed', '1', '--duration', '2'],
    ['design', '--safe-speed', '--linear-only', '--json'],
    ['design', '--vary', 'c_A=0.01:0.02', '--max-speed', '1', '--linear-only'],
    ['damper', '--delay-study', '--json'],
    ['info', '{bag}', '--json'],
    ['info', '{bag}'],
    ['analyze', '{bag}', '--json'],
    ['analyze', '{bag}'],
    ['recover', '{bag}', '-o', '{new}'],
    [*MAP, '--out', '{new}'],
]
COMMANDS = ['analyze', 'calibrate', 'chart', 'cycle', 'damper', 'design', 'fire', 'fitperf',
            'identify', 'info', 'occurrence', 'perf', 'recover', 'report', 'rig', 'run',
            'simulate', 'stability']
HELP = [['--help'], *[[c, '--help'] for c in COMMANDS]]


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    """Return a finished bag of 3 s of Imu, hits and verdicts."""
    path = tmp_path_factory.mktemp('stdout') / 'bag'
    write_bag(path, n_imu=3000)
    return path


def _args(args, bag, tmp_path):
    return [str(bag) if a == '{bag}' else str(tmp_path / 'new') if a == '{new}' else a
            for a in args]


def _clean(tmp_path: Path) -> list[str]:
    """Return what is left in ``tmp_path`` apart from the recovered bag (temporary files)."""
    return sorted(p.name for p in tmp_path.iterdir() if p.name != 'new')


@pytest.mark.parametrize('args', PRINTING + HELP, ids=[' '.join(a) for a in PRINTING + HELP])
def test_stdout_on_a_full_device_is_one_line_and_exit_1(cli_runner, bag, tmp_path, args):
    r = cli_runner.run(_args(args, bag, tmp_path), tmp_path, stdout='/dev/full')
    assert not r.timed_out and 'Traceback' not in r.stderr, r.stderr
    assert r.returncode == 1, (r.returncode, r.stderr)
    errors = [ln for ln in r.lines if 'error' in ln.lower() or 'exception' in ln.lower()]
    assert errors == [ln for ln in r.lines if 'cannot write to standard output' in ln], r.stderr
    assert len(errors) == 1 and 'No space left on device' in errors[0], r.stderr


@pytest.mark.parametrize('args', PRINTING + HELP, ids=[' '.join(a) for a in PRINTING + HELP])
def test_stdout_into_a_closed_pipe_is_a_quiet_141(cli_runner, bag, tmp_path, args):
    r = cli_runner.run(_args(args, bag, tmp_path), tmp_path, stdout='pipe')
    assert not r.timed_out, r.stderr
    assert r.returncode == 141, (r.returncode, r.stderr)
    assert 'Traceback' not in r.stderr and 'Exception ignored' not in r.stderr, r.stderr
    assert not any('error' in ln for ln in r.lines), r.stderr


def test_the_console_script_with_a_closed_pipe(bag, tmp_path):
    """The installed executable, piped into `head -c 0` (which leaves before it writes)."""
    import subprocess
    r = subprocess.run(f'caster-bench info {bag} --json | head -c 0; '
                       'echo "status ${PIPESTATUS[0]}"', shell=True, executable='/bin/bash',
                       capture_output=True, text=True, timeout=120)
    assert r.stdout == 'status 141\n', r.stdout + r.stderr
    assert r.stderr == '', r.stderr


@pytest.mark.parametrize('sig, code', [('SIGINT', 130), ('SIGTERM', 143)])
def test_a_csv_interrupted_while_written_leaves_nothing(cli_runner, tmp_path, sig, code):
    r = cli_runner.run(['simulate', '--case', '1', '--speed', '2', '--duration', '3600',
                        '--csv', 'b.csv'], tmp_path, signal_name=sig,
                       signal_when=str(tmp_path / '.b.csv.*'), signal_after=0.05,
                       timeout=120)
    assert r.returncode == code, (r.returncode, r.stderr)
    assert r.lines == [f'caster-bench simulate: stopped by {sig}'], r.stderr
    assert list(tmp_path.iterdir()) == [], 'a partial file was left'


@pytest.mark.parametrize('args, name', [
    (['simulate', '--case', '1', '--speed', '2', '--duration', '60', '--csv', 'b.csv'], 'b.csv'),
    (['simulate', '--case', '1', '--speed', '2', '--plot', 'p.png'], 'p.png'),
    (['design', '--safe-speed', '--linear-only', '--plot', 'plots'], 'plots'),
    (['damper', '--delay-study', '--plot', 'd.svg'], 'd.svg'),
    ([*MAP, '--out', 'map'], 'map'),
])
def test_a_full_disk_is_one_line_and_leaves_no_partial_file(cli_runner, tmp_path, args, name):
    r = cli_runner.run(args, tmp_path, file_size_limit=2000)
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert 'Traceback' not in r.stderr, r.stderr
    assert len(r.lines) == 1 and 'cannot write' in r.lines[0] and name in r.lines[0], r.stderr
    assert list(tmp_path.iterdir()) == [], 'a partial file or folder was left'


def test_recover_stopped_half_way_leaves_nothing_and_the_next_one_runs(cli_runner, tmp_path):
    bag = tmp_path / 'bag'
    write_bag(bag, n_imu=60_000)
    data = bytearray((bag / 'bag_0.mcap').read_bytes())
    data[len(data) // 2] ^= 0xFF                     # one damaged chunk: a rewrite, not a copy
    (bag / 'bag_0.mcap').write_bytes(data)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    r = cli_runner.run(['recover', str(bag), '-o', 'out'], tmp_path, signal_name='SIGTERM',
                       signal_when=str(tmp_path / '.out.*/*.mcap'), timeout=120)
    assert r.returncode == 143, (r.returncode, r.stderr)
    assert r.lines == ['caster-bench recover: stopped by SIGTERM'], r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag'], 'recover left something'
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before
    again = cli_runner.run(['recover', str(bag), '-o', 'out'], tmp_path, timeout=120)
    assert again.returncode == 0, again.stderr
    assert (tmp_path / 'out' / 'metadata.yaml').is_file()


def test_chart_stopped_by_sigterm_leaves_no_worker(cli_runner, tmp_path):
    r = cli_runner.run(['chart', '--speeds', '0.5:8:600', '--workers', '2', '--no-cache',
                        '--out', 'chart'], tmp_path, signal_name='SIGTERM', signal_after=3.0,
                       timeout=120)
    assert r.returncode == 143, (r.returncode, r.stderr)
    assert r.lines[-1].startswith('caster-bench chart: sweep interrupted'), r.stderr
    assert not r.leftover, ('a worker process outlived the chart', r.stderr[-600:])
    assert 'Traceback' not in r.stderr, r.stderr
    assert not (tmp_path / 'chart').exists()


def test_report_stopped_by_ctrl_c_leaves_no_file_and_no_worker(cli_runner, tmp_path):
    out = tmp_path / 'docs' / 'reproduction.md'
    out.parent.mkdir()
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / 'cache'))
    r = cli_runner.run(['report', '--out', str(out), '--quiet'], tmp_path, env=env,
                       signal_name='SIGINT', signal_after=4.0, timeout=120)
    assert r.returncode == 130, (r.returncode, r.stderr)
    assert len(r.lines) == 1, r.stderr
    assert r.lines[0].startswith('caster-bench report: stopped by SIGINT; sweep interrupted')
    assert not r.leftover, ('a worker process outlived the report', r.stderr[-600:])
    assert sorted(p.name for p in out.parent.iterdir()) == [], 'report left a file'
    shutil.rmtree(tmp_path / 'cache', ignore_errors=True)


def test_chart_workers_die_with_a_killed_chart(cli_runner, tmp_path):
    """SIGKILL leaves no cleanup to the chart: its workers go by themselves (PDEATHSIG)."""
    r = cli_runner.run(['chart', '--speeds', '0.5:8:600', '--workers', '2', '--no-cache',
                        '--out', 'chart'], tmp_path, signal_name='SIGKILL', signal_after=3.0,
                       timeout=120)
    assert r.returncode == -9, (r.returncode, r.stderr)
    assert not r.leftover, ('a worker process outlived the killed chart', r.stderr[-600:])
