"""``ros2 param list|get|set|describe|dump|load|delete``: another node's parameters.

Through the node's parameter services (rclpy's AsyncParameterClient), with ros2param's
output: ``list`` ``  name`` lines (under ``/node:`` when no node is named), ``get``
``Double value is: 2.5``, ``set`` ``Set parameter successful``, ``describe`` the
descriptor (type, description, constraints), ``dump`` the ``/node: ros__parameters:``
YAML, ``load FILE`` one ``Set parameter NAME successful`` line per parameter. An unknown
node: ``Node not found``, exit 1; a node without parameter services: ``Wait for service
timed out waiting for parameter services for node /x``.

Two differences from ros2cli, both so that a script sees a failure: a rejected ``set``,
``load`` or ``delete`` (``Setting parameter failed: <the node's reason>`` on stderr) exits
1, where ros2cli exits 0; and the wait for the node (``--timeout``) is 5 s by default
instead of 1 (discovery on a loaded machine). An integer no parameter can hold (outside
64 bits) is refused before the call: ``Setting parameter failed: NAME=VALUE does not fit
a 64-bit integer parameter [...]``, exit 1 (rclpy would fail inside the call).
"""

from __future__ import annotations

import re
import sys

import yaml

from .common import absolute_node_name, add_command, add_node_arguments, CliNode, \
    CommandError, TARGET_WAIT_S

SERVICE_WAIT_S = 5.0
INT64_MIN, INT64_MAX = -2**63, 2**63 - 1
TYPE_NAMES = {0: 'not set', 1: 'boolean', 2: 'integer', 3: 'double', 4: 'string',
              5: 'byte array', 6: 'boolean array', 7: 'integer array', 8: 'double array',
              9: 'string array'}
GET_LABELS = {1: ('Boolean value is:', 'bool_value'), 2: ('Integer value is:', 'integer_value'),
              3: ('Double value is:', 'double_value'), 4: ('String value is:', 'string_value'),
              5: ('Byte values are:', 'byte_array_value'),
              6: ('Boolean values are:', 'bool_array_value'),
              7: ('Integer values are:', 'integer_array_value'),
              8: ('Double values are:', 'double_array_value'),
              9: ('String values are:', 'string_array_value')}


def _client(cli: CliNode, node_name: str):
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(cli.node, node_name)
    if not client.wait_for_services(timeout_sec=SERVICE_WAIT_S):
        raise CommandError('Wait for service timed out waiting for parameter services for '
                           f'node {node_name}')
    return client


def _result(cli: CliNode, future, node_label: str):
    cli.spin_until_future(future)
    response = future.result()
    if response is None:
        raise CommandError(f'Exception while calling service of node {node_label}: '
                           f'{future.exception()}')
    return response


def _open(args) -> tuple[CliNode, str]:
    """Return the CLI node and the target's full name (CommandError 'Node not found')."""
    name = absolute_node_name(args.node_name)
    cli = CliNode(args)
    timeout = TARGET_WAIT_S if args.timeout is None else args.timeout
    if not cli.wait_for_node(name, args.include_hidden_nodes, timeout):
        cli.close()
        raise CommandError('Node not found')
    return cli, name


def _list(args) -> int:
    with CliNode(args, discover=not args.node_name) as cli:
        wanted = absolute_node_name(args.node_name)
        if wanted:
            if not cli.wait_for_node(wanted, args.include_hidden_nodes, TARGET_WAIT_S):
                raise CommandError('Node not found')
            names = [wanted]
        else:
            names = cli.node_names(args.include_hidden_nodes)
        pattern = re.compile(args.filter[0]) if args.filter else None
        for node_name in sorted(names):
            try:
                client = _client(cli, node_name)
            except CommandError as exc:
                print(exc)
                continue
            try:   # ros2param quotes the node here, and goes on with the next one
                listed = _result(cli, client.list_parameters(prefixes=args.param_prefixes),
                                 f"'{node_name}'")
            except CommandError as exc:
                print(exc, file=sys.stderr)
                continue
            params = sorted(listed.result.names)
            if pattern is not None:
                params = [p for p in params if pattern.match(p)]
            if not args.node_name and params:
                print(f'{node_name}:')
            types = {}
            if args.param_type:
                described = _result(cli, client.describe_parameters(params), node_name)
                types = {d.name: TYPE_NAMES[d.type] for d in described.descriptors}
            for p in params:
                print(f'  {p} (type: {types[p]})' if args.param_type else f'  {p}')
    return 0


