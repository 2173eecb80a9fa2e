r"""Every command line of README.md and docs/*.md: found, classified, made runnable.

:func:`extract` reads the files as they are when the test runs: each line of a fenced
``bash``/``sh``/``shell``/``console`` block (``\\`` continuations joined, comments
dropped), each ``python`` block, and each inline code span whose first word is a command
(:data:`COMMAND_WORDS`, ``./scripts/...``, ``ros2_ws/install/...``, ``NAME=value cmd``).
:func:`classify` sorts a command into one of :data:`KINDS`:

* ``mention``: a command named in prose, without options or arguments (``ros2 run``,
  ``caster-bench report``, ``ros2 bag info/play``): its (sub)command must exist;
* ``synopsis``: a usage line with placeholders (``--case N``, ``[--json]``, ``BAG``, ``...``):
  every option it names must exist, and :func:`instantiate` gives the runnable form
  (optional parts dropped, placeholders filled from :data:`PLACEHOLDERS`);
* ``local``: runs without DDS; ``dds``: starts nodes or needs the running bench;
* ``not_in_ci``: listed in :data:`NOT_IN_CI` with the reason (keep it tiny).

:func:`shorten` applies :data:`SHORTER`: documented options that make a long command
cheap (fewer speeds, shorter durations, fewer repeats), never anything else. Anything the
rules cannot place fails the test with the line and where it is, so a new kind of
command in the docs is looked at, not skipped.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import re
import shlex
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOC_FILES = ['README.md', *sorted(str(p.relative_to(ROOT)) for p in (ROOT / 'docs').glob('*.md'))]
SHELL_LANGS = {'bash', 'sh', 'shell', 'console'}
COMMAND_WORDS = {'caster-bench', 'ros2', 'python', 'python3', 'grep', 'rm', 'source', 'sudo',
                 'pip', 'colcon', 'cd', 'bash'}
KINDS = ('mention', 'synopsis', 'local', 'dds', 'not_in_ci')

# Lines that cannot run in CI, with the reason. Patterns match the whole command.
NOT_IN_CI = [
    (r'sudo apt install .*', 'installs packages as root from the ROS 2 apt repository'),
    (r'source /opt/ros/jazzy/setup\.bash', 'the native build: needs ROS 2 Jazzy from apt'),
    (r'python3 -m venv --system-site-packages \.venv-ros.*',
     'the native build: a venv over the apt ROS 2 installation'),
    (r"pip install 'numpy<2' .*", 'the native build: pip into that venv'),
    (r'cd ros2_ws && python3 "\$\(command -v colcon\)" build .*',
     'the native build: colcon against /opt/ros/jazzy'),
    (r'rm -rf \.venv ros2_ws/build ros2_ws/install ros2_ws/log',
     'deletes the environment the suite itself runs in'),
    (r'\./scripts/test\.sh', 'the whole suite: CI runs exactly this (.ci/run)'),
    (r'\./scripts/soak\.sh \d+', 'the whole DDS part N times (the subset line runs the soak)'),
    (r'\./scripts/fuzz_bench\.sh .*',
     'the bench fuzzer for SECONDS >= 60: the suite runs it (test_bench_fuzz.py)'),
    (r'python -m pytest', 'the whole suite in one process: what scripts/test.sh runs'),
]

# Placeholders of synopses -> the value a test run uses.
PLACEHOLDERS = {
    'N': '1', 'V': '2.5', 'S': '1', 'T': '1', 'G': '0.01', 'K': '0', 'HZ': '50', 'NM': '1',
    'SECONDS': '1', 'PKG': 'caster_sim', 'EXE': 'sim_node', 'COMMAND': 'simulate',
    'BAG': 'out/run1', 'BAG_OR_CSV': 'shimmy.csv', 'FILE': 'out/doc_file.csv',
    'OUT': 'out/run1.recovered', 'OTHER_DIR': 'out/run1.other',
}
# Placeholders that mean something else for one command: (command prefix, {name: value}).
PLACEHOLDERS_FOR = [('caster-bench identify',
                     {'BAG': '"$(ls -td bags/swivel_rig_*|head -1)"'})]
# Parts of words replaced wherever they stand (the rig's bag name, any interpreter path).
SUBSTITUTIONS = {'bags/swivel_rig_<time>': '"$(ls -td bags/swivel_rig_*|head -1)"',
                 '/path/to/python3.x': 'python3'}


@dataclass(frozen=True)
class Command:
    """One command line found in the docs."""

    text: str            # the command as written (continuations joined, comment dropped)
    file: str            # README.md or docs/<name>.md
    line: int            # where it starts
    source: str          # 'block' (fenced shell block), 'inline' (code span), 'python'
    block: int = -1      # index of its fenced block in the file (-1: inline)

    def where(self) -> str:
        """Return ``file:line``."""
        return f'{self.file}:{self.line}'


def _logical_lines(lines: list[tuple[int, str]]) -> list[tuple[int, str]]:
    out, buf, start = [], '', None
    for n, text in lines:
        if start is None:
            start = n
        if text.rstrip().endswith('\\'):
            buf += text.rstrip()[:-1] + ' '
            continue
        buf += text
        out.append((start, buf))
        buf, start = '', None
    if buf:
        out.append((start, buf))
    return out


def strip_comment(text: str) -> str:
    """Drop a trailing ``# comment`` (outside quotes) and surrounding blanks."""
    lexer = shlex.shlex(text, posix=True, punctuation_chars=False)
    lexer.whitespace_split = True
    lexer.commenters = '#'
    try:
        tokens = list(lexer)
    except ValueError:
        return text.strip()
    if not tokens:
        return ''
    # keep the original spelling: cut at the comment's position
    i = _comment_start(text)
    return (text[:i] if i >= 0 else text).strip()


