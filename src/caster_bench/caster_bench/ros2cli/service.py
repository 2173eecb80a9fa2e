"""``ros2 service list|type|find|call``: the services of the graph, and calling one.

As ros2service: ``list`` prints the names (``-t`` `` [type]``, ``-c`` the count);
``call NAME TYPE [VALUES]`` fills the request from a YAML mapping (``--stdin`` reads it),
prints ``waiting for service to become available...`` while there is no server,
``requester: making request: <request>`` and ``response:`` with the response, and repeats
at ``-r`` Hz if given. A type that is no service: ``The passed service type is invalid``;
a bad field: ``Failed to populate field: ...``; malformed YAML: one line naming the error;
a service served with another type only: ``The service NAME is of type T, not TYPE``
(ros2cli waits for ever); all exit 1. ``echo`` and ``info`` are not provided.
"""

from __future__ import annotations

import sys
import time

from .common import add_command, add_find_verb, add_list_verb, add_node_arguments, \
    add_refused_verbs, add_values_arguments, CliNode, CommandError, get_service, \
    NODE_NAME_PREFIX, print_of_type
from .convert import set_message_fields
from .topic_pub import load_values


def _list(args) -> int:
    with CliNode(args, discover=True) as cli:
        services = cli.services(args.include_hidden_services)
    if args.count_services:
        print(len(services))
    else:
        for name, types in services:
            print(f'{name} [{", ".join(types)}]' if args.show_types else name)
    return 0


def _type(args) -> int:
    with CliNode(args) as cli:
        cli.wait_for(lambda: any(n == args.service_name for n, _ in cli.services(True)), 5.0)
        services = cli.services(True)
    for name, types in services:
        if name == args.service_name:
            for t in types:
                print(t)
            return 0
    return 1


def _find(args) -> int:
    with CliNode(args, discover=True) as cli:
        services = cli.services(args.include_hidden_services)
    return print_of_type(services, args.service_type, args.count_services)


def call(args) -> int:
    """Call the service (once, or at ``--rate`` until Ctrl-C)."""
    if args.rate is not None and args.rate <= 0:
        raise CommandError('rate must be greater than zero')
    period = 1.0 / args.rate if args.rate else None
    try:
        srv = get_service(args.service_type)
    except ValueError:
        raise CommandError('The passed service type is invalid') from None
    values = load_values(sys.stdin.read() if args.stdin else args.values, 'request')
    package, name = args.service_type.split('/')[0], args.service_type.split('/')[-1]
    request = srv.Request()
    try:
        set_message_fields(request, values if values is not None else {})
    except Exception as exc:  # noqa: B902 - any bad value is the user's: say which
        raise CommandError(f'Failed to populate field: {exc}') from None
    with CliNode(node_name=f'{NODE_NAME_PREFIX}_requester_{package}_{name}',
                 spin=False) as cli:
        client = cli.node.create_client(srv, args.service_name)
        if not client.service_is_ready():
            print('waiting for service to become available...')
            while cli.ok() and not client.wait_for_service(timeout_sec=1.0):
                _refuse_other_type(cli, cli.node.resolve_service_name(args.service_name),
                                   srv)
        while cli.ok():
            print(f'requester: making request: {request!r}\n')
            last = time.monotonic()
            future = client.call_async(request)
            while cli.ok() and not future.done():
                cli.executor.spin_once(timeout_sec=0.1)
            if not future.done():
                break
            if future.result() is None:
                raise CommandError(f'Exception while calling service: {future.exception()!r}')
            print(f'response:\n{future.result()!r}\n')
            if period is None:
                break
            time.sleep(max(0.0, last + period - time.monotonic()))
    return 0


def _refuse_other_type(cli: CliNode, name: str, srv) -> None:
    """Stop the wait for ``name`` when it is served with another type only (no hang)."""
    wanted = f'{srv.__module__.split(".")[0]}/srv/{srv.__name__}'
    served = set()      # the servers' types (the graph's own list has this client's too)
    for node, namespace in cli.node.get_node_names_and_namespaces():
        for found, types in cli.node.get_service_names_and_types_by_node(node, namespace):
            if found == name:
                served.update(types)
    if served and wanted not in served:
        raise CommandError(f'The service {name} is of type {", ".join(sorted(served))}, '
                           f'not {wanted}')


def register(commands) -> None:
    """Add ``service`` and its verbs to the command parsers."""
    p, verbs = add_command(commands, 'service')
    p.add_argument('--include-hidden-services', action='store_true',
                   help='Consider hidden services as well')
    add_list_verb(verbs, 'service', _list)
    v = verbs.add_parser('type', help="Output a service's type")
    add_node_arguments(v)
    v.add_argument('service_name', help='Name of the ROS service to get type '
                   "(e.g. '/talker/list_parameters')")
    v.set_defaults(func=_type)
    add_find_verb(verbs, 'service', 'rcl_interfaces/srv/ListParameters', _find)
    v = verbs.add_parser('call', help='Call a service')
    v.add_argument('service_name', help='Name of the ROS service to call to '
                   "(e.g. '/add_two_ints')")
    v.add_argument('service_type', help="Type of the ROS service (e.g. 'std_srvs/srv/Empty')")
    add_values_arguments(v, 'service request', "'{a: 1, b: 2}'")
    v.add_argument('-r', '--rate', metavar='N', type=float,
                   help='Repeat the call at a specific rate in Hz')
    v.set_defaults(func=call)
    add_refused_verbs(verbs, 'ros2 service', ('echo', 'info'),
                      ['list', 'type', 'find', 'call'])