def _get(args) -> int:
    cli, name = _open(args)
    with cli:
        response = _result(cli, _client(cli, name).get_parameters([args.parameter_name]), name)
        if not response.values:
            raise CommandError('Parameter not set')
        value = response.values[0]
        if value.type == 0:
            label, shown = 'Parameter not set.', None
        elif value.type in GET_LABELS:
            label, attr = GET_LABELS[value.type]
            shown = getattr(value, attr)
            if value.type in (7, 8):
                shown = list(shown)
        else:
            raise CommandError(f"Unknown parameter type '{value.type}'")
        if args.hide_type:
            print(shown)
        else:
            print(label, shown) if shown is not None else print(label)
    return 0


def _set_results(results, names, ok_text: str, fail_text: str) -> int:
    status = 0
    for result, pname in zip(results, names):
        head = ok_text.format(name=pname) if result.successful else fail_text.format(name=pname)
        line = head + (f': {result.reason}' if result.reason else '')
        if result.successful:
            print(line)
        else:
            print(line, file=sys.stderr)
            status = 1
    return status


def _set_one(args, value, ok_text: str, fail_text: str) -> int:
    """Set ``args.parameter_name`` to ``value()`` (made once the node is found)."""
    from rcl_interfaces.msg import Parameter
    cli, name = _open(args)
    with cli:
        parameter = Parameter(name=args.parameter_name, value=value())
        response = _result(cli, _client(cli, name).set_parameters([parameter]), name)
        return _set_results(response.results, [args.parameter_name], ok_text, fail_text)


def _too_big(name: str, text: str) -> CommandError:
    return CommandError(f'Setting parameter failed: {name}={text} does not fit a 64-bit '
                        f'integer parameter [{INT64_MIN}, {INT64_MAX}]')


def _checked(name: str, value):
    """Return the ParameterValue ``value``, refused if an integer of it has more than 64 bits."""
    ints = [value.integer_value] if value.type == 2 else []     # PARAMETER_INTEGER
    for x in ints:
        if not INT64_MIN <= x <= INT64_MAX:
            raise _too_big(name, str(x))
    return value


def parameter_value(name: str, text: str):
    """Return the ParameterValue ``ros2 param set NODE NAME TEXT`` sends (rclpy's guess)."""
    from rclpy.parameter import get_parameter_value
    try:
        return _checked(name, get_parameter_value(string_value=text))
    except OverflowError:                # an integer array's element: array('q') refuses it
        raise _too_big(name, text) from None


def _set(args) -> int:
    return _set_one(args, lambda: parameter_value(args.parameter_name, args.value),
                    'Set parameter successful', 'Setting parameter failed')


def _delete(args) -> int:
    from rcl_interfaces.msg import ParameterValue
    return _set_one(args, lambda: ParameterValue(type=0),
                    'Deleted parameter successfully', 'Deleting parameter failed')


def _describe(args) -> int:
    cli, name = _open(args)
    with cli:
        response = _result(cli, _client(cli, name).describe_parameters(args.parameter_names),
                           name)
        for d in response.descriptors:
            print('Parameter name:', d.name)
            print('  Type:', TYPE_NAMES[d.type])
            if d.description:
                print('  Description:', d.description)
            print('  Constraints:')
            if d.read_only:
                print('    Read only: true')
            ranges = list(d.floating_point_range) + list(d.integer_range)
            if ranges:
                print('    Min value:', ranges[0].from_value)
                print('    Max value:', ranges[0].to_value)
                if ranges[0].step:
                    print('    Step:', ranges[0].step)
            if d.additional_constraints:
                print('    Additional constraints:', d.additional_constraints)
    return 0


