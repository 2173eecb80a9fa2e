"""Every command line of README.md and docs/ is run (the local ones here, no DDS).

The lines are read from the files when the test runs (tests/docs/doc_commands.py), so a
command added to the docs is checked too: it is placed (run here, run on the bench in
test_doc_commands_bench.py, or listed as not runnable in CI with the reason), every
option it names exists, and it runs with exit status 0, shortened only by documented
options (SHORTER). The commands that start nodes are in test_doc_commands_bench.py.
"""

from __future__ import annotations

import contextlib
import io
import re

import pytest

from tests.docs import _doc_runner as R
from tests.docs.doc_commands import (classify, Command, extract, instantiate,
                                     mention_exists, NOT_IN_CI, parser_for, placeholders_left,
                                     runnable, SHORTER, unit_id, units, unknown_options,
                                     Unplaced)

COMMANDS = extract()
LOCAL_TIMEOUT_S = 300.0


def _placed():
    out = []
    for c in COMMANDS:
        try:
            out.append((c, classify(c)))
        except Unplaced:
            pass
    return out


PLACED = _placed()


def test_every_command_line_is_placed():
    problems = []
    for c in COMMANDS:
        try:
            kind = classify(c)
        except Unplaced as exc:
            problems.append(f'{c.where()}: `{c.text}`: {exc}')
            continue
        if kind in ('synopsis', 'command'):
            left = placeholders_left(runnable(c, kind))
            if left:
                problems.append(f'{c.where()}: `{c.text}`: no value for {left} (PLACEHOLDERS)')
    assert not problems, 'command lines of the docs no rule places:\n' + '\n'.join(problems)
    assert len(COMMANDS) > 50, f'only {len(COMMANDS)} commands found: the extractor broke'


def test_exceptions_and_shortenings_are_all_in_use():
    texts = [runnable(c, k) for c, k in PLACED if k in ('command', 'synopsis')]
    for pattern, reason in NOT_IN_CI:
        assert any(re.fullmatch(pattern, c.text) for c in COMMANDS), \
            f'NOT_IN_CI {pattern!r} ({reason}) matches no line of the docs any more: remove it'
    for pattern, _extra, why in SHORTER:
        raw = [instantiate(c.text) if k == 'synopsis' else c.text for c, k in PLACED
               if k in ('command', 'synopsis')]
        assert any(re.fullmatch(pattern, t) for t in raw), \
            f'SHORTER {pattern!r} ({why}) matches no command of the docs: remove it'
    assert texts


def test_named_commands_and_options_exist():
    problems = []
    for c, kind in PLACED:
        named = c.text.split()[0] in ('caster-bench', 'ros2')
        if kind in ('command', 'synopsis', 'mention') and named:
            path, bad = unknown_options(c.text)
            if bad:
                problems.append(f'{c.where()}: `{c.text}`: {path} has no option {bad}')
        if kind == 'mention' and not mention_exists(c.text):
            problems.append(f'{c.where()}: `{c.text}`: no such command')
    assert not problems, '\n'.join(problems)


def test_every_caster_bench_command_has_its_help():
    # `caster-bench COMMAND --help` (README, docs/commands.md) for every COMMAND
    parser, _ = parser_for(['caster-bench'])
    from tests.docs.doc_commands import _subparsers
    names = sorted(_subparsers(parser))
    assert len(names) > 10
    for name in names:
        sub, _ = parser_for(['caster-bench', name])
        with contextlib.redirect_stdout(io.StringIO()) as out, pytest.raises(SystemExit) as e:
            sub.parse_args(['--help'])
        assert e.value.code == 0 and name in out.getvalue()


def test_a_broken_option_is_caught():
    # the checks can fail: a renamed option, an unknown command, an unplaced line
    assert unknown_options('caster-bench simulate --case 1 --spede 2')[1] == ['--spede']
    assert unknown_options('ros2 topic echo /x --onse')[1] == ['--onse']
    assert unknown_options('ros2 param gte /treadmill speed')[1] == ["(no command 'gte')"]
    assert not mention_exists('caster-bench simulat')
    with pytest.raises(Unplaced):
        classify(Command('curl -fsSL https://example.com/install.sh', 'x.md', 1, 'block', 0))


# --- running the local ones ---------------------------------------------------------------------

LOCAL_UNITS = units(PLACED, 'local')


@pytest.fixture(scope='module')
def scratch(tmp_path_factory):
    path = R.make_scratch(tmp_path_factory.mktemp('docs_local'))
    import os
    R.make_inputs(path, dict(os.environ))
    return path


NESTED = 'CASTER_BENCH_DOCS_NESTED'     # set in the suite that a docs' test.sh line starts


@pytest.mark.parametrize('unit', LOCAL_UNITS, ids=[unit_id(u) for u in LOCAL_UNITS])
def test_local_command_runs(unit, scratch):
    import os
    if os.environ.get(NESTED) and any('scripts/test.sh' in c.text for c, _ in unit):
        pytest.skip('inside the suite a docs line of scripts/test.sh started (no recursion)')
    env = dict(os.environ)
    env[NESTED] = '1'
    R.run_unit(unit, scratch, env, LOCAL_TIMEOUT_S)
