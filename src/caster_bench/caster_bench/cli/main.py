"""`caster-bench`: the command line of the caster shimmy test bench.

Every module of this package that defines ``register(subparsers)`` adds one sub-command;
``register`` creates the sub-parser and sets ``func`` (called with the parsed arguments,
returns the exit code). Bad input exits with status 2 and a message naming the value
and its allowed range.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from caster_sim.physics.params import ParameterError

from .. import cli as _cli_pkg


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="caster-bench",
        description="Virtual test bench for the shimmy of wheeled casters (Ioi et al.).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(_cli_pkg.__path__), key=lambda m: m.name):
        if info.name.startswith("_") or info.name == "main":
            continue
        module = importlib.import_module(f"{_cli_pkg.__name__}.{info.name}")
        if hasattr(module, "register"):
            module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ParameterError as exc:
        parser.exit(2, f"caster-bench {args.command}: error: {exc}\n")
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
