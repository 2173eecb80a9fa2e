"""Argument types and checks shared by the sub-commands.

Every command-line value is checked here, by an argparse ``type=`` function, so a bad
value stops the command while its arguments are parsed: before any node, simulation or
file is started. :class:`Parser` prints it as one line naming the value and the limit and
exits with code 2. Physical limits are the physics core's own (SPECS, PULSE_SPECS,
SPEED_SPEC); none is written here.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import re
import sys
from pathlib import Path

from caster_sim.physics.params import (SPECS, TABLE_II, CasterParams, ParameterError, ParamSpec,
                                       value_text)
from caster_sim.user_files import open_regular

from ..outputs import check_path

# argparse takes only '-1' and '-.5' for negative numbers; '-1e3', '-inf' and '-nan' would
# read as unknown options ("expected one argument") instead of being checked as values.
_NEGATIVE_NUMBER = re.compile(r'^-(\d+\.?\d*|\.\d+)(e[-+]?\d+)?$|^-(inf|infinity|nan)$',
                              re.IGNORECASE)


_GIVEN = 'given_options'      # the namespace attribute: the dests of the options given


# Actions meant to be given many times (--set, --param) or that only switch something on.
_REPEATABLE = (argparse._AppendAction, argparse._ExtendAction, argparse._CountAction,
               argparse._StoreConstAction, argparse._HelpAction, argparse._VersionAction)


class _Recorded:
    """Mixin of every option's action: it notes that the option was given on the line.

    A value option given twice (``--speed 1 --speed 2``) is refused: which one would count?
    """

    def __call__(self, parser, namespace, values, option_string=None):
        given = getattr(namespace, _GIVEN, None)
        if given is None:
            given = set()
            setattr(namespace, _GIVEN, given)
        if self.dest in given and not isinstance(self, _REPEATABLE):
            parser.error(f'{option_string} given twice (also as {self.option_strings[0]}); '
                         'give it once')
        given.add(self.dest)
        super().__call__(parser, namespace, values, option_string)


_RECORDED: dict[type, type] = {}


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``PROG: error: MESSAGE`` on stderr, exit code 2.

    It also notes which options the command line gave (:func:`given`), so a command can
    refuse an option that would be ignored instead of ignoring it.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def parse_known_args(self, args=None, namespace=None):
        """Parse as argparse does, noting the options given (every group's too)."""
        for action in self._actions:
            if action.option_strings and not isinstance(action, _Recorded):
                cls = type(action)
                if cls not in _RECORDED:
                    _RECORDED[cls] = type(f'Recorded{cls.__name__}', (_Recorded, cls), {})
                action.__class__ = _RECORDED[cls]
        return super().parse_known_args(args, namespace)

    def error(self, message: str):
        """Print one line naming the value and the limit, exit with status 2."""
        self.exit(2, f'{self.prog}: error: {one_line(message)}\n')


def given(args, dest: str) -> bool:
    """Tell whether the option of ``dest`` was given on the command line (not defaulted)."""
    return dest in (getattr(args, _GIVEN, None) or ())


def option(dest: str) -> str:
    """Return the option of ``dest`` as the user writes it: ``--dest-name``."""
    return '--' + dest.replace('_', '-')


def refuse_unused(args, unused, why: str) -> None:
    """Refuse (ParameterError) any option of ``unused`` (dests) given: it would be ignored."""
    for dest in unused:
        if given(args, dest):
            raise ParameterError(f'{option(dest)} is not used {why}; leave it out')


def one_line(message) -> str:
    """``message`` as one line (an error is one line on stderr)."""
    return ' '.join(str(message).split())


def argument_type(check):
    """Make an argparse type of ``check(text)``: its ParameterError is the error line."""
    @functools.wraps(check)
    def parse(text: str):
        try:
            return check(text)
        except ParameterError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return parse


def to_float(name: str, text: str, limit: str) -> float:
    """``text`` as a float, or a ParameterError naming it and the allowed ``limit``."""
    try:
        x = float(text)
    except ValueError:
        raise ParameterError(f'{name}={value_text(text)} is not a number; allowed '
                             f'{limit}') from None
    if math.isinf(x) and 'inf' not in text.lower():
        raise ParameterError(f'{name}={value_text(text)} is beyond the range of a number; '
                             f'allowed {limit}')
    return x


def number(name: str, spec: ParamSpec, whole: bool = False):
    """Make an argparse type: a number inside ``spec``'s range (``whole``: an integer)."""
    def check(text: str):
        if not whole:
            return spec.check(name, to_float(name, text, f'range {spec.range_text()}'))
        try:
            n = int(text)
        except ValueError:
            raise ParameterError(f'{name}={text!r} is not a whole number; allowed range '
                                 f'{spec.range_text()}') from None
        return int(spec.check(name, n))
    return argument_type(check)


def actuator_value(name: str):
    """Make an argparse type of a damper, actuator or loop value, checked as physics checks it.

    ``name`` is one of caster_sim.physics.actuator.SPECS (gain, yaw_gain, delay_s,
    loop_delay_s, ...).
    """
    def check(text: str):
        from caster_sim.physics.actuator import check_value
        return check_value(name, text)
    return argument_type(check)


def case_arg(text) -> int:
    """Check a Table II case number, 1 to 7 (argparse type)."""
    try:
        n = int(text)
    except ValueError:
        n = None
    if n not in TABLE_II:
        shown = repr(text) if n is None else n
        raise ParameterError(f'case={shown} is not a Table II case; allowed '
                             f'{min(TABLE_II)} to {max(TABLE_II)}')
    return n


def _case_or_all(text: str):
    return 'all' if text == 'all' else case_arg(text)


def case_list(text: str) -> list[int]:
    """'1,4,7' -> [1, 4, 7]: at least one Table II case, each once."""
    cases = [case_arg(c.strip()) for c in text.split(',') if c.strip()]
    if not cases:
        raise ParameterError(f'cases={text!r} names no case; give Table II cases '
                             f'{min(TABLE_II)} to {max(TABLE_II)} as 1,2,...')
    twice = sorted({c for c in cases if cases.count(c) > 1})
    if twice:
        raise ParameterError(f'cases={text!r}: case {twice[0]} is given twice')
    return cases


# Local worker processes: each is a copy of the command (about 100 MB); more than a few
# per core only costs memory.
WORKERS = ParamSpec('1', 'worker processes (at most 4 per core)', 1,
                    4 * max(1, os.cpu_count() or 1))


def add_case(parser: argparse.ArgumentParser, required: bool = False, allow_all: bool = False,
             default=None):
    """Add --case: a Table II case (or 'all' with ``allow_all``), checked while parsing."""
    help_ = 'Table II case 1 to 7' + (" or 'all'" if allow_all else '') + (
        '' if default is None else f' (default {default})')
    parser.add_argument('--case', required=required, default=default, help=help_,
                        type=argument_type(_case_or_all if allow_all else case_arg))


def cases_arg(value) -> list[int]:
    """None or 'all' -> every case; otherwise the one case."""
    if value is None or value == 'all':
        return sorted(TABLE_II)
    return [case_arg(value)]


def override(item: str) -> tuple[str, float]:
    """'NAME=VALUE' -> (NAME, VALUE): a physical parameter of SPECS inside its range."""
    name, sep, value = item.partition('=')
    if not sep:
        raise ParameterError(f'--set {item!r} must be NAME=VALUE')
    if name not in SPECS:
        raise ParameterError(f'unknown parameter {name!r} in --set {item!r}; '
                             f'known: {", ".join(SPECS)}')
    spec = SPECS[name]
    return name, spec.check(name, to_float(name, value, f'range {spec.range_text()}'))


def add_set(parser: argparse.ArgumentParser) -> None:
    """Add --set NAME=VALUE (repeatable): each pair checked by :func:`override`."""
    names = ', '.join(SPECS)
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        type=argument_type(override),
                        help=f'override a physical parameter (SI units); names: {names}')