def _comment_start(text: str) -> int:
    quote = None
    for i, c in enumerate(text):
        if quote:
            if c == quote:
                quote = None
        elif c in '\'"':
            quote = c
        elif c == '#' and (i == 0 or text[i - 1].isspace()):
            return i
    return -1


_INLINE = re.compile(r'(?<!`)`([^`]+)`(?!`)')


def is_command_text(text: str) -> bool:
    """Tell whether an inline code span starts like a command."""
    words = text.split()
    if not words:
        return False
    first = words[0]
    if re.fullmatch(r'[A-Z_][A-Z0-9_]*=\S+', first) and len(words) > 1:
        first = words[1]
    return (first in COMMAND_WORDS or first.startswith('./scripts/')
            or first.startswith('ros2_ws/install/'))


def extract(files: list[str] | None = None) -> list[Command]:
    """Return every command of the docs, in file order."""
    found = []
    for name in files or DOC_FILES:
        text = (ROOT / name).read_text()
        lines = text.split('\n')
        in_block, lang, block_lines, block_no, start = False, '', [], -1, 0
        prose = []
        for n, line in enumerate(lines, 1):
            fence = re.match(r'^\s*```+\s*([\w+-]*)', line)
            if fence and not in_block:
                in_block, lang, block_lines, start = True, fence.group(1).lower(), [], n
                block_no += 1
                continue
            if in_block and re.match(r'^\s*```+\s*$', line):
                in_block = False
                if lang in SHELL_LANGS:
                    for ln, logical in _logical_lines(block_lines):
                        cmd = strip_comment(re.sub(r'^\s*\$\s+', '', logical))
                        if cmd:
                            found.append(Command(cmd, name, ln, 'block', block_no))
                elif lang == 'python':
                    found.append(Command('\n'.join(t for _, t in block_lines), name, start + 1,
                                         'python', block_no))
                continue
            if in_block:
                block_lines.append((n, line))
            else:
                prose.append((n, line))
        found += _table_commands(name, prose)
        # inline spans may run over a line break: search the prose joined, map back lines
        joined, offsets = '', []
        for n, line in prose:
            offsets.append((len(joined), n))
            joined += line + '\n'
        for m in _INLINE.finditer(joined):
            span = ' '.join(m.group(1).split())
            if not is_command_text(span):
                continue
            line_no = max(n for off, n in offsets if off <= m.start())
            found.append(Command(span, name, line_no, 'inline'))
    return found


