"""What the verbs share: the command-line node, discovery waits, parsers, argument types, errors.

Errors follow ros2cli: a verb that cannot do its job raises :class:`CommandError`, whose
text goes to stderr with exit status 1 (ros2cli's ``RuntimeError`` or returned string);
argparse errors exit 2; something ros2cli has but this ``ros2`` does not provide raises
:class:`NotProvided` (one line, exit 2), options of that kind are registered with
:class:`NotProvidedOption` so the line names them.

Discovery: there is no daemon (ros2cli's keeps a node up between commands), so each
command creates a hidden node (``_ros2cli_<pid>``) and discovers the graph anew: it spins
``--spin-time`` (0.5 s, as ros2cli's direct node). The commands that list the graph
(``node list``, ``topic list``, ...) then go on until the graph (nodes, topics, services,
endpoint counts) has not changed for :data:`SETTLE_S`, at most :data:`DISCOVERY_CAP_S` in
all, and while no other node is found at least :data:`EMPTY_WAIT_S` (on a loaded machine
the first peer can take a second or more: a fixed 0.5 s then lists nothing). A command
that needs one named node, topic or service waits up to :data:`TARGET_WAIT_S` for it, then
reports it missing with ros2cli's message.
"""

from __future__ import annotations

import argparse
import importlib
import os
import time
from typing import Callable

NOT_PROVIDED_STATUS = 2
DEFAULT_SPIN_TIME = 0.5           # ros2cli.node.direct.DEFAULT_TIMEOUT
TARGET_WAIT_S = 5.0               # the longest extra wait for a named target
SETTLE_S = 1.0                    # the graph unchanged this long: discovery is done (0.4 s
#   missed nodes at load 6 to 10: a loaded participant's node names came later)
EMPTY_WAIT_S = 2.0                # no peer found yet: keep looking at least this long
DISCOVERY_CAP_S = 5.0             # the longest discovery at start
# A listing lasts at least this long: with discovery on localhost (no multicast) a peer
# that missed this node's first announcements answers at its next periodic one (Fast DDS:
# every 3 s); shorter, 'ros2 node list' missed running bench nodes in 5 of 12 runs at
# load 4 to 6 (with --spin-time 3: 4 of 4 complete)
LIST_MIN_S = 3.2
HIDDEN_PREFIX = '_'
NODE_NAME_PREFIX = '_ros2cli'
SHIM = 'this ros2 (the caster-bench ros2 on rclpy; no ros2cli installed)'


class CommandError(Exception):
    """A verb failed: the message goes to stderr, exit status 1 (as ros2cli)."""


class NotProvided(Exception):
    """Something ros2cli has that this ros2 does not provide: one line, exit status 2."""


def not_provided(what: str, provided: list[str] | None = None) -> NotProvided:
    """Return the error saying ``what`` is not provided (and what is, if given)."""
    tail = f'; provided: {", ".join(provided)}' if provided else ''
    return NotProvided(f'{what} is not provided by {SHIM}{tail}')


