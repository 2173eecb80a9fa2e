"""`caster-bench`: the command line of the caster shimmy test bench.

Every module of this package that defines ``register(subparsers)`` adds one sub-command;
``register`` creates the sub-parser and sets ``func`` (called with the parsed arguments,
returns the exit code). Bad input exits with status 2 and one line naming the value and
its allowed range: values are checked while the arguments are parsed (the types of
``_common``); a ParameterError a command raises later (a limit between two values) ends the
same way. Any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from caster_sim.physics.params import ParameterError

from .. import cli as _cli_pkg
from ._common import Parser, one_line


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


def main(argv: list[str] | None = None) -> int:
    """Run ``caster-bench ARGS``; return the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(next((a for a in argv if not a.startswith('-')), None))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ParameterError, argparse.ArgumentTypeError) as exc:
        parser.exit(2, f'caster-bench {args.command}: error: {one_line(exc)}\n')
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