def _table_commands(name: str, prose: list[tuple[int, str]]) -> list[Command]:
    """``ros2 run <cell>`` for each cell of a table column headed `` `ros2 run` ``."""
    out, column = [], None
    for n, line in prose:
        if not line.lstrip().startswith('|'):
            column = None
            continue
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if column is None:
            column = next((i for i, c in enumerate(cells) if c == '`ros2 run`'), None)
            continue
        if column < len(cells):
            m = re.fullmatch(r'`([\w-]+ [\w-]+)`', cells[column])
            if m:
                out.append(Command(f'ros2 run {m.group(1)}', name, n, 'inline'))
    return out


def not_in_ci_reason(cmd: Command) -> str | None:
    """Return the reason a command cannot run in CI (from :data:`NOT_IN_CI`), or None."""
    for pattern, reason in NOT_IN_CI:
        if re.fullmatch(pattern, cmd.text):
            return reason
    return None


_MENTION_TOKEN = re.compile(r'[a-z][a-z0-9_.-]*([/|][a-z0-9_-]+)*'
                            r'|--[a-z][a-z-]*(/--[a-z][a-z-]*)+')
_PLACEHOLDER = re.compile(r'\b[A-Z][A-Z0-9_]*(\.[a-z]+)?\b')


def is_mention(text: str) -> bool:
    """Tell whether ``text`` names a command in prose (only words, X/Y alternatives)."""
    words = text.split()
    return (words[0] in ('caster-bench', 'ros2') and len(words) <= 4
            and all(_MENTION_TOKEN.fullmatch(w) for w in words[1:])) or \
        (len(words) == 1 and words[0] in COMMAND_WORDS)


def is_synopsis(text: str) -> bool:
    """Tell whether ``text`` is a usage line ([optional], A | B, ..., PLACEHOLDERS)."""
    if re.search(r'\[|\]|\.\.\.|\s\|\s', text):
        return True
    body = re.sub(r'"[^"]*"|\'[^\']*\'', '', text)
    return any(_PLACEHOLDER.fullmatch(tok.split('=')[-1]) and tok.split('=')[-1] not in
               ('NAME',) or tok in PLACEHOLDERS or tok.startswith('<')
               for tok in body.split()[1:] if not tok.startswith('-'))


def instantiate(text: str) -> str:
    """Return the runnable form of a synopsis: optional parts dropped, placeholders filled."""
    out = text
    while True:          # innermost [...] first
        new = re.sub(r'\s*\[[^\[\]]*\]', '', out)
        if new == out:
            break
        out = new
    out = out.replace('...', ' ')
    out = re.sub(r'\s+\|\s+\S+', '', out)
    table = dict(PLACEHOLDERS)
    for prefix, values in PLACEHOLDERS_FOR:
        if text.startswith(prefix):
            table.update(values)
    words = []
    for w in out.split():
        words.append(table.get(w, w))
    return ' '.join(words)


def placeholders_left(text: str) -> list[str]:
    """Return the upper-case words of an instantiated synopsis that no table entry filled."""
    return [w for w in text.split()[1:] if not w.startswith('-') and
            re.fullmatch(r'[A-Z][A-Z0-9_]*(=[A-Z]+)?(\.[a-z]+)?|<[^>]+>|/path/\S*', w)]


