"""``ros2 topic pub TOPIC TYPE [VALUES]``: publish a message from YAML values.

As ros2topic: VALUES is a YAML mapping of the message's fields (``'{data: 2.5}'``,
``--stdin`` reads it), ``header: auto`` and ``stamp: now`` are stamped at each
publication; ``-r/--rate`` Hz (default 1) until Ctrl-C, ``-1/--once`` or ``-t/--times N``
(those wait for a matching subscription first, ``-w`` sets how many,
``--max-wait-time-secs`` how long); it prints ``publisher: beginning loop`` and
``publishing #N: <message>`` (every ``-p N``-th).
"""

from __future__ import annotations

import sys
import time

import yaml

from .common import add_node_arguments, add_values_arguments, CliNode, CommandError, get_message, \
    nonnegative_int, positive_float
from .convert import set_message_fields
from .topic import add_qos_arguments, qos_from_args

WAIT_PERIOD_S = 0.1


def load_values(text: str | bytes, what: str = 'value'):
    """Parse the YAML values of a message; CommandError naming the error if malformed."""
    try:
        values = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        line = str(exc).replace('\n', ' ')
        raise CommandError(f'The passed {what} is not valid YAML: {line}') from None
    return values


def pub(args) -> int:
    """Publish until done (see the module docstring)."""
    qos = qos_from_args(args)
    times = 1 if args.once else args.times
    values = sys.stdin.read() if args.stdin else args.values
    wait_subs = args.wait_matching_subscriptions
    if wait_subs is None:
        wait_subs = int(times != 0)
    try:
        cls = get_message(args.message_type)
    except ValueError:
        raise CommandError('The passed message type is invalid') from None
    mapping = load_values(values)
    if mapping is None:
        mapping = {}
    if not isinstance(mapping, dict):
        raise CommandError('The passed value needs to be a dictionary in YAML format')
    _fill(cls(), mapping)       # bad values are refused before any node exists
    if wait_subs == 0 and args.max_wait_time_secs is not None:
        raise CommandError('--max-wait-time-secs option is only effective with '
                           '--wait-matching-subscriptions, --once or --times')
    with CliNode(args, node_name=args.node_name, spin=True) as cli:
        publisher = cli.node.create_publisher(cls, args.topic_name, qos)
        waited, since_log = 0.0, 0
        while publisher.get_subscription_count() < wait_subs and cli.ok():
            if not since_log:
                print(f'Waiting for at least {wait_subs} matching subscription(s)...')
            if args.max_wait_time_secs is not None and args.max_wait_time_secs <= waited:
                raise CommandError(f'Timed out waiting for subscribers: Expected {wait_subs} '
                                   f'subcribers but only got '
                                   f'{publisher.get_subscription_count()} subscribers')
            since_log = (since_log + 1) % 10
            time.sleep(WAIT_PERIOD_S)
            waited += WAIT_PERIOD_S
        msg = cls()
        stamps = _fill(msg, mapping)
        print('publisher: beginning loop')
        count = 0

        def publish():
            nonlocal count
            now = cli.node.get_clock().now().to_msg()
            for setter in stamps:
                setter(now)
            count += 1
            if args.print and count % args.print == 0:
                print(f'publishing #{count}: {msg!r}\n')
            publisher.publish(msg)

        publish()
        if times != 1:
            timer = cli.node.create_timer(1.0 / args.rate, publish)
            while cli.ok() and (times == 0 or count < times):
                cli.executor.spin_once(timeout_sec=0.1)
            cli.node.destroy_timer(timer)
        time.sleep(args.keep_alive)   # let the last message reach the wire
    return 0


def _fill(msg, mapping: dict) -> list:
    try:
        return set_message_fields(msg, mapping, expand_header_auto=True, expand_time_now=True)
    except Exception as exc:  # noqa: B902 - any bad value is the user's: say which
        raise CommandError(f'Failed to populate field: {exc}') from None


def register(verbs) -> None:
    """Add ``pub`` to the topic verbs."""
    v = verbs.add_parser('pub', help='Publish a message to a topic')
    v.add_argument('topic_name', help="Name of the ROS topic to publish to (e.g. '/chatter')")
    v.add_argument('message_type', help="Type of the ROS message (e.g. 'std_msgs/String')")
    add_values_arguments(v, 'message', "'data: 2.5'")
    v.add_argument('-r', '--rate', metavar='N', type=positive_float, default=1.0,
                   help='Publishing rate in Hz (default: 1)')
    v.add_argument('-p', '--print', metavar='N', type=int, default=1,
                   help='Only print every N-th published message (default: 1)')
    group = v.add_mutually_exclusive_group()
    group.add_argument('-1', '--once', action='store_true', help='Publish one message and exit')
    group.add_argument('-t', '--times', type=nonnegative_int, default=0,
                       help='Publish this number of times and then exit')
    v.add_argument('-w', '--wait-matching-subscriptions', type=nonnegative_int, default=None,
                   help='Wait until finding the specified number of matching subscriptions. '
                        'Defaults to 1 when using "-1"/"--once"/"--times", otherwise 0.')
    v.add_argument('--max-wait-time-secs', type=positive_float, default=None,
                   help='The longest wait for those subscriptions (default: no limit)')
    v.add_argument('--keep-alive', metavar='N', type=positive_float, default=0.1,
                   help='Keep publishing node alive for N seconds after the last msg '
                        '(default: 0.1)')
    v.add_argument('-n', '--node-name', help='Name of the created publishing node')
    add_qos_arguments(v, 'publish', 'default')
    add_node_arguments(v, daemon=False)
    v.set_defaults(func=pub)
