"""`caster-bench`: the command line of the caster shimmy test bench.

Every module of this package that defines ``register(subparsers)`` adds one sub-command;
``register`` creates the sub-parser and sets ``func`` (called with the parsed arguments,
returns the exit code). Bad input exits with status 2 and one line naming the value and
its allowed range: values are checked while the arguments are parsed (the types of
``_common``); a ParameterError a command raises later (a limit between two values, a bad
input file) ends the same way.

The ends every command shares are handled here, once:

* standard output that cannot be written (``> /dev/full``, a full disk) ends the command
  with one line on stderr and exit status 1, also for ``--help``; a closed pipe (``| head
  -c 10``) ends it quietly with 141, the status of a process killed by SIGPIPE;
* SIGTERM and SIGHUP stop a command as Ctrl-C does (:class:`Terminated` is a
  KeyboardInterrupt), so its ``finally`` blocks run: worker processes are stopped and
  temporary files removed; the exit status is 130 (SIGINT) or 128 + the signal;
* an output that cannot be written (caster_bench.outputs.OutputError) or any other
  OSError is one line and exit status 1.

Any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import importlib
import io
import os
import pkgutil
import signal
import sys

from caster_sim.physics.params import ParameterError

from .. import cli as _cli_pkg
from ._common import Parser, one_line

EXIT_FAILED = 1
EXIT_PIPE = 128 + signal.SIGPIPE
_STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP: stop the command as Ctrl-C does (cleanup runs)."""

    def __init__(self, signum: int):
        super().__init__()
        self.signum = signum


class StreamError(Exception):
    """Writing standard output failed (not an OSError: argparse would swallow that)."""

    def __init__(self, exc: OSError):
        super().__init__(exc.strerror or str(exc))
        self.errno = exc.errno


class _Guarded:
    """sys.stdout with its write errors raised as :class:`StreamError`."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text):
        """Write ``text``; a failure is a StreamError."""
        try:
            return self._stream.write(text)
        except OSError as exc:
            raise StreamError(exc) from None

    def flush(self):
        """Flush; a failure is a StreamError."""
        try:
            self._stream.flush()
        except OSError as exc:
            raise StreamError(exc) from None

    def __getattr__(self, name):
        return getattr(self._stream, name)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """Build the parser of every sub-command, or of ``command`` alone.

    With a ``command`` of that name, the command starts without importing the others
    (numba, scipy, rclpy).
    """
    parser = Parser(
        prog='caster-bench',
        description='Virtual test bench for the shimmy of wheeled casters (Ioi et al.).')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    names = sorted(m.name for m in pkgutil.iter_modules(_cli_pkg.__path__)
                   if not m.name.startswith('_') and m.name != 'main')
    for name in [command] if command in names else names:
        module = importlib.import_module(f'{_cli_pkg.__name__}.{name}')
        if hasattr(module, 'register'):
            module.register(sub)
    return parser


def _raise_terminated(signum, frame):
    raise Terminated(signum)


@contextlib.contextmanager
def _stop_signals():
    """SIGTERM and SIGHUP raise Terminated while the command runs (main thread only)."""
    try:
        old = {s: signal.signal(s, _raise_terminated) for s in _STOP_SIGNALS}
    except ValueError:          # not the main thread: leave the signals alone
        old = {}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _silence(stream) -> None:
    """Point ``stream``'s descriptor at /dev/null: the interpreter's last flush cannot fail."""
    with contextlib.suppress(OSError, ValueError, AttributeError, io.UnsupportedOperation):
        fd = stream.fileno()
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fd)
        os.close(devnull)


def _say(prog: str, text: str) -> None:
    with contextlib.suppress(OSError, ValueError):
        sys.stderr.write(f'{prog}: {one_line(text)}\n')
        sys.stderr.flush()


def _exit_code(exc: SystemExit, prog: str) -> int:
    if exc.code is None or isinstance(exc.code, int):
        return exc.code or 0
    _say(prog, str(exc.code))          # sys.exit('text'): the text, status 1
    return EXIT_FAILED


def _run(argv: list[str]) -> int:
    command = next((a for a in argv if not a.startswith('-')), None)
    parser = build_parser(command)
    args = parser.parse_args(argv)
    prog = f'caster-bench {args.command}'
    try:
        return int(args.func(args) or 0)
    except (ParameterError, argparse.ArgumentTypeError) as exc:
        parser.exit(2, f'{prog}: error: {one_line(exc)}\n')
    except OSError as exc:
        what = exc.strerror if exc.filename is None else f'{exc.filename}: {exc.strerror}'
        _say(prog, f'error: {what or exc}')
        return EXIT_FAILED


def main(argv: list[str] | None = None) -> int:
    """Run ``caster-bench ARGS``; return the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith('-')), '')
    prog = f'caster-bench {command}'.strip()
    stdout = sys.stdout
    sys.stdout = _Guarded(stdout)
    try:
        with _stop_signals():
            try:
                try:
                    code = _run(argv)
                except SystemExit as exc:       # argparse: --help, a usage error
                    code = _exit_code(exc, prog)
                sys.stdout.flush()              # a full disk shows here, not at exit
                return code
            except StreamError as exc:
                _silence(stdout)
                if exc.errno == errno.EPIPE:
                    return EXIT_PIPE            # the reader left: quietly, as SIGPIPE would
                _say(prog, f'error: cannot write to standard output: {exc}')
                return EXIT_FAILED
            except KeyboardInterrupt as exc:
                signum = getattr(exc, 'signum', signal.SIGINT)
                why = f'; {exc}' if str(exc) else ''       # e.g. what a sweep kept
                _say(prog, f'stopped by {signal.Signals(signum).name}{why}')
                return 128 + signum
    finally:
        sys.stdout = stdout


if __name__ == '__main__':
    sys.exit(main())