def parse_set(items) -> dict[str, float]:
    """Collect the --set values (pairs from :func:`add_set`, or 'NAME=VALUE' texts)."""
    out: dict[str, float] = {}
    for name, value in (override(i) if isinstance(i, str) else i for i in items):
        if name in out:
            raise ParameterError(f'--set {name} given twice ({value_text(out[name])} and '
                                 f'{value_text(value)}); give it once')
        out[name] = value
    return out


def params_for(case: int, overrides: dict[str, float]) -> CasterParams:
    """Return the Table II preset ``case`` with the --set overrides (checked together)."""
    return CasterParams.from_case(case, **overrides)


def _existing_ancestor(path: Path) -> Path:
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _writable_place(text: str, path: Path) -> None:
    """Refuse ``path`` if no file or folder can be made there (a file above it, read-only)."""
    base = _existing_ancestor(path)
    if not base.is_dir():
        raise ParameterError(f'{text!r} lies below the file {str(base)!r}, not a folder')
    if not os.access(base, os.W_OK | os.X_OK):
        raise ParameterError(f'{text!r}: the folder {str(base)!r} is not writable')


def _path(text: str) -> Path:
    return check_path(text)


@argument_type
def output_dir(text: str) -> Path:
    """Check a folder that exists and is writable, or can be made (argparse type)."""
    path = _path(text)
    if path.exists() and not path.is_dir():
        raise ParameterError(f'{text!r} is a file, not a folder; it is never overwritten')
    _writable_place(text, path)
    return path


