"""``ros2 topic list|info|type|find|echo|pub|hz``: the parser and the graph queries.

``list`` prints the topic names (``-t``: `` [type]``; ``-c``: the count; ``-v``: publishers
and subscribers per topic), ``info NAME`` prints ``Type:``, ``Publisher count:`` and
``Subscription count:`` (``-v``: every endpoint with its QoS, as rclpy formats it), as
ros2topic does. ``echo``, ``pub`` and ``hz`` are in :mod:`.topic_echo`,
:mod:`.topic_pub` and :mod:`.topic_hz`; ``bw`` and ``delay`` are not provided.
"""

from __future__ import annotations

import rclpy.qos

from .common import add_command, add_find_verb, add_list_verb, add_node_arguments, \
    add_refused_verbs, CliNode, CommandError, print_of_type, TARGET_WAIT_S


def _list(args) -> int:
    info = []
    with CliNode(args, discover=True) as cli:
        topics = cli.topics(args.include_hidden_topics)
        for name, types in topics:
            if args.verbose:
                info.append((name, types, cli.node.count_publishers(name),
                             cli.node.count_subscribers(name)))
            else:
                info.append((name, types, 0, 0))
    if args.count_topics:
        print(len(topics))
    elif topics:
        if args.verbose:
            for publisher in (True, False):
                text = ('Published' if publisher else 'Subscribed') + ' topics:\n'
                for name, types, pubs, subs in info:
                    n = pubs if publisher else subs
                    if n:
                        what = 'publisher' if publisher else 'subscriber'
                        text += f' * {name} [{", ".join(types)}] {n} {what}' \
                            f'{"s" if n > 1 else ""}\n'
                print(text)
        else:
            for name, types, _, _ in info:
                print(f'{name} [{", ".join(types)}]' if args.show_types else name)
    return 0


def _info(args) -> int:
    with CliNode(args) as cli:
        types = cli.topic_types(args.topic_name, wait=TARGET_WAIT_S)
        if types is None:
            raise CommandError(f"Unknown topic '{args.topic_name}'")
        cli.discover(cap_s=2.0)     # the endpoint counts, not only the first one found
        end = '\n\n' if args.verbose else '\n'
        print(f'Type: {types[0] if len(types) == 1 else types}', end=end)
        node = cli.node
        print(f'Publisher count: {node.count_publishers(args.topic_name)}', end=end)
        if args.verbose:
            for endpoint in node.get_publishers_info_by_topic(args.topic_name):
                print(endpoint, end=end)
        print(f'Subscription count: {node.count_subscribers(args.topic_name)}', end=end)
        if args.verbose:
            for endpoint in node.get_subscriptions_info_by_topic(args.topic_name):
                print(endpoint, end=end)
    return 0


def _type(args) -> int:
    with CliNode(args) as cli:
        types = cli.topic_types(args.topic_name, wait=TARGET_WAIT_S)
    if types is None:
        return 1
    for t in types:
        print(t)
    return 0


def _find(args) -> int:
    with CliNode(args, discover=True) as cli:
        topics = cli.topics(args.include_hidden_topics)
    return print_of_type(topics, args.topic_type, args.count_topics)