# What makes a long command cheap: (pattern on the command, options appended, why). Only
# documented options of that command; one the docs' line gives already is replaced (a value
# option given twice is refused).
SHORTER = [
    (r'caster-bench perf\b.*', '--repeats 1 --cases 1 --baseline-cases 1 --speed-factor 0.5',
     'one timed repeat of one case below its critical speed (the tight reference is quick)'),
    (r'caster-bench calibrate .*', '--window 1', 'the last second of the record fitted'),
    (r'\./scripts/test\.sh -k .*', 'tests/test_workspace.py',
     'only the file whose tests -k selects (it collected the whole suite twice: 70 s)'),
    (r'caster-bench chart (?!.*--x ).*--bench-dask \d+.*', '--bench-dask 20',
     '20 simulated seconds instead of 100000'),
    (r'caster-bench chart\b(?!.*--x )(?!.*--bench-dask).*',
     '--eccentric-lengths 0.02 --speeds 0.5,1 --no-persistence --no-plot --out out/chart',
     'one design, two speeds, no limit-cycle search'),
    (r'caster-bench chart .*--x .*', '--points 20 --samples 2', 'a 20 x 20 map'),
    (r'caster-bench damper (?!.*--delay-study)(?!.*--bench).*', '--offline --gains 0.01',
     'one gain, the occurrence speed offline (about two minutes per gain on the bench)'),
    (r'caster-bench damper .*--bench(mark)?\b.*', '--benchmark 1', 'one simulated second'),
    (r'caster-bench design .*--safe-speed.*--uncertain.*--benchmark.*',
     '--mc-sim-samples 100 --no-persistence',
     "100 samples of the paper's criterion for both sides (400 of both criteria: minutes)"),
    (r'caster-bench design (?!.*--linear-only).*--vary.*', '--resolution 0.2',
     'the edges to 0.2 of the range'),
    (r'caster-bench report\b.*', '--out out/reproduction.md', 'the report in the scratch dir'),
    (r'caster-bench occurrence .*', '--speeds 0.25', 'one speed (no shimmy: one hit)'),
    (r'caster-bench run .*--duration \d+.*', '--duration 3', 'three simulated seconds'),
    (r'caster-bench run --bench.*', '--duration 3', 'three simulated seconds'),
    (r'\./scripts/quickstart\.sh.*', '--out "$CASTER_DOCS_SCRATCH/out/quickstart" --speeds 0.25',
     'the main job at one speed, into the scratch dir'),
    (r'\./scripts/test\.sh tests/physics .*', '-k test_params', 'one module of them'),
    (r'\./scripts/test\.sh --bench-part \w+', 'tests/test_workspace.py',
     'the part on one file (its options are what the line shows)'),
    (r'python3 -m caster_bench\.perf\.loop_bench\b.*', '--duration 1', 'one simulated second'),
    (r'ros2 launch caster_bench bench\.launch\.py .*', 'real_time_factor:=3.0',
     'the bench at 3 x real time (the verdict 10 s after a hit comes sooner)'),
]


# spellings of one option (the second is the one SHORTER appends)
_ALIASES = {'--bench': '--benchmark', '--benchmark-dask': '--bench-dask'}


def _without(words: list[str], option: str, valued: bool) -> list[str]:
    """Return ``words`` without ``option`` (any spelling) and, if ``valued``, its value."""
    out, skip = [], False
    for w in words:
        if skip:
            skip = False
            if not w.startswith('-'):
                continue
        if _ALIASES.get(w, w) == option:
            skip = valued
            continue
        out.append(w)
    return out


def shorten(text: str) -> str:
    """Return the command with :data:`SHORTER`'s options for it (before any redirection)."""
    for pattern, extra, _why in SHORTER:
        if re.fullmatch(pattern, text):
            head, sep, tail = _split_redirect(text)
            words, add = head.split(), extra.split()
            if words[0] in ('caster-bench', './scripts/quickstart.sh'):   # forwards them
                for i, w in enumerate(add):
                    if w.startswith('--'):
                        valued = i + 1 < len(add) and not add[i + 1].startswith('-')
                        words = _without(words, w, valued)
                head = ' '.join(words)
            return f'{head} {extra}{sep}{tail}'
    return text


def _split_redirect(text: str) -> tuple[str, str, str]:
    m = re.search(r'\s(>|\||&&)\s', text)
    if not m:
        return text, '', ''
    return text[:m.start()], text[m.start():m.end()], text[m.end():]


