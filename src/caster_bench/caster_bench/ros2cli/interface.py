"""``ros2 interface show|list|packages|package|proto``: the message and service definitions.

``show TYPE`` prints the ``.msg``/``.srv`` file from ``<prefix>/share/<pkg>/`` with every
nested message expanded below its field, indented by a tab per level (comments of the
top level only, ``--all-comments`` everywhere, ``--no-comments`` none), as ros2interface
does; ``-`` reads TYPE from stdin. An unknown package or type: ros2interface's message,
exit 1.
"""

from __future__ import annotations

import os
import sys

from .common import add_command, CommandError, get_message, get_service
from .convert import message_to_yaml

SEPARATORS = ('---',)


def interface_path(identifier: str) -> str:
    """Return the definition file of ``pkg/msg/Name`` (ValueError, LookupError as rosidl says)."""
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError
    parts = identifier.split('/')
    if len(parts) < 2:
        raise ValueError(f"Invalid name '{identifier}'. Expected at least two parts separated "
                         "by '/'")
    if not all(parts):
        raise ValueError(f"Invalid name '{identifier}'. Must not contain empty parts")
    if '..' in parts:
        raise ValueError(f"Invalid name '{identifier}'. Must not contain '..'")
    try:
        prefix = get_package_prefix(parts[0])
    except (PackageNotFoundError, ValueError):
        raise LookupError(f"Unknown package '{parts[0]}'") from None
    path = os.path.join(prefix, 'share', identifier)
    if len(parts[-1].rsplit('.', 1)) == 1:
        with_suffix = f'{path}.{parts[-2]}'
        if os.path.exists(with_suffix):
            return with_suffix
        path += '.idl'
    if not os.path.exists(path):
        raise LookupError(f"Could not find the interface '{path}'")
    return path


class _Line:
    """One line of a definition file, parsed as rosidl_adapter parses a message line."""

    def __init__(self, package: str, name: str, text: str):
        from rosidl_adapter.parser import parse_message_string
        self.text = text
        self.spec = None if text in SEPARATORS else parse_message_string(
            pkg_name=package, msg_name=name, message_string=text)

    @property
    def field(self):
        return self.spec.fields[0] if self.spec is not None and self.spec.fields else None

    @property
    def constant(self):
        return self.spec.constants[0] if self.spec is not None and self.spec.constants else None

    def is_comment(self) -> bool:
        return bool(self.spec is not None and self.spec.annotations.get('comment'))

    def trailing_comment(self) -> str | None:
        for item in (self.field, self.constant):
            if item is not None and item.annotations.get('comment'):
                return item.annotations['comment'][0]
        return None

    def nested_type(self) -> str | None:
        f = self.field
        if f is None or '/' not in str(f.type):
            return None
        text = str(f.type)
        if f.type.is_array:
            text = text[:text.find('[')]
        return text.replace('/', '/msg/')


def _lines(identifier: str):
    parts = identifier.split('/')
    if len(parts) != 3:
        raise ValueError(f"Invalid name '{identifier}'. Expected three parts separated by '/'")
    with open(interface_path(identifier)) as f:
        for text in f:
            yield _Line(parts[0], parts[2], text.rstrip())


def show_lines(identifier: str, comments: bool = True, nested_comments: bool = False,
               level: int = 0):
    """Yield the lines ``ros2 interface show`` prints for ``identifier``."""
    for line in _lines(identifier):
        text = line.text
        skip = False
        if not comments:
            if not text or line.is_comment():
                skip = True
            elif line.trailing_comment() is not None:
                text = text[:text.find(line.trailing_comment()) - 1].strip()
        if not skip:
            yield ('\t' * level + text) if text else ''
        nested = line.nested_type()
        if nested:
            yield from show_lines(nested, nested_comments, nested_comments, level + 1)


def _show(args) -> int:
    identifier = args.type
    if identifier == '-':
        identifier = sys.stdin.readline().strip()
        if not identifier:
            raise CommandError('the passed value is empty')
    try:
        for text in show_lines(identifier, not args.no_comments, args.all_comments):
            print(text)
    except (ValueError, LookupError) as exc:
        raise CommandError(str(exc)) from None
    return 0


def _interfaces(packages=()) -> dict[str, list[str]]:
    from ament_index_python import get_resource, get_resources, has_resource
    names = list(packages) or sorted(get_resources('rosidl_interfaces'))
    out = {}
    for package in names:
        if not has_resource('packages', package):
            raise CommandError(f"Unknown package '{package}'")
        try:
            content, _ = get_resource('rosidl_interfaces', package)
        except LookupError:
            continue
        found = sorted({n.rsplit('.', 1)[0] for n in content.splitlines() if '_' not in n})
        if found:
            out[package] = found
    return out


def _list(args) -> int:
    interfaces = _interfaces()
    kinds = [k for k, on in (('msg', args.only_msgs), ('srv', args.only_srvs),
                             ('action', args.only_actions)) if on] or ['msg', 'srv', 'action']
    titles = {'msg': 'Messages:', 'srv': 'Services:', 'action': 'Actions:'}
    for kind in kinds:
        print(titles[kind])
        for package, names in interfaces.items():
            for n in names:
                if n.startswith(kind + '/'):
                    print(f'    {package}/{n}')
    return 0


def _packages(args) -> int:
    for package in _interfaces():
        print(package)
    return 0


def _package(args) -> int:
    for n in _interfaces([args.package_name]).get(args.package_name, []):
        print(f'{args.package_name}/{n}')
    return 0


def _proto(args) -> int:
    try:
        cls = get_message(args.type)
        instance = cls()
    except ValueError:
        try:
            instance = get_service(args.type).Request()
        except ValueError:
            raise CommandError(f"The passed interface type is invalid: '{args.type}'") from None
    text = message_to_yaml(instance)
    print(f'"{text}"' if not args.no_quotes else text)
    return 0


def register(commands) -> None:
    """Add ``interface`` and its verbs to the command parsers."""
    _, verbs = add_command(commands, 'interface', 'Show information about ROS interfaces')
    v = verbs.add_parser('show', help='Output the interface definition')
    group = v.add_mutually_exclusive_group()
    group.add_argument('--all-comments', action='store_true',
                       help='Show all comments, including for nested interface definitions')
    group.add_argument('--no-comments', action='store_true',
                       help='Show no comments or whitespace')
    v.add_argument('type', help='Show an interface definition (e.g. '
                   "'example_interfaces/msg/String'); '-' reads it from stdin")
    v.set_defaults(func=_show)
    v = verbs.add_parser('list', help='List all interface types available')
    v.add_argument('-m', '--only-msgs', action='store_true', help='Print out only the messages')
    v.add_argument('-s', '--only-srvs', action='store_true', help='Print out only the services')
    v.add_argument('-a', '--only-actions', action='store_true',
                   help='Print out only the actions')
    v.set_defaults(func=_list)
    v = verbs.add_parser('packages', help='Output a list of packages that provide interfaces')
    v.set_defaults(func=_packages)
    v = verbs.add_parser('package', help='Output a list of available interface types within '
                         'one package')
    v.add_argument('package_name', help="Name of the ROS package (e.g. 'example_interfaces')")
    v.set_defaults(func=_package)
    v = verbs.add_parser('proto', help='Output an interface prototype')
    v.add_argument('type', help='Show an interface definition (e.g. '
                   "'example_interfaces/msg/String')")
    v.add_argument('--no-quotes', action='store_true',
                   help='if true output has no outer quotes.')
    v.set_defaults(func=_proto)
