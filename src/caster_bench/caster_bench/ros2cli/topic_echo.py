"""``ros2 topic echo TOPIC [TYPE]``: every message as YAML (or CSV), ``---`` after each.

As ros2topic: the QoS is the ``sensor_data`` preset made compatible with the publishers
(reliable if all of them are, transient local if all of them are; ``--qos-*`` overrides);
without TYPE the topic's type comes from the graph ("Could not determine the type for the
passed topic" if it is not published); ``--field a.b`` prints one field (a field that is
not a message is printed as Python prints it, then ``---``); ``--once`` exits after the
first message, ``--timeout`` after N seconds; ``--filter EXPR`` prints only messages for
which the Python expression on ``m`` is true; lost messages are reported unless
``--no-lost-messages``.
"""

from __future__ import annotations

from rclpy.qos import QoSDurabilityPolicy, QoSPresetProfiles, QoSReliabilityPolicy
import yaml

from .common import add_node_arguments, CliNode, CommandError, get_message, positive_float, \
    TARGET_WAIT_S, unsigned_int
from .convert import is_message, message_to_csv, message_to_yaml
from .topic import add_qos_arguments, qos_from_args, qos_given

DEFAULT_TRUNCATE_LENGTH = 128


def choose_qos(cli: CliNode, args):
    """Return the subscription QoS: as given, else the preset matched to the publishers."""
    if qos_given(args):
        return qos_from_args(args)
    profile = QoSPresetProfiles.get_from_short_key(args.qos_profile)
    # a topic can be discovered through a subscriber first: match its publishers' QoS
    cli.wait_for(lambda: cli.node.count_publishers(args.topic_name) > 0, TARGET_WAIT_S)
    publishers = cli.node.get_publishers_info_by_topic(args.topic_name)
    if not publishers:
        return profile
    for policy, value, fallback in (
            ('reliability', QoSReliabilityPolicy.RELIABLE, QoSReliabilityPolicy.BEST_EFFORT),
            ('durability', QoSDurabilityPolicy.TRANSIENT_LOCAL, QoSDurabilityPolicy.VOLATILE)):
        offering = sum(getattr(p.qos_profile, policy) == value for p in publishers)
        if offering == len(publishers):
            setattr(profile, policy, value)
            continue
        if offering:
            print(f'Some, but not all, publishers are offering QoS{type(value).__name__}.'
                  f'{value.name}. Falling back to QoS{type(fallback).__name__}.'
                  f'{fallback.name} as it will connect to all publishers')
        setattr(profile, policy, fallback)
    return profile


def message_class(cli: CliNode, topic: str, given: str | None, verb: str = 'echo'):
    """Return the message class of ``topic``: the given TYPE, else the type in the graph."""
    if given is not None:
        try:
            return get_message(given)
        except ValueError:
            raise CommandError('The passed message type is invalid') from None
    types = cli.topic_types(topic, wait=TARGET_WAIT_S)
    if types is None:
        print(f'WARNING: topic [{topic}] does not appear to be published yet')
        raise CommandError('Could not determine the type for the passed topic')
    if len(types) > 1:
        raise CommandError(f"Cannot {verb} topic '{topic}', as it contains more than one type: "
                           f"[{', '.join(types)}]")
    try:
        return get_message(types[0])
    except ValueError:
        raise CommandError(f"The message type '{types[0]}' is invalid") from None


