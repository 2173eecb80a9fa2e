"""Run `caster-bench` as a user does (on PATH from the colcon install).

For the identification and calibration tests; and the rig bags the tests share.
"""

from __future__ import annotations

import json
import os
import subprocess

from tests.integration._harness import tracebacks


def caster_bench(*args: str, env=None, timeout: float = 180.0) -> subprocess.CompletedProcess:
    """`caster-bench ARGS` with this run's DDS domain; output as text."""
    env = dict(os.environ if env is None else env, PYTHONUNBUFFERED='1')
    return subprocess.run(['caster-bench', *args], env=env, capture_output=True, text=True,
                          timeout=timeout)


def in_process(*args: str) -> subprocess.CompletedProcess:
    """Run `caster-bench ARGS` in this process (same code, no start-up cost).

    For the commands that do not start nodes; return the exit code and output as a
    CompletedProcess.
    """
    import contextlib
    import io

    from caster_bench.cli.main import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:
            code = exc.code
    return subprocess.CompletedProcess(['caster-bench', *args], code, out.getvalue(),
                                       err.getvalue())


def json_of(res: subprocess.CompletedProcess) -> dict:
    assert res.returncode == 0, f'exit {res.returncode}\n{res.stdout}\n{res.stderr}'
    assert not tracebacks(res.stderr), res.stderr
    return json.loads(res.stdout)


def bad_input(res: subprocess.CompletedProcess, *words: str) -> str:
    """Exit 2, one line on stderr naming what is wrong (each of ``words``), no traceback."""
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2, f'exit {res.returncode}\n{res.stdout}\n{res.stderr}'
    assert len(lines) == 1 and not tracebacks(res.stderr), res.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def record_swing(bag_dir, *sets: str) -> str:
    """Record a free swing on DDS with `caster-bench rig` (real rig node, recorder); return it."""
    args = ['rig', '--bag-dir', str(bag_dir), '--json', '--real-time-factor', '5']
    for s in sets:
        args += ['--set', s]
    out = json_of(caster_bench(*args))
    assert os.path.isdir(out['bag'])
    return out['bag']