PLOT_SUFFIXES = ('.png', '.pdf', '.svg')


def output_file(own_mark: str | None = None, suffixes: tuple[str, ...] = ()):
    """Make an argparse type: a new file, never one that exists already.

    With ``own_mark``, an existing file whose start holds that text (the command's own
    earlier output, e.g. a generated report) may be replaced; any other file is refused.
    With ``suffixes``, the name must end in one of them (the file written is that name).
    """
    def check(text: str) -> Path:
        path = _path(text)
        if suffixes and path.suffix.lower() not in suffixes:
            raise ParameterError(f'{text!r}: the file name must end in '
                                 f'{", ".join(suffixes)}')
        if path.is_dir():
            raise ParameterError(f'{text!r} is a folder, not a file')
        if path.exists() and not (own_mark and _starts_with(path, own_mark)):
            raise ParameterError(f'{text!r} exists already and is never overwritten; '
                                 'give a new name or remove it')
        _writable_place(text, path.parent)
        return path
    return argument_type(check)


def _starts_with(path: Path, mark: str) -> bool:
    try:
        fd = open_regular(path)      # a FIFO in its place is not read (it would block)
    except ParameterError:
        return False
    try:
        return mark.encode() in os.read(fd, 4096)
    except OSError:
        return False
    finally:
        os.close(fd)


@argument_type
def input_file(text: str) -> Path:
    """Check a readable regular file (argparse type): no FIFO, device or folder."""
    path = _path(text)
    os.close(open_regular(path))      # never blocks: a FIFO is refused unopened
    return path


def distinct_outputs(**paths) -> None:
    """Refuse two options that name the same output file (``--plot a --csv a``)."""
    seen: dict[str, str] = {}
    for option, path in paths.items():
        if path is None:
            continue
        option, key = option.replace('_', '-'), os.path.realpath(path)
        if key in seen:
            raise ParameterError(f'--{seen[key]} and --{option} name the same file '
                                 f'{str(path)!r}; give each its own')
        seen[key] = option


def refuse_existing(option: str, paths) -> None:
    """Raise a ParameterError if one of ``paths`` (what a command writes) exists already."""
    for path in paths:
        if os.path.lexists(path):
            raise ParameterError(f'{option}: {str(path)!r} exists already and is never '
                                 'overwritten; give another folder or remove it')


def finite_or_none(x):
    """``x``, or None for NaN and infinities (JSON has neither)."""
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


def print_json(obj) -> None:
    """``obj`` on stdout as indented JSON (NaN refused)."""
    json.dump(obj, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write('\n')