class _Printer:
    """Formats and prints each message the way ros2 topic echo does."""

    def __init__(self, args):
        self.field = None
        if args.field is not None:
            self.field = [f for f in args.field.split('.') if f]
            if not self.field:
                raise CommandError(f"Invalid field value '{args.field}'")
        self.truncate = None if args.full_length else args.truncate_length
        self.args = args
        self.filter = None
        if args.filter_expr:
            code = compile(args.filter_expr, '<--filter>', 'eval')
            self.filter = lambda m: eval(code, {}, {'m': m})
        self.done = False

    def __call__(self, msg, info) -> None:
        value = msg
        for name in self.field or ():
            try:
                value = getattr(value, name)
            except AttributeError as exc:
                raise CommandError(f"Invalid field '{'.'.join(self.field)}': {exc}") from None
        if self.filter is not None and not self.filter(value):
            return
        if self.args.once:
            self.done = True
        a = self.args
        if not is_message(value):
            if a.include_message_info:
                print('---Got new message, message info:---')
                print(info)
                print('---Message data:---')
            print(value, end='\n---\n')
        elif a.csv:
            text = message_to_csv(value, truncate_length=self.truncate, no_arr=a.no_arr,
                                  no_str=a.no_str)
            if a.include_message_info:
                text = f'{",".join(str(x) for x in info.values())},{text}'
            print(text)
        else:
            if a.include_message_info:
                print(yaml.dump(dict(info)), end='---\n')
            print(message_to_yaml(value, truncate_length=self.truncate, no_arr=a.no_arr,
                                  no_str=a.no_str, flow_style=a.flow_style), end='---\n')


def _lost(status) -> None:
    print('A message was lost!!!\n\ttotal count change:'
          f'{status.total_count_change}\n\ttotal count: {status.total_count}', end='---\n')


def echo(args) -> int:
    """Subscribe and print until Ctrl-C, ``--once`` or ``--timeout``."""
    import time
    from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError
    printer = _Printer(args)
    with CliNode(args) as cli:
        cls = message_class(cli, args.topic_name, args.message_type)
        qos = choose_qos(cli, args)
        events = None if args.no_lost_messages else \
            SubscriptionEventCallbacks(message_lost=_lost)
        try:
            cli.node.create_subscription(cls, args.topic_name, printer, qos,
                                         event_callbacks=events, raw=args.raw)
        except UnsupportedEventTypeError:
            cli.node.create_subscription(cls, args.topic_name, printer, qos, raw=args.raw)
        deadline = None if args.timeout is None else time.monotonic() + args.timeout
        while cli.ok() and not printer.done:
            if deadline is not None and time.monotonic() >= deadline:
                break
            cli.executor.spin_once(timeout_sec=0.1)
    return 0


def register(verbs) -> None:
    """Add ``echo`` to the topic verbs."""
    v = verbs.add_parser('echo', help='Output messages from a topic')
    add_node_arguments(v)
    v.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    v.add_argument('message_type', nargs='?',
                   help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    add_qos_arguments(v, 'subscribe', 'sensor_data')
    v.add_argument('--csv', action='store_true',
                   help='Output all recursive fields separated by commas (e.g. for plotting)')
    v.add_argument('--field', type=str, default=None,
                   help="Echo a selected field of a message. Use '.' to select sub-fields "
                        "(e.g. 'linear_acceleration.y')")
    v.add_argument('--full-length', '-f', action='store_true',
                   help='Output all elements for arrays, bytes, and string with a length > '
                        "'--truncate-length'")
    v.add_argument('--truncate-length', '-l', type=unsigned_int,
                   default=DEFAULT_TRUNCATE_LENGTH,
                   help='The length to truncate arrays, bytes, and string to (default: '
                        f'{DEFAULT_TRUNCATE_LENGTH})')
    v.add_argument('--no-arr', action='store_true', help="Don't print array fields of messages")
    v.add_argument('--no-str', action='store_true',
                   help="Don't print string fields of messages")
    v.add_argument('--flow-style', action='store_true',
                   help='Print collections in the flow style (not available with csv format)')
    v.add_argument('--no-lost-messages', action='store_true',
                   help="Don't report when a message is lost")
    v.add_argument('--raw', action='store_true', help='Echo the raw binary representation')
    v.add_argument('--filter', dest='filter_expr',
                   help='Python expression to filter messages that are printed (on m, the '
                        'message)')
    v.add_argument('--once', action='store_true',
                   help='Print the first message received and then exit.')
    v.add_argument('--timeout', metavar='N', type=positive_float, default=None,
                   help='Set a timeout in seconds for waiting')
    v.add_argument('--include-message-info', '-i', action='store_true',
                   help='Shows the associated message info.')
    v.set_defaults(func=echo)
