"""Run `caster-bench` command lines cheaply: one preloaded process, one fork per command.

A table of hundreds of bad inputs cannot start hundreds of interpreters (about a second
each to import numba, scipy and matplotlib). This module is both ends of a small server:

* :class:`ForkRunner` (the test side) starts ``python tests/cli/_forkrun.py`` once per
  test session (per xdist worker) and sends it one JSON request per command line;
* the server imports every command once (and loads the compiled solver), then for each
  request forks a child that is what ``caster-bench ARGS`` would be: its own process
  group, working directory and environment, stdin/stdout/stderr on the files asked for
  (``/dev/full``, a pipe whose reader is gone, a capture file), ``main(argv)`` and the
  interpreter's own last flush of stdout. The server waits for it with a timeout (a hang is
  killed and reported, never waited for), optionally sends it a signal once a file appears
  or after a delay, and reports any process of the child's group still alive after it
  exited (a worker left behind).

The child runs the same ``caster_bench.cli.main.main`` the console script runs; the tables
keep a few rows that start the real executable to show the two agree.
"""

from __future__ import annotations

import glob
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@dataclass
class Result:
    """What one command did: exit status, output, wall time, and what went wrong around it."""

    returncode: int          # exit status, or -N when killed by signal N
    stdout: str
    stderr: str
    seconds: float
    timed_out: bool          # killed by the runner after the timeout
    leftover: bool           # processes of its group still alive after it exited

    @property
    def lines(self) -> list[str]:
        """Return the non-empty lines of stderr."""
        return [ln for ln in self.stderr.splitlines() if ln.strip()]


class ForkRunner:
    """The test side: one server process, :meth:`run` per command line."""

    def __init__(self):
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve())],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, cwd=ROOT, env=dict(os.environ),
                                     start_new_session=True)
        ready = self.proc.stdout.readline()
        if ready.strip() != 'ready':
            raise RuntimeError(f'the fork runner did not start: {ready!r}')

    def run(self, argv, cwd, env: dict | None = None, stdin: str | None = None,
            stdout: str | None = None, timeout: float = 60.0, signal_name: str | None = None,
            signal_when: str | None = None, signal_after: float = 0.0,
            file_size_limit: int | None = None) -> Result:
        """Run ``caster-bench ARGV`` in ``cwd``; see the module doc.

        ``stdout``: a path the command's stdout is opened on (``/dev/full``), or ``'pipe'``
        for a pipe whose reader has gone (EPIPE); default captured. ``signal_name`` is sent
        ``signal_after`` seconds after a file matching ``signal_when`` (a glob pattern)
        exists, or after the start. ``file_size_limit`` [bytes]: no file the command writes
        may grow beyond it (RLIMIT_FSIZE; a write beyond fails with EFBIG, as on a full disk).
        """
        req = {'argv': [str(a) for a in argv], 'cwd': str(cwd),
               'env': dict(os.environ if env is None else env), 'stdin': stdin,
               'stdout': stdout, 'timeout': timeout, 'signal': signal_name,
               'signal_when': signal_when, 'signal_after': signal_after,
               'file_size_limit': file_size_limit}
        self.proc.stdin.write(json.dumps(req) + '\n')
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError('the fork runner died')
        return Result(**json.loads(line))

    def close(self) -> None:
        """Stop the server."""
        if self.proc.poll() is None:
            self.proc.stdin.close()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture(scope='session')
def cli_runner():
    """Yield the session's :class:`ForkRunner`."""
    runner = ForkRunner()
    yield runner
    runner.close()


# ------------------------------------------------------------------------------ server

def _preload() -> None:
    from caster_bench.cli import main as cli_main
    cli_main.build_parser()                      # every command module and what it imports
    import caster_bench.figures  # noqa: F401  matplotlib with its backend
    from caster_sim.physics.params import CasterParams
    from caster_sim.physics.simulate import simulate
    simulate(CasterParams(), 1.0, 0.01, pulses=[])     # the compiled solver, loaded once