def runnable(cmd: Command, kind: str) -> str:
    """Return the command line a test runs for ``cmd``: instantiated, then shortened."""
    text = instantiate(cmd.text) if kind == 'synopsis' else cmd.text
    for part, value in SUBSTITUTIONS.items():
        text = text.replace(part, value)
    return shorten(text)


# --- classification -------------------------------------------------------------------------

class Unplaced(Exception):
    """A command line the rules do not know how to check: look at it, extend the rules."""


LONG_RUNNING = 'long'      # a node or a watcher: runs until Ctrl-C (within a dds block)


def _words(text: str) -> list[str]:
    try:
        return shlex.split(text)
    except ValueError:
        return text.split()


def is_output_example(text: str) -> bool:
    """Tell whether ``text`` is quoted output (``caster-bench simulate: error: ...``)."""
    return bool(re.match(r'^(caster-bench|ros2)( [\w-]+)*: ', text))


def ros2_needs_bench(words: list[str]) -> bool:
    """Tell whether a ``ros2 ...`` command needs the running bench (DDS)."""
    verb = words[1] if len(words) > 1 else ''
    if '-h' in words or '--help' in words or verb in ('interface', 'pkg'):
        return False
    if verb == 'bag' and len(words) > 2 and words[2] == 'info':
        return False
    if verb == 'launch' and ('-s' in words or '--show-args' in words):
        return False
    return True


def is_long_running(text: str) -> bool:
    """Tell whether the command runs until Ctrl-C: a node, a launch, a recorder, a watcher."""
    w = _words(text)
    if not w:
        return False
    if w[0].startswith('ros2_ws/install/') and '/lib/' in w[0]:
        return True
    if w[0] != 'ros2' or len(w) < 2:
        return w[:2] == ['caster-bench', 'run'] and '--duration' not in w and \
            '--bench' not in w and '--benchmark' not in w
    if w[1] in ('run', 'launch') and '-s' not in w and '--show-args' not in w:
        return True
    if w[1:3] == ['bag', 'record']:
        return True
    if w[1:3] == ['topic', 'echo']:
        return '--once' not in w and '--timeout' not in w
    if w[1:3] == ['topic', 'hz']:
        return True
    if w[1:3] == ['topic', 'pub']:
        return not ({'--once', '-1', '-t', '--times'} & set(w))
    return False


def command_kind(text: str) -> str:
    """``local`` or ``dds`` for a runnable command line (Unplaced if unknown)."""
    w = _words(text)
    if not w:
        raise Unplaced('empty command')
    first = w[1] if re.fullmatch(r'[A-Z_][A-Z0-9_]*=\S+', w[0]) and len(w) > 1 else w[0]
    if first in ('source', 'cd', 'grep'):
        return 'local'
    if first == './scripts/setup.sh':
        return 'local'
    if first == './scripts/quickstart.sh':
        return 'dds'
    if first == './scripts/test.sh':
        return 'local'
    if first == './scripts/soak.sh':
        return 'local'           # it runs the DDS part, each worker on a domain of its own
    if first == 'caster-bench':
        sub = w[1] if len(w) > 1 else ''
        if sub in ('run', 'occurrence', 'fire', 'rig'):
            return 'dds'
        if sub == 'identify':
            return 'dds'         # its input is a swivel-rig recording: made on the bench first
        if sub in ('info', 'recover', 'analyze'):
            return 'dds'         # their input is the bag the docs' recorder line records
        if sub == 'damper' and not ({'--offline', '--delay-study', '--benchmark', '--bench'}
                                    & set(w)):
            return 'dds'
        return 'local'
    if first == 'ros2':
        return 'dds' if ros2_needs_bench(w) else 'local'
    if first.startswith('ros2_ws/install/'):
        return 'dds'
    if first in ('python', 'python3'):
        if w[1:3] == ['-m', 'caster_sim.physics.precompile']:
            return 'local'
        if w[1:3] == ['-m', 'caster_bench.perf.loop_bench'] or \
                (len(w) > 1 and w[1] == 'tests/integration/imu_qos_memory.py'):
            return 'dds'
    raise Unplaced(f'no rule for the command {text!r}')


