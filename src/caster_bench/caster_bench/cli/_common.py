"""Argument helpers shared by the sub-commands."""

from __future__ import annotations

import argparse
import json
import math
import sys

from caster_sim.physics.params import SPECS, TABLE_II, CasterParams, ParameterError


def add_case(parser: argparse.ArgumentParser, required: bool = False, allow_all: bool = False):
    help_ = "Table II case 1 to 7" + (" or 'all'" if allow_all else "")
    parser.add_argument("--case", required=required, default=None, help=help_,
                        type=(lambda s: s) if allow_all else case_arg)


def case_arg(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = None
    if n not in TABLE_II:
        raise argparse.ArgumentTypeError(f"case={text!r} is not a Table II case; allowed 1 to 7")
    return n


def cases_arg(value) -> list[int]:
    """None or 'all' -> every case; otherwise the one case."""
    if value is None or value == "all":
        return sorted(TABLE_II)
    return [case_arg(str(value))]


def add_set(parser: argparse.ArgumentParser) -> None:
    names = ", ".join(SPECS)
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help=f"override a physical parameter (SI units); names: {names}")


def parse_set(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise ParameterError(f"--set {item!r} must be NAME=VALUE")
        if name not in SPECS:
            raise ParameterError(f"unknown parameter {name!r}; known: {', '.join(SPECS)}")
        out[name] = SPECS[name].check(name, value)
    return out


def params_for(case: int, overrides: dict[str, float]) -> CasterParams:
    return CasterParams.from_case(case, **overrides)


def finite_or_none(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


def print_json(obj) -> None:
    json.dump(obj, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")