def _child(req: dict, out_path: str, err_path: str) -> None:
    """Become ``caster-bench ARGV`` (never returns)."""
    code = 1
    try:
        os.setpgid(0, 0)
        os.chdir(req['cwd'])
        os.environ.clear()
        os.environ.update(req['env'])
        fd = os.open(req['stdin'] or os.devnull, os.O_RDONLY)
        os.dup2(fd, 0)
        if req['stdout'] == 'pipe':
            r, w = os.pipe()
            os.close(r)                          # the reader is gone: writes give EPIPE
            os.dup2(w, 1)
        else:
            os.dup2(os.open(req['stdout'] or out_path, os.O_WRONLY | os.O_CREAT), 1)
        os.dup2(os.open(err_path, os.O_WRONLY | os.O_CREAT), 2)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        if req['file_size_limit'] is not None:
            import resource
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)      # EFBIG instead of a kill
            resource.setrlimit(resource.RLIMIT_FSIZE, (req['file_size_limit'],) * 2)
        sys.argv = ['caster-bench', *req['argv']]
        from caster_bench.cli.main import main
        try:
            code = main(req['argv'])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        try:                                     # what the interpreter does at exit
            sys.stdout.flush()
        except Exception as exc:  # noqa: BLE001 - reported as CPython reports it
            os.write(2, f'Exception ignored on flushing sys.stdout: {exc!r}\n'.encode())
            code = 120
        try:
            sys.stderr.flush()
        except Exception:  # noqa: BLE001
            pass
    except BaseException:  # noqa: BLE001 - a traceback, as the interpreter prints it
        import traceback
        try:
            traceback.print_exc()
            sys.stderr.flush()
        except Exception:  # noqa: BLE001
            pass
        code = 1
    finally:
        os._exit(code & 0xFF if code >= 0 else 1)


def _group_members(pgid: int) -> list[str]:
    """Return 'pid state command' of the live processes of group ``pgid``.

    A zombie is dead (killed, waiting for init to reap it: on a loaded machine that
    takes a while), so it is not one.
    """
    out = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat', 'rb') as f:
                stat = f.read().decode('utf-8', 'replace')
            with open(f'/proc/{entry}/cmdline', 'rb') as f:
                cmd = f.read(300).replace(b'\0', b' ').decode('utf-8', 'replace').strip()
        except OSError:
            continue
        # pid (comm) state ppid pgrp ...: comm may hold spaces and parentheses
        fields = stat[stat.rindex(')') + 2:].split()
        if int(fields[2]) == pgid and fields[0] not in ('Z', 'X'):
            out.append(f'{entry} {fields[0]} {cmd}')
    return out


def _group_alive(pgid: int) -> bool:
    return bool(_group_members(pgid))


def _serve_one(req: dict, tmp: str) -> dict:
    out_path = os.path.join(tmp, 'stdout')
    err_path = os.path.join(tmp, 'stderr')
    for p in (out_path, err_path):
        open(p, 'w').close()
    sys.stdout.flush()
    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:
        _child(req, out_path, err_path)
    try:
        os.setpgid(pid, pid)                    # no race with the child's own setpgid
    except OSError:
        pass
    deadline = t0 + req['timeout']
    sig_at = None if req['signal'] and req['signal_when'] else (
        t0 + req['signal_after'] if req['signal'] else None)
    timed_out, status = False, None
    while status is None:
        done, st = os.waitpid(pid, os.WNOHANG)
        if done:
            status = st
            break
        now = time.monotonic()
        if req['signal']:
            if sig_at is None and glob.glob(req['signal_when']):
                sig_at = now + req['signal_after']
            if sig_at is not None and now >= sig_at:
                os.kill(pid, getattr(signal, req['signal']))
                req['signal'] = None
        if now > deadline:
            timed_out = True
            os.killpg(pid, signal.SIGKILL)
            _, status = os.waitpid(pid, 0)
            break
        time.sleep(0.005)
    seconds = time.monotonic() - t0
    leftover = False
    if _group_alive(pid):                       # give a dying worker a moment, then tell
        end = time.monotonic() + 2.0
        while _group_alive(pid) and time.monotonic() < end:
            time.sleep(0.02)
        left = _group_members(pid)
        leftover = bool(left)
        if leftover:
            os.killpg(pid, signal.SIGKILL)
            with open(err_path, 'a') as f:       # which, for the test's message
                f.write('\n[forkrun] still alive 2 s after it exited: ' + '; '.join(left))
    code = os.waitstatus_to_exitcode(status)

    def read(path):
        with open(path, 'rb') as f:
            return f.read(200_000).decode('utf-8', 'replace')
    return {'returncode': code, 'stdout': read(out_path) if not req['stdout'] else '',
            'stderr': read(err_path), 'seconds': seconds, 'timed_out': timed_out,
            'leftover': leftover}


def serve() -> None:
    """Serve (module doc): one JSON request a line on stdin, one reply a line on stdout."""
    _preload()
    print('ready', flush=True)
    with tempfile.TemporaryDirectory(prefix='caster-forkrun-') as tmp:
        for line in sys.stdin:
            reply = _serve_one(json.loads(line), tmp)
            sys.stdout.write(json.dumps(reply) + '\n')
            sys.stdout.flush()


if __name__ == '__main__':
    sys.path.insert(0, str(ROOT))
    serve()