def python_kind(code: str) -> str:
    """``dds`` for a Python snippet that talks to nodes, else ``local``."""
    return 'dds' if re.search(r'^\s*(import rclpy|from rclpy|from caster_bench\.bench)', code,
                              re.M) else 'local'


def classify(cmd: Command) -> str:
    """Return the kind of ``cmd`` (one of :data:`KINDS`, or ``output``); Unplaced if none fits."""
    if not_in_ci_reason(cmd):
        return 'not_in_ci'
    if cmd.source == 'python':
        return python_kind(cmd.text)
    text = cmd.text
    if cmd.source == 'inline':
        if is_output_example(text):
            return 'output'
        words = text.split()
        if words[0] == 'source' and (len(words) < 2 or not re.search(r'[/.]', words[1])):
            return 'mention'       # the word, not the shell command (a field named source)
        if len(words) == 1 and words[0].startswith('ros2_ws/install/'):
            return 'path'
        if len(words) == 2 and words[0] in ('python', 'python3') and \
                words[1].endswith('.py') and not (ROOT / words[1]).exists():
            return 'mention'       # a docs snippet saved under that name: run as its block
        if is_mention(text) and not _ros2_complete(text):
            return 'mention'
        probe = instantiate(text) if is_synopsis(text) else text
        if words[0] in ('caster-bench', 'ros2') and incomplete(probe):
            return 'mention'       # a fragment in prose (`chart --bench-dask`): options checked
    if is_synopsis(text):
        return 'synopsis'
    command_kind(text)
    return 'command'


def incomplete(text: str) -> bool:
    """Tell whether the parser rejects ``text`` for a missing argument (a fragment)."""
    import contextlib
    import io
    parser, _ = parser_for(text.split()[:1])
    if parser is None:
        return False
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            parser.parse_args(_words(text)[1:])
    except SystemExit as exc:
        return bool(exc.code) and bool(re.search(
            r'required|expected (one|at least one) argument', err.getvalue()))
    return False


def _ros2_complete(text: str) -> bool:
    """Tell whether a ``ros2`` line has every argument its verb needs (a command)."""
    words = text.split()
    if words[0] != 'ros2' or any(re.search(r'[/|]', w) and not w.startswith('/')
                                 for w in words[1:3]):
        return False
    parser = _root_parser('ros2')
    try:
        import contextlib
        import io
        with contextlib.redirect_stderr(io.StringIO()):
            args = parser.parse_args(words[1:])
    except SystemExit:
        return False
    return getattr(args, 'func', None) is not None and len(words) > 3


# --- the option check -------------------------------------------------------------------------

def _subparsers(parser):
    import argparse
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices
    return {}


@functools.lru_cache(maxsize=None)
def _root_parser(program: str):
    if program == 'caster-bench':
        from caster_bench.cli.main import build_parser
    else:
        from caster_bench.ros2cli.main import build_parser
    return build_parser()


def parser_for(words: list[str]):
    """Return the parser of a ``caster-bench``/``ros2`` (sub)command path, and the rest."""
    if words[0] not in ('caster-bench', 'ros2'):
        return None, words
    parser, rest = _root_parser(words[0]), words[1:]
    while rest and rest[0] in _subparsers(parser):
        parser, rest = _subparsers(parser)[rest[0]], rest[1:]
    return parser, rest