def _dump(args) -> int:
    from rclpy.parameter import parameter_value_to_python
    cli, name = _open(args)
    with cli:
        client = _client(cli, name)
        listed = _result(cli, client.list_parameters(), name)
        names = sorted(listed.result.names)
        values = _result(cli, client.get_parameters(names), name).values
        params: dict = {}
        for pname, value in zip(names, values):
            node = params
            *groups, leaf = pname.split('.')
            for g in groups:
                node = node.setdefault(g, {})
            node[leaf] = parameter_value_to_python(value)
        print(yaml.dump({name: {'ros__parameters': params}}, default_flow_style=False))
    return 0


def _load(args) -> int:
    from rclpy.parameter import parameter_dict_from_yaml_file
    cli, name = _open(args)
    with cli:
        client = _client(cli, name)
        try:
            params = list(parameter_dict_from_yaml_file(
                args.parameter_file, not args.no_use_wildcard, target_nodes=[name]).values())
        except FileNotFoundError:
            raise CommandError(f'Parameter file {args.parameter_file} not found') from None
        except (RuntimeError, yaml.YAMLError) as exc:
            raise CommandError(str(exc).replace('\n', ' ')) from None
        except OverflowError:            # an integer array's element beyond 64 bits
            raise CommandError(f'Parameter file {args.parameter_file}: an integer array '
                               f'holds a value outside [{INT64_MIN}, {INT64_MAX}]') from None
        for p in params:
            _checked(p.name, p.value)
        response = _result(cli, client.set_parameters(params), name)
        return _set_results(response.results, [p.name for p in params],
                            'Set parameter {name} successful', 'Set parameter {name} failed')


def _node_args(v, *, node_required: bool = True) -> None:
    add_node_arguments(v)
    v.add_argument('node_name', nargs=None if node_required else '?',
                   help='Name of the ROS node')
    v.add_argument('--include-hidden-nodes', action='store_true',
                   help='Consider hidden nodes as well')


def _timeout(v) -> None:
    v.add_argument('--timeout', metavar='N', type=float, default=None,
                   help=f'Wait for N seconds until node becomes available (default '
                        f'{TARGET_WAIT_S:g} s)')


def register(commands) -> None:
    """Add ``param`` and its verbs to the command parsers."""
    _, verbs = add_command(commands, 'param')
    v = verbs.add_parser('list', help='Output a list of available parameters')
    _node_args(v, node_required=False)
    v.add_argument('--filter', nargs=1, help='Only parameters matching the regex expression '
                   'will be showed. Supports `re` regex syntax.')
    v.add_argument('--param-prefixes', nargs='+', default=[],
                   help='Only list parameters with the provided prefixes')
    v.add_argument('--param-type', action='store_true',
                   help='Print parameter types with parameter names')
    v.set_defaults(func=_list)
    v = verbs.add_parser('get', help='Get parameter')
    _node_args(v)
    v.add_argument('parameter_name', help='Name of the parameter')
    v.add_argument('--hide-type', action='store_true', help='Hide the type information')
    _timeout(v)
    v.set_defaults(func=_get)
    v = verbs.add_parser('set', help='Set parameter')
    _node_args(v)
    v.add_argument('parameter_name', help='Name of the parameter')
    v.add_argument('value', help='Value of the parameter')
    _timeout(v)
    v.set_defaults(func=_set)
    v = verbs.add_parser('delete', help='Delete parameter')
    _node_args(v)
    v.add_argument('parameter_name', help='Name of the parameter')
    _timeout(v)
    v.set_defaults(func=_delete)
    v = verbs.add_parser('describe', help='Show descriptive information about declared '
                         'parameters')
    _node_args(v)
    v.add_argument('parameter_names', nargs='+', help='Names of the parameters')
    _timeout(v)
    v.set_defaults(func=_describe)
    v = verbs.add_parser('dump', help='Show all of the parameters of a node in a YAML file '
                         'format')
    _node_args(v)
    _timeout(v)
    v.set_defaults(func=_dump)
    v = verbs.add_parser('load', help='Load parameter file for a node')
    _node_args(v)
    v.add_argument('parameter_file', help='Parameter file')
    v.add_argument('--no-use-wildcard', action='store_true',
                   help="Do not load parameters in the '/**' namespace into the node")
    _timeout(v)
    v.set_defaults(func=_load)