class NotProvidedOption(argparse.Action):
    """An option ros2cli accepts that this ros2 does not implement: refuse it by name."""

    def __init__(self, option_strings, dest, nargs=0, **kwargs):
        kwargs.setdefault('help', argparse.SUPPRESS)
        kwargs.pop('default', None)
        super().__init__(option_strings, dest, nargs=nargs, default=argparse.SUPPRESS,
                         **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        """Exit 2 with one line naming the option."""
        parser.exit(NOT_PROVIDED_STATUS,
                    f'{parser.prog}: option {option_string} is not provided by {SHIM}\n')


def refuse_options(parser: argparse.ArgumentParser, *specs: tuple[tuple[str, ...], object]
                   ) -> None:
    """Register ros2cli options that are not provided (each spec: names, nargs)."""
    for names, nargs in specs:
        parser.add_argument(*names, action=NotProvidedOption, nargs=nargs)


def add_command(commands, name: str, help_text: str | None = None):
    """Add ``ros2 NAME`` and the subparsers of its verbs; (its parser, the subparsers).

    ``help_text`` defaults to ros2cli's ``Various NAME related sub-commands``; the command
    without a verb prints its help and exits 0, as ros2cli.
    """
    help_text = help_text or f'Various {name} related sub-commands'
    parser = commands.add_parser(name, help=help_text, description=help_text)
    verbs = parser.add_subparsers(
        title='Commands', metavar=f'Call `ros2 {name} <command> -h` for more detailed usage.')
    parser.set_defaults(func=lambda args: parser.print_help() or 0)
    return parser, verbs


# --- argument types (ros2cli's) ---------------------------------------------------------------

def _number(text: str, cast: Callable, accept: Callable[[object], bool], out_of_range: str,
            unparsable: str | None = None):
    """Parse ``text`` with ``cast``; argparse's error ``out_of_range`` unless ``accept``."""
    try:
        value = cast(text)
    except ValueError:
        raise argparse.ArgumentTypeError(unparsable or out_of_range) from None
    if not accept(value):
        raise argparse.ArgumentTypeError(out_of_range)
    return value


def positive_int(text: str) -> int:
    """Parse a positive integer (ros2topic.api.positive_int)."""
    return _number(text, int, lambda v: v > 0, 'value must be a positive integer')


def unsigned_int(text: str) -> int:
    """Parse a non-negative integer (ros2cli.helpers.unsigned_int)."""
    return _number(text, int, lambda v: v >= 0, 'value must be non-negative integer')


def nonnegative_int(text: str) -> int:
    """Parse a non-negative integer (ros2topic pub's --times)."""
    return _number(text, int, lambda v: v >= 0, 'Value must be positive or zero',
                   f'invalid int value: {text!r}')


def positive_float(text: str) -> float:
    """Parse a positive float (ros2topic.api.positive_float)."""
    return _number(text, float, lambda v: v > 0.0, 'Value must be positive',
                   'Expects a floating point number')


def add_node_arguments(parser: argparse.ArgumentParser, *, daemon: bool = True) -> None:
    """Add ros2cli's node strategy options (there is no daemon here: --no-daemon is a no-op)."""
    parser.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME,
                        help='Spin time in seconds to wait for discovery')
    parser.add_argument('-s', '--use-sim-time', action='store_true',
                        help='Enable ROS simulation time')
    if daemon:
        parser.add_argument('--no-daemon', action='store_true',
                            help='Do not spawn nor use an already running daemon (there is '
                                 'no daemon in this ros2: always the case)')


# --- interface types ------------------------------------------------------------------------

def _interface(identifier: str, kind: str):
    parts = identifier.split('/')
    if len(parts) == 2:
        parts = [parts[0], kind, parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] != kind:
        raise ValueError(identifier)
    module = importlib.import_module(f'{parts[0]}.{parts[1]}')
    return getattr(module, parts[2])


def get_message(identifier: str):
    """Return the message class of ``pkg/msg/Name`` (or ``pkg/Name``); ValueError if none."""
    try:
        cls = _interface(identifier, 'msg')
    except (AttributeError, ModuleNotFoundError, ValueError):
        raise ValueError(identifier) from None
    if not hasattr(cls, 'SLOT_TYPES'):
        raise ValueError(identifier)
    return cls


def get_service(identifier: str):
    """Return the service class of ``pkg/srv/Name`` (or ``pkg/Name``); ValueError if none."""
    try:
        cls = _interface(identifier, 'srv')
    except (AttributeError, ModuleNotFoundError, ValueError):
        raise ValueError(identifier) from None
    if not (hasattr(cls, 'Request') and hasattr(cls, 'Response')):
        raise ValueError(identifier)
    return cls


# --- names ----------------------------------------------------------------------------------

def absolute_node_name(name: str | None) -> str | None:
    """Return ``/name`` for ``name`` (ros2node.api.get_absolute_node_name)."""
    if not name:
        return None
    return name if name.startswith('/') else '/' + name