def unknown_options(text: str) -> tuple[str, list[str]]:
    """Return the command path and the ``--options`` of ``text`` that its parser does not know."""
    words = re.sub(r'[\[\]|]', ' ', text).split()
    parser, rest = parser_for(words)
    if parser is None:
        return '', []
    known = {s for a in parser._actions for s in a.option_strings}
    path = parser.prog
    bad = []
    if _subparsers(parser) and rest and not rest[0].startswith('-') and \
            not re.search(r'[/|]', rest[0]) and rest[0] != '...' and \
            not re.fullmatch(r'[A-Z][A-Z0-9_]*', rest[0]):      # COMMAND: a placeholder
        bad.append(f'(no command {rest[0]!r})')
    for w in rest:
        if w == '--ros-args':    # the node's own arguments (ros2 run PKG EXE ...)
            break
        opt = w.split('=', 1)[0]
        if re.fullmatch(r'--?[A-Za-z][\w-]*', opt) and opt not in known and \
                not re.fullmatch(r'-\d.*', opt):
            for alt in opt.split('/'):
                if alt not in known:
                    bad.append(alt)
    return path, bad


def mention_exists(text: str) -> bool:
    """Tell whether the (sub)commands named in prose exist (``X/Y``: each of them)."""
    words = text.split()
    if words[0] not in ('caster-bench', 'ros2'):
        import shutil
        return words[0] == 'source' or shutil.which(words[0]) is not None
    paths = [[]]
    for w in words:
        alts = re.split(r'[/|]', w)
        paths = [p + [a] for p in paths for a in alts]
    for p in paths:
        head = []
        for x in p:              # the command path: up to the first option or ellipsis
            if x.startswith('-') or x == '...':
                break
            head.append(x)
        parser, rest = parser_for(head)
        if parser is None or rest:
            return False
        opts = [x for x in p if x.startswith('--')]
        known = {s for a in parser._actions for s in a.option_strings}
        if any(o not in known for o in opts):
            return False
    return True


# --- runnable units -----------------------------------------------------------------------------

def is_setup(text: str) -> bool:
    """Tell whether a line is shell set-up (it carries over to the next lines of a block)."""
    return text.startswith(('source ', 'cd ', 'export '))


def _text(c, kind) -> str:
    return instantiate(c.text) if kind == 'synopsis' else c.text


def covered_by(unit, all_units) -> str | None:
    """Where a one-command unit is run as part of a longer command (its words a subset).

    ``caster-bench occurrence --case all`` in prose is run by the block's
    ``caster-bench occurrence --case all --json > out/occurrence_all.json``.
    """
    if len(unit) != 1 or unit[0][0].source == 'python':
        return None
    words = _words(_text(*unit[0]))
    if words[:2] == ['ros2', 'run']:
        return None          # a node on its defaults is not the node with options: start both
    for other in all_units:
        for c, kind in other:
            if other is unit or c.source == 'python':
                continue
            ow = _words(_text(c, kind))
            if ow[:len(words[:2])] != words[:2]:
                continue
            if set(words) < set(ow) or (set(words) == set(ow) and c.source == 'block'):
                return c.where()
    return None


def units(placed, kind_wanted: str):
    """Return the runnable units: a fenced block (its lines) or one inline command."""
    blocks: dict[tuple[str, int], list[tuple[Command, str]]] = {}
    units = []
    for c, kind in placed:
        if kind in ('mention', 'output', 'not_in_ci', 'path'):
            continue
        if c.source == 'block':
            blocks.setdefault((c.file, c.block), []).append((c, kind))
        else:
            units.append([(c, kind)])
    units += list(blocks.values())
    seen, distinct = set(), []
    for u in units:              # the same command in several places runs once
        key = tuple(runnable(c, k) for c, k in u)
        if key not in seen:
            seen.add(key)
            distinct.append(u)
    units = [u for u in distinct if covered_by(u, distinct) is None]

    def unit_kind(unit):
        kinds = set()
        for c, kind in unit:
            if kind in ('local', 'dds'):
                kinds.add(kind)
            elif not is_setup(c.text):
                kinds.add(command_kind(runnable(c, kind)))
        return 'dds' if 'dds' in kinds else 'local'
    return [u for u in units if unit_kind(u) == kind_wanted]


def unit_id(unit) -> str:
    """Name of a unit in the test ids: where it is and its first command."""
    c = unit[0][0]
    return f'{c.where()} {c.text.splitlines()[0][:50]}'
