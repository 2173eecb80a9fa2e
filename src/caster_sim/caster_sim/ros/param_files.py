"""The parameter values a node is started with (``--params-file``, ``-p``), checked one by one.

rcl merges the files and ``-p`` values before rclpy sees them, and silently keeps an
earlier value where a later one has another type: after ``defaults.yaml`` (``m_C: 0.709``)
a file with ``m_C: "heavy"``, ``m_C: null`` or ``-p m_C:=heavy`` leaves 0.709, and a
misspelt ``m_c: 1.0`` is kept as an override nobody declares. So the node reads its own
arguments again here and refuses, with one line naming the file, the key, the value and
what is allowed:

* a value whose type is not the declared one (ints pass for doubles, as ros_params takes
  them), typed as rcl types it (a quoted scalar is a string; true/yes/on are booleans;
  ``1e3`` and ``.nan`` are doubles);
* a name that the node does not declare, in a section for this node by name, or, in a
  wildcard section (``/**``: the bench's files give every node every parameter), a name
  that no node of the bench declares (:data:`BENCH_NODES`, their own declarations).

:func:`check_files` is the same check for ``caster-bench run``, before it starts anything,
against every node of the bench. Plain Python and PyYAML (no rclpy needed to read).
"""

from __future__ import annotations

import difflib
import importlib
import re
import sys
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import yaml

from caster_sim.user_files import InputFileError, YamlLimit, compose_yaml, read_text

# Every node of the bench (its default name) and where its declarations are: a list of
# ros_params.Decl from ``module.function()``. Read only when a file names a parameter the
# starting node does not declare.
BENCH_NODES = (
    ('caster_sim', 'caster_sim.ros.sim_params', 'declarations'),
    ('swivel_rig', 'caster_sim.nodes.swivel_rig_node', 'declarations'),
    ('treadmill', 'caster_bench.nodes.treadmill_node', 'declarations'),
    ('pendulum', 'caster_bench.nodes.pendulum_node', 'declarations'),
    ('shimmy_detector', 'caster_bench.nodes.detector_node', 'declarations'),
    ('swivel_damper', 'caster_bench.nodes.swivel_damper_node', 'declarations'),
    ('mcap_recorder', 'caster_bench.nodes.recorder_node', 'declarations'),
)
MAX_FILE_BYTES = 10 * 2**20    # a parameter file holds numbers and names, not data
# declared by rclpy itself on every node
BUILT_IN = {'use_sim_time': 'bool', 'start_type_description_service': 'bool'}
_BUILT_IN_PREFIXES = ('qos_overrides.',)

# rcl_yaml_param_parser's words for booleans (unquoted)
_TRUE = {'Y', 'y', 'yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON'}
_FALSE = {'N', 'n', 'no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off', 'OFF'}
_INT = re.compile(r'[-+]?(0[xX][0-9a-fA-F]+|[0-9]+)$')
_FLOAT = re.compile(r'[-+]?((\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|\.?(inf|Inf|INF|nan|NaN|NAN))$')
# ParameterType numbers (rcl_interfaces/msg/ParameterType) and their names here
_TYPES = {1: 'bool', 2: 'int', 3: 'double', 4: 'string', 5: 'byte[]', 6: 'bool[]',
          7: 'int[]', 8: 'double[]', 9: 'string[]'}
_VALUE_OPTIONS = {'-p', '--param', '--params-file', '-r', '--remap', '--log-level', '-e',
                  '--enclave', '--log-config-file', '--log-file-name'}


class ParamFileError(ValueError):
    """A parameter value or name a node refuses to start with (one line, value and limit)."""


@dataclass(frozen=True)
class Given:
    """One value given at start: where (file or ``-p``), section, name, value, rcl type."""

    source: str
    section: str        # the file's node key ('/**', 'caster_sim', ...); '' for -p
    name: str
    value: Any
    type: str           # bool, int, double, string, or those with [] (arrays)