def split_node_name(full: str) -> tuple[str, str]:
    """Return (name, namespace) of a fully qualified node name."""
    full = absolute_node_name(full)
    namespace, name = full.rsplit('/', 1)
    return name, namespace or '/'


def is_hidden_name(name: str) -> bool:
    """Tell whether a topic, service or node name has a part starting with '_'."""
    return any(part.startswith(HIDDEN_PREFIX) for part in name.split('/'))


# --- the command-line node --------------------------------------------------------------------

class CliNode:
    """ros2cli's direct node: a hidden node in its own context, spun for discovery first.

    Args:
        args: the parsed arguments (``spin_time``, ``use_sim_time`` are read if present).
        node_name: the node's name (default ``_ros2cli_<pid>``).
        spin: spin ``args.spin_time`` seconds at start so the graph is discovered.
        discover: then wait until the graph settles (the listing commands).
    """

    def __init__(self, args=None, *, node_name: str | None = None, spin: bool = True,
                 discover: bool = False, start_parameter_services: bool = False):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(
            node_name or f'{NODE_NAME_PREFIX}_{os.getpid()}', context=self.context,
            start_parameter_services=start_parameter_services,
            parameter_overrides=[Parameter('use_sim_time',
                                           value=bool(getattr(args, 'use_sim_time', False)))],
            automatically_declare_parameters_from_overrides=True)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        spin_time = float(getattr(args, 'spin_time', DEFAULT_SPIN_TIME))
        if discover:
            self.discover(spin_time, min_s=LIST_MIN_S)
        elif spin:
            self.spin_for(spin_time)

    def __enter__(self) -> 'CliNode':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            self._rclpy.try_shutdown(context=self.context)

    def ok(self) -> bool:
        """Tell whether the context still runs (False after Ctrl-C or SIGTERM)."""
        return self.context.ok()

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` (discovery happens meanwhile)."""
        deadline = time.monotonic() + max(0.0, seconds)
        while self.ok():
            left = deadline - time.monotonic()
            if left <= 0:
                break
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def _graph(self) -> tuple:
        node = self.node
        topics = sorted((n, tuple(t), node.count_publishers(n), node.count_subscribers(n))
                        for n, t in node.get_topic_names_and_types())
        return (tuple(sorted(node.get_node_names_and_namespaces())), tuple(topics),
                tuple(sorted((n, tuple(t)) for n, t in node.get_service_names_and_types())))

    def discover(self, spin_time: float = 0.0, cap_s: float = DISCOVERY_CAP_S,
                 min_s: float = 0.0) -> None:
        """Spin until the graph has settled (see the module docstring), at least ``min_s``."""
        start = time.monotonic()
        self.spin_for(spin_time)
        cap = start + max(spin_time, cap_s)
        last, since = self._graph(), time.monotonic()
        while self.ok() and time.monotonic() < cap:
            self.executor.spin_once(timeout_sec=0.05)
            now, graph = time.monotonic(), self._graph()
            if graph != last:
                last, since = graph, now
                continue
            peers = len(self.node_names(include_hidden=True)) > 1
            if now - since >= SETTLE_S and now - start >= min_s and (
                    peers or now - start >= EMPTY_WAIT_S):
                break

    def wait_for(self, predicate: Callable[[], bool], timeout: float,
                 period: float = 0.05) -> bool:
        """Spin until ``predicate()`` is true or ``timeout`` s passed; its last value."""
        deadline = time.monotonic() + timeout
        while self.ok():
            if predicate():
                return True
            if time.monotonic() >= deadline:
                break
            self.executor.spin_once(timeout_sec=period)
        return bool(predicate())

    def spin_until_future(self, future, timeout: float | None = None) -> bool:
        """Spin until ``future`` is done (or ``timeout`` s); whether it is done."""
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        return future.done()

    # graph -----------------------------------------------------------------------------------
    def node_names(self, include_hidden: bool = False) -> list[str]:
        """Fully qualified names of the nodes discovered."""
        out = []
        for name, namespace in self.node.get_node_names_and_namespaces():
            if not include_hidden and (not name or name.startswith(HIDDEN_PREFIX)):
                continue
            out.append(namespace + ('' if namespace.endswith('/') else '/') + name)
        return out

    def wait_for_node(self, full_name: str, include_hidden: bool = False,
                      timeout: float = 1.0) -> bool:
        """Wait until the node ``full_name`` is discovered (up to ``timeout`` s)."""
        return self.wait_for(lambda: full_name in self.node_names(include_hidden), timeout)

    def topics(self, include_hidden: bool = False) -> list[tuple[str, list[str]]]:
        """Topic names and types discovered (hidden ones only if asked)."""
        return [(n, t) for n, t in self.node.get_topic_names_and_types()
                if include_hidden or not is_hidden_name(n)]

    def topic_types(self, topic: str, wait: float = TARGET_WAIT_S) -> list[str] | None:
        """Return the types of ``topic`` (waiting up to ``wait`` s for it), None if unknown."""
        def found():
            return any(n == topic for n, _ in self.topics(True))
        if not self.wait_for(found, wait):
            return None
        return next(t for n, t in self.topics(True) if n == topic)

    def services(self, include_hidden: bool = False) -> list[tuple[str, list[str]]]:
        """Service names and types discovered (hidden ones only if asked)."""
        return [(n, t) for n, t in self.node.get_service_names_and_types()
                if include_hidden or not is_hidden_name(n)]


def add_refused_verbs(verbs, command: str, names: tuple[str, ...],
                      provided: list[str]) -> None:
    """Register ros2cli verbs of ``command`` that are not provided: each refuses by name."""
    for verb in names:
        v = verbs.add_parser(verb, add_help=False)
        v.add_argument('rest', nargs=argparse.REMAINDER)
        v.set_defaults(func=_refuser(f'{command} {verb}', provided))


def _refuser(what: str, provided: list[str]):
    def refuse(args):
        raise not_provided(what, provided)
    return refuse


def add_list_verb(verbs, kind: str, func) -> argparse.ArgumentParser:
    """Add ``list`` of the ``kind``s (topic, service): ``-t``, ``-c``, hidden ones; its parser."""
    v = verbs.add_parser('list', help=f'Output a list of available {kind}s')
    add_node_arguments(v)
    v.add_argument('-t', '--show-types', action='store_true',
                   help=f'Additionally show the {kind} type')
    _add_count_argument(v, kind)
    v.add_argument(f'--include-hidden-{kind}s', action='store_true',
                   help=f'Consider hidden {kind}s as well')
    v.set_defaults(func=func)
    return v


def add_find_verb(verbs, kind: str, example: str, func) -> None:
    """Add ``find TYPE`` of the ``kind``s (topic, service); ``example`` names a type."""
    v = verbs.add_parser('find', help=f'Output a list of available {kind}s of a given type')
    add_node_arguments(v)
    v.add_argument(f'{kind}_type', help=f'Name of the ROS {kind} type to filter for '
                   f"(e.g. '{example}')")
    _add_count_argument(v, kind)
    v.set_defaults(func=func)


def _add_count_argument(v, kind: str) -> None:
    v.add_argument('-c', f'--count-{kind}s', action='store_true',
                   help=f'Only display the number of {kind}s discovered')


def print_of_type(names_and_types, wanted: str, count_only: bool) -> int:
    """Print the names whose types include ``wanted`` (``find`` verbs), or their number."""
    names = [n for n, types in names_and_types if wanted in types]
    if count_only:
        print(len(names))
    else:
        for n in names:
            print(n)
    return 0


def add_values_arguments(parser, what: str, example: str) -> None:
    """Add the YAML ``values`` positional and ``--stdin`` (pub, call), one or the other."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument('values', nargs='?', default='{}',
                       help=f'Values to fill the {what} with in YAML format (e.g. {example}), '
                            f'otherwise the {what} is sent with default values')
    group.add_argument('--stdin', action='store_true', help='Read values from standard input')
