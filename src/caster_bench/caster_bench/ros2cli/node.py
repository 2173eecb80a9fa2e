"""``ros2 node list|info``: the nodes of the graph, and one node's endpoints.

Output as ros2node prints it: ``list`` the sorted full names (``-a`` hidden ones too,
``-c`` only their number); ``info NAME`` the name, then ``  Subscribers:``,
``  Publishers:``, ``  Service Servers:``, ``  Service Clients:``, ``  Action Servers:``,
``  Action Clients:``, each followed by ``    /name: type`` lines (an empty line when
there are none). An unknown node: ``Unable to find node '/x'``, exit 1.
"""

from __future__ import annotations

import sys

from .common import add_command, add_node_arguments, CliNode, CommandError, is_hidden_name, \
    split_node_name, TARGET_WAIT_S


def _list(args) -> int:
    with CliNode(args, discover=True) as cli:
        names = cli.node_names(include_hidden=args.all)
    if args.count_nodes:
        print(len(names))
    elif names:
        names = sorted(names)
        if len(set(names)) < len(names):
            print('WARNING: Be aware that there are nodes in the graph that share an exact '
                  'name, which can have unintended side effects.', file=sys.stderr)
        print(*names, sep='\n')
    return 0


def _print_endpoints(title: str, names_and_types, include_hidden: bool) -> None:
    print(f'  {title}:')
    print(*[f'    {n}: {", ".join(t)}' for n, t in names_and_types
            if include_hidden or not is_hidden_name(n)], sep='\n')


def _info(args) -> int:
    import rclpy.action
    with CliNode(args) as cli:
        target = args.node_name
        cli.wait_for(lambda: target in cli.node_names(args.include_hidden), TARGET_WAIT_S)
        count = cli.node_names(args.include_hidden).count(target)
        if count == 0:
            raise CommandError(f"Unable to find node '{target}'")
        if count > 1:
            print(f'There are {count} nodes in the graph with the exact name "{target}". '
                  'You are seeing information about only one of them.', file=sys.stderr)
        name, namespace = split_node_name(target)
        node = cli.node
        print(target)
        hidden = args.include_hidden
        _print_endpoints('Subscribers',
                         node.get_subscriber_names_and_types_by_node(name, namespace), hidden)
        _print_endpoints('Publishers',
                         node.get_publisher_names_and_types_by_node(name, namespace), hidden)
        _print_endpoints('Service Servers',
                         node.get_service_names_and_types_by_node(name, namespace), hidden)
        _print_endpoints('Service Clients',
                         node.get_client_names_and_types_by_node(name, namespace), hidden)
        _print_endpoints('Action Servers', rclpy.action.get_action_server_names_and_types_by_node(
            node, name, namespace), hidden)
        _print_endpoints('Action Clients', rclpy.action.get_action_client_names_and_types_by_node(
            node, name, namespace), hidden)
    return 0


def register(commands) -> None:
    """Add ``node`` and its verbs to the command parsers."""
    _, verbs = add_command(commands, 'node')
    v = verbs.add_parser('list', help='Output a list of available nodes',
                         description='Output a list of available nodes')
    add_node_arguments(v)
    v.add_argument('-a', '--all', action='store_true', help='Display all nodes even hidden ones')
    v.add_argument('-c', '--count-nodes', action='store_true',
                   help='Only display the number of nodes discovered')
    v.set_defaults(func=_list)
    v = verbs.add_parser('info', help='Output information about a node',
                         description='Output information about a node')
    add_node_arguments(v)
    v.add_argument('node_name', help='Fully qualified node name to request information')
    v.add_argument('--include-hidden', action='store_true',
                   help='Display hidden topics, services, and actions as well')
    v.set_defaults(func=_info)