def ros_arguments(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Return (params files, ``-p`` assignments) of the ``--ros-args`` sections, in order."""
    files, params = [], []
    inside = False
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == '--ros-args':
            inside = True
        elif a == '--':
            inside = False
        elif inside and a in _VALUE_OPTIONS and i + 1 < len(argv):
            if a == '--params-file':
                files.append(argv[i + 1])
            elif a in ('-p', '--param'):
                params.append(argv[i + 1])
            i += 1
        i += 1
    return files, params


def _scalar(node: yaml.ScalarNode) -> tuple[Any, str]:
    """Type a YAML scalar as rcl's parser does: (value, type)."""
    text = node.value
    if node.style in ("'", '"'):
        return text, 'string'
    if text in _TRUE or text in _FALSE:
        return text in _TRUE, 'bool'
    if _INT.match(text):
        return int(text, 16 if 'x' in text.lower() else 10), 'int'
    if _FLOAT.match(text):
        return float(text.replace('.inf', 'inf').replace('.Inf', 'inf')
                     .replace('.INF', 'inf').replace('.nan', 'nan').replace('.NaN', 'nan')
                     .replace('.NAN', 'nan')), 'double'
    return text, 'string'


def _typed(node) -> tuple[Any, str]:
    if isinstance(node, yaml.ScalarNode):
        return _scalar(node)
    if isinstance(node, yaml.SequenceNode):
        items = [_typed(n) for n in node.value]
        kinds = {k for _, k in items}
        kind = kinds.pop() if len(kinds) == 1 else 'mixed'
        return [v for v, _ in items], (kind + '[]' if kind != 'mixed' else 'mixed[]')
    return None, 'mapping'


def _flatten(node, prefix: str, out: list) -> None:
    for key, value in node.value:
        name = prefix + str(key.value)
        if isinstance(value, yaml.MappingNode):
            _flatten(value, name + '.', out)
        else:
            out.append((name, *_typed(value)))


def file_values(path: str) -> list[Given]:
    """Read the values of a parameter file, node section by node section.

    Raises ParamFileError for a file that cannot be read or has no such sections (rcl
    refuses those too, with less to say).
    """
    try:
        # the one bounded reader of users' files: a FIFO, a device, binary or over the limit
        # is refused before a byte is parsed
        text = read_text(path, '', MAX_FILE_BYTES)
        # rcl refuses aliases (and an alias bomb would expand without end)
        root = compose_yaml(text, aliases=False)
    except InputFileError as exc:
        raise ParamFileError(f'{path}: cannot be read as parameters ({exc})') from None
    except YamlLimit as exc:
        raise ParamFileError(f'{path}: cannot be read as parameters ({exc})') from None
    except yaml.YAMLError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ParamFileError(f'{path}: cannot be read as parameters ({first})') from None
    out: list[Given] = []
    if root is None:
        return out
    if not isinstance(root, yaml.MappingNode):
        raise ParamFileError(f'{path}: a parameter file maps node names to ros__parameters')
    for key, body in root.value:
        section = str(key.value)
        params = _section_parameters(body)
        if params is None:
            continue      # namespaces nest further down: rcl reads those, names them too
        found: list = []
        _flatten(params, '', found)
        out += [Given(path, section, name, value, kind) for name, value, kind in found]
    return out


def _section_parameters(body):
    if isinstance(body, yaml.MappingNode):
        for key, value in body.value:
            if key.value == 'ros__parameters' and isinstance(value, yaml.MappingNode):
                return value
    return None


def cli_values(assignments: Iterable[str]) -> list[Given]:
    """Type the ``-p name:=value`` assignments (their value is YAML, as rcl reads it)."""
    out = []
    for a in assignments:
        name, sep, text = a.partition(':=')
        if not sep:
            continue                  # rcl refuses it itself
        try:
            node = compose_yaml(text) if text.strip() else yaml.ScalarNode('', '')
        except yaml.YAMLError:          # not YAML, or past the bounds: the string it is
            node = yaml.ScalarNode('', text)
        value, kind = _typed(node) if node is not None else ('', 'string')
        out.append(Given('-p', '', name, value, kind))
    return out


def applies(section: str, fq_name: str) -> bool:
    """Tell whether a file's node key (a name or a wildcard pattern) is for node ``fq_name``."""
    key = section if section.startswith('/') else '/' + section
    if '*' not in key:
        return key == fq_name
    pattern = re.escape(key).replace(r'\*\*', '.*').replace(r'\*', '[^/]*')
    return re.fullmatch(pattern, fq_name) is not None


def is_wildcard(section: str) -> bool:
    """Tell whether a node key is a pattern (for several nodes) rather than one name."""
    return '*' in section


def type_name(descriptor) -> str:
    """Return the type of a ParameterDescriptor as written here (double, int[], ...)."""
    return _TYPES.get(int(descriptor.type), f'type {descriptor.type}')


def _fits(kind: str, want: str) -> bool:
    # ros_params takes whole numbers for doubles (not in arrays: rclpy refuses those)
    return kind == want or (want == 'double' and kind == 'int')


def _shown(g: Given) -> str:
    return f'{g.name}={g.value!r}'


def _where(g: Given) -> str:
    return '-p' if g.source == '-p' else f'{g.source} [{g.section}]'


def _allowed(descriptor) -> str:
    text = f'{type_name(descriptor)}'
    extra = getattr(descriptor, 'additional_constraints', '') or ''
    extra = extra[:-2] if extra.endswith(' 1') else extra      # the unit of a pure number
    return text + (f' in {extra}' if extra else '')


def closest(name: str, names: Iterable[str]) -> str | None:
    """Return the name of ``names`` that ``name`` most likely misspells, or None."""
    names = sorted(names)
    low = name.lower()
    close = ([n for n in names if n.lower() == low]
             or [n for n in names if len(low) >= 3 and n.lower().startswith(low)]
             or difflib.get_close_matches(name, names, n=1, cutoff=0.6))
    return close[0] if close else None


def _suggest(name: str, names: Iterable[str]) -> str:
    close = closest(name, names)
    return f"; did you mean '{close}'?" if close else ''


def _a(kind: str) -> str:
    return ('an ' if kind[0] in 'aeiou' else 'a ') + kind


def _wrong_type(g: Given, want, owner: str = '') -> str:
    return (f'{_where(g)}: {_shown(g)} ({_a(g.type)}): {g.name}{owner} takes '
            f'{_a(_allowed(want))}')


def bench_declarations() -> dict[str, dict]:
    """Return node name -> {parameter name: ros_params.Decl} of every node of the bench."""
    out = {}
    for node, module, function in BENCH_NODES:
        decls = getattr(importlib.import_module(module), function)()
        out[node] = {d.name: d for d in decls}
    return out


def check_node(node_name: str, fq_name: str, declared: Mapping[str, Any],
               argv: Sequence[str] | None = None) -> None:
    """Check the start values of one node against its declarations; ParamFileError if bad.

    ``declared`` maps each parameter the node declared to its descriptor. ``argv``: the
    node's command line (default ``sys.argv``).
    """
    files, assignments = ros_arguments(sys.argv if argv is None else argv)
    given = [g for path in files for g in file_values(path)] + cli_values(assignments)
    others = None
    for g in given:
        if g.section and not applies(g.section, fq_name):
            continue
        want = declared.get(g.name)
        if want is None:
            if g.name in BUILT_IN or g.name.startswith(_BUILT_IN_PREFIXES):
                continue
            if g.section and is_wildcard(g.section):
                if others is None:
                    others = bench_declarations()
                if any(g.name in decls for decls in others.values()):
                    continue
                known = {n for decls in others.values() for n in decls}
                raise ParamFileError(
                    f'{_where(g)}: {_shown(g)} is not a parameter of any node of the bench'
                    + _suggest(g.name, known))
            raise ParamFileError(f'{_where(g)}: {_shown(g)} is not a parameter of /{node_name}'
                                 + _suggest(g.name, declared))
        if not _fits(g.type, type_name(want)):
            raise ParamFileError(_wrong_type(g, want))


def check_files(files: Sequence[str], nodes: Mapping[str, Mapping[str, Any]] | None = None
                ) -> None:
    """Check parameter files for the bench before it starts; ParamFileError if bad.

    ``nodes``: node name -> {parameter: ros_params.Decl} (default: every node of the
    bench, :func:`bench_declarations`). Every section must be for one of them, every name
    of a section one of its nodes' parameters, of the declared type, and accepted by each
    of those nodes' ``Decl.check`` (the value's range); across parameters the nodes check
    at their start.
    """
    nodes = bench_declarations() if nodes is None else nodes
    for path in files:
        for g in file_values(path):
            targets = [n for n in nodes if applies(g.section, '/' + n)]
            if not targets:
                raise ParamFileError(
                    f'{path}: section [{g.section}] is for no node of the bench (nodes: '
                    + ', '.join(nodes) + ')')
            owners = [n for n in targets if g.name in nodes[n]]
            if not owners:
                if g.name in BUILT_IN or g.name.startswith(_BUILT_IN_PREFIXES):
                    continue
                known = {p for n in targets for p in nodes[n]}
                who = 'any node of the bench' if len(targets) > 1 else f'/{targets[0]}'
                raise ParamFileError(f'{_where(g)}: {_shown(g)} is not a parameter of {who}'
                                     + _suggest(g.name, known))
            for n in owners:
                decl = nodes[n][g.name]
                if not _fits(g.type, type_name(decl.descriptor)):
                    raise ParamFileError(_wrong_type(g, decl.descriptor, f' of /{n}'))
                if decl.check is None:
                    continue
                double = g.type == 'int' and type_name(decl.descriptor) == 'double'
                value = float(g.value) if double else g.value
                try:
                    decl.check(g.name, value)
                except (ValueError, TypeError) as exc:
                    raise ParamFileError(f'{_where(g)}: /{n} refuses {_shown(g)}: '
                                         f'{exc}') from None


__all__ = ['BENCH_NODES', 'Given', 'ParamFileError', 'applies', 'bench_declarations',
           'check_files', 'check_node', 'cli_values', 'closest', 'file_values', 'ros_arguments',
           'type_name']