def add_qos_arguments(parser, verb: str, default_profile: str) -> None:
    """ros2topic's --qos-* options (for subscribing or publishing)."""
    Q = rclpy.qos
    parser.add_argument('--qos-profile', choices=Q.QoSPresetProfiles.short_keys(),
                        default=default_profile,
                        help=f'Quality of service preset profile to {verb} with '
                             f'(default: {default_profile})')
    parser.add_argument('--qos-depth', metavar='N', type=int,
                        help=f'Queue size setting to {verb} with (overrides depth value of '
                             '--qos-profile option)')
    parser.add_argument('--qos-history', choices=Q.QoSHistoryPolicy.short_keys(),
                        help=f'History of samples setting to {verb} with')
    parser.add_argument('--qos-reliability', choices=Q.QoSReliabilityPolicy.short_keys(),
                        help=f'Quality of service reliability setting to {verb} with '
                             '(default: compatible with the running endpoints)')
    parser.add_argument('--qos-durability', choices=Q.QoSDurabilityPolicy.short_keys(),
                        help=f'Quality of service durability setting to {verb} with '
                             '(default: compatible with the running endpoints)')
    parser.add_argument('--qos-liveliness', choices=Q.QoSLivelinessPolicy.short_keys(),
                        help=f'Quality of service liveliness setting to {verb} with')
    parser.add_argument('--qos-liveliness-lease-duration-seconds', type=float,
                        help=f'Quality of service liveliness lease duration setting to {verb} '
                             'with')


def qos_from_args(args, profile=None):
    """Return the preset profile of ``--qos-profile`` with the ``--qos-*`` overrides applied."""
    from rclpy.duration import Duration
    Q = rclpy.qos
    profile = profile or Q.QoSPresetProfiles.get_from_short_key(args.qos_profile)
    if args.qos_history:
        profile.history = Q.QoSHistoryPolicy.get_from_short_key(args.qos_history)
    if args.qos_durability:
        profile.durability = Q.QoSDurabilityPolicy.get_from_short_key(args.qos_durability)
    if args.qos_reliability:
        profile.reliability = Q.QoSReliabilityPolicy.get_from_short_key(args.qos_reliability)
    if args.qos_liveliness:
        profile.liveliness = Q.QoSLivelinessPolicy.get_from_short_key(args.qos_liveliness)
    lease = args.qos_liveliness_lease_duration_seconds
    if lease and lease >= 0:
        profile.liveliness_lease_duration = Duration(seconds=lease)
    if args.qos_depth and args.qos_depth >= 0:
        profile.depth = args.qos_depth
    elif profile.durability == Q.QoSDurabilityPolicy.TRANSIENT_LOCAL and profile.depth == 0:
        profile.depth = 1
    return profile


def qos_given(args) -> bool:
    """Tell whether any ``--qos-*`` override was given (then no adaptation to publishers)."""
    return any(getattr(args, k) is not None for k in (
        'qos_reliability', 'qos_durability', 'qos_depth', 'qos_history', 'qos_liveliness',
        'qos_liveliness_lease_duration_seconds'))


def register(commands) -> None:
    """Add ``topic`` and its verbs to the command parsers."""
    from . import topic_echo, topic_hz, topic_pub
    p, verbs = add_command(commands, 'topic')
    p.add_argument('--include-hidden-topics', action='store_true',
                   help='Consider hidden topics as well')
    v = add_list_verb(verbs, 'topic', _list)
    v.add_argument('-v', '--verbose', action='store_true',
                   help='List full details about each topic')
    v = verbs.add_parser('info', help='Print information about a topic')
    add_node_arguments(v)
    v.add_argument('topic_name', help="Name of the ROS topic to get info (e.g. '/chatter')")
    v.add_argument('--verbose', '-v', action='store_true',
                   help='Prints detailed information like the node name, node namespace, '
                        'topic type, topic type hash, GUID, and QoS Profile of the publishers '
                        'and subscribers to this topic')
    v.set_defaults(func=_info)
    v = verbs.add_parser('type', help="Print a topic's type")
    add_node_arguments(v)
    v.add_argument('topic_name', help="Name of the ROS topic to get type (e.g. '/chatter')")
    v.set_defaults(func=_type)
    add_find_verb(verbs, 'topic', 'std_msgs/msg/String', _find)
    topic_echo.register(verbs)
    topic_pub.register(verbs)
    topic_hz.register(verbs)
    add_refused_verbs(verbs, 'ros2 topic', ('bw', 'delay'),
                      ['list', 'info', 'type', 'find', 'echo', 'pub', 'hz'])
