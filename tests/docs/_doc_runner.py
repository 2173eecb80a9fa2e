"""Running the docs' command lines: a scratch directory that looks like the checkout.

Commands run with ``bash -c`` in a scratch directory holding links to the checkout's
``src``, ``tests``, ``config``, ``scripts``, ``.venv`` and ``ros2_ws`` (so ``grep ... src``,
``source .venv/bin/activate`` and relative bag paths work) and a copy of ``docs/data``;
what they write (``out/``, ``bags/``, parameter files) stays there. The scripts that set
up or test the checkout itself (``./scripts/...``) run in the checkout: setup.sh stamps
its own paths. Each command of a fenced block runs after the block's earlier shell set-up
lines (``source``, ``cd``).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

from tests.docs.doc_commands import is_setup, ROOT  # noqa: F401 - is_setup: for the tests

LINKED = ('src', 'tests', 'config', 'scripts', '.venv', 'ros2_ws', 'conftest.py',
          'pytest.ini', 'requirements.txt')


def make_scratch(path: Path) -> Path:
    """Lay out the scratch directory at ``path``."""
    path.mkdir(parents=True, exist_ok=True)
    for name in LINKED:
        if (ROOT / name).exists() and not (path / name).exists():
            (path / name).symlink_to(ROOT / name)
    (path / 'docs').mkdir(exist_ok=True)
    if not (path / 'docs' / 'data').exists():
        shutil.copytree(ROOT / 'docs' / 'data', path / 'docs' / 'data')
    (path / 'out').mkdir(exist_ok=True)
    return path


# The input the docs' calibrate lines name (shimmy.csv: "a recorded shimmy ... or a CSV"),
# written by the documented `caster-bench simulate ... --csv FILE`.
INPUTS = ['caster-bench simulate --case 1 --speed 2 --duration 12 --csv shimmy.csv']


def make_inputs(scratch: Path, env: dict) -> None:
    """Write the docs' input files into the scratch directory (AssertionError if one fails)."""
    for text in INPUTS:
        r = run(text, scratch, env, 300.0)
        assert r.returncode == 0, report(text, r)


def cwd_for(text: str, scratch: Path) -> Path:
    """Where a command runs: the checkout for its own scripts, else the scratch dir."""
    words = text.split()
    first = words[1] if '=' in words[0] and len(words) > 1 else words[0]
    return ROOT if first.startswith('./scripts/') else scratch


def run(text: str, scratch: Path, env: dict, timeout: float, prelude: list[str] = (),
        **kw) -> subprocess.CompletedProcess:
    """Run one command line with bash (after the ``prelude`` lines); its CompletedProcess."""
    script = '\n'.join([*prelude, text])
    env = dict(env, CASTER_DOCS_SCRATCH=str(scratch))
    # A group of its own, killed whole on a timeout: subprocess.run would kill bash alone and
    # then wait for ever on the pipes its children (nodes, a nested pytest) still hold.
    with subprocess.Popen(['bash', '-c', script], cwd=cwd_for(text, scratch), env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          stdin=subprocess.DEVNULL, start_new_session=True, **kw) as proc:
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, err = proc.communicate()
            raise AssertionError(f'$ {text}\nstill running after {timeout:g} s (killed)\n'
                                 f'--- stdout ---\n{out[-4000:]}\n--- stderr ---\n'
                                 f'{err[-4000:]}') from None
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def start(text: str, scratch: Path, env: dict, prelude: list[str] = ()) -> subprocess.Popen:
    """Start a long-running command (its own process group; stdout+stderr to a pipe)."""
    script = '\n'.join([*prelude, f'exec {text}'])
    env = dict(env, CASTER_DOCS_SCRATCH=str(scratch))
    return subprocess.Popen(['bash', '-c', script], cwd=cwd_for(text, scratch), env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            stdin=subprocess.DEVNULL, start_new_session=True)


def report(text: str, result: subprocess.CompletedProcess) -> str:
    """Return what to show when a command failed."""
    return (f'$ {text}\nexit {result.returncode}\n--- stdout ---\n{result.stdout[-4000:]}'
            f'\n--- stderr ---\n{result.stderr[-4000:]}')


def python_exe() -> str:
    """Return the venv's python (the one the docs' snippets run with)."""
    return os.path.join(str(ROOT), '.venv', 'bin', 'python')


def run_unit(unit, scratch: Path, env: dict, timeout: float) -> None:
    """Run a unit's lines in order, each after the unit's earlier set-up lines (exit 0 each).

    A python snippet runs as a file with the venv's python. AssertionError on a failure.
    """
    from tests.docs.doc_commands import is_long_running, runnable
    prelude: list[str] = []
    for c, kind in unit:
        if c.source == 'python':
            snippet = scratch / f'snippet_{c.line}.py'
            snippet.write_text(c.text + '\n')
            r = run(f'{python_exe()} {snippet}', scratch, env, timeout)
            assert r.returncode == 0, report(f'{c.where()} python snippet', r)
            continue
        text = runnable(c, kind)
        assert not is_long_running(text), f'{c.where()}: {text} runs until Ctrl-C'
        r = run(text, scratch, env, timeout, prelude)
        assert r.returncode == 0, f'{c.where()}\n' + report(text, r)
        if is_setup(c.text):
            prelude.append(c.text)
