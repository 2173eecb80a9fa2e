"""``ros2 bag info|record`` on the project's own bag tools.

``info BAG`` reads the bag with the project's reader (every file, every CRC:
:func:`caster_bench.cli.info.describe`, the same facts ``caster-bench info`` prints) and
prints them in rosbag2's layout (``Files:``, ``Bag size:``, ..., ``Topic information:``,
``Service:``); a damaged bag gets its ``DAMAGE:`` lines on stderr and exit 3, a path that
is no bag one line and exit 2. ``record`` runs the project's recorder
(``caster_bench recorder_node``, :mod:`caster_bench.bag.recorder`) in this process's
place with rosbag2's options mapped onto its parameters: topics or ``-a``, ``-o``,
``-d``, ``-b``, ``-p``, ``--include-hidden-topics``, ``--node-name``, ``--use-sim-time``,
``--log-level``; the storage is MCAP. Ctrl-C (or SIGTERM) finishes the bag. rosbag2's
other options (services, regex filters, snapshots, QoS overrides, file compression) are
refused by name; ``play``, ``convert``, ``reindex``, ``burst`` and ``list`` are not
provided.
"""

from __future__ import annotations

import datetime as _dt
import os
import sys

from .common import add_command, add_refused_verbs, CommandError, not_provided, \
    refuse_options, unsigned_int

DAMAGED = 3
NOT_A_BAG = 2
INDENT = ' ' * 19
DEFAULT_NODE_NAME = 'rosbag2_recorder'


def _size(n: int) -> str:
    """Return a size as rosbag2 prints it (1024 steps, one decimal above bytes)."""
    units = ['B', 'KiB', 'MiB', 'GiB', 'TiB']
    value, i = float(n), 0
    while value >= 1024 and i < 4:
        value /= 1024
        i += 1
    return f'{value:.0f} {units[i]}' if i == 0 else f'{value:.1f} {units[i]}'


def _seconds(ns: int) -> str:
    return f'{ns // 10**9}.{ns % 10**9:09d}'


def _time_point(ns: int) -> str:
    t = _dt.datetime.fromtimestamp(ns // 10**9)
    return f'{t:%b} {t.day:2d} {t:%Y %H:%M:%S}.{ns % 10**9:09d} ({_seconds(ns)})'


def format_info(d: dict, only_topics: bool = False) -> str:
    """Return what rosbag2's ``ros2 bag info`` prints, from ``cli.info.describe``."""
    if only_topics:
        return '\n'.join(t['name'] for t in d['topics'])
    start, end = int(d['start_ns'] or 0), int(d['end_ns'] or 0)
    files = d['files'] or ['']
    lines = ['', 'Files:             ' + files[0]] + [INDENT + f for f in files[1:]]
    lines += [f"Bag size:          {_size(d['size_bytes'])}",
              f"Storage id:        {d['storage_identifier']}",
              f"ROS Distro:        {d['ros_distro'] or 'unknown'}",
              f'Duration:          {_seconds(end - start)}s',
              f'Start:             {_time_point(start)}',
              f'End:               {_time_point(end)}',
              f"Messages:          {d['message_count']}"]
    topics = [f"Topic: {t['name']} | Type: {t['type']} | Count: {t['count']} | "
              f"Serialization Format: {t['serialization_format']}" for t in d['topics']]
    lines.append('Topic information: ' + (topics[0] if topics else ''))
    lines += [INDENT + t for t in topics[1:]]
    lines += ['Service:           0', 'Service information: ']
    return '\n'.join(lines)


def _info(args) -> int:
    from ..bag.reader import Bag, BagInputError
    from ..cli.info import describe
    if args.storage not in (None, 'mcap'):
        raise not_provided(f'ros2 bag info --storage {args.storage}', ['mcap'])
    if args.verbose:
        raise not_provided('ros2 bag info --verbose (service events)')
    try:
        bag = Bag(args.bag_path)
        d = describe(bag)
    except BagInputError as exc:
        print(f'ros2 bag info: error: {exc}', file=sys.stderr)
        return NOT_A_BAG
    if bag.unusable:
        print(f'ros2 bag info: error: {args.bag_path}: nothing readable ('
              + '; '.join(d['damage'][:3]) + ')', file=sys.stderr)
        return NOT_A_BAG
    print(format_info(d, args.topic_name))
    for problem in d['damage']:
        print(f'DAMAGE: {problem}', file=sys.stderr)
    if d['recover_would_help']:
        print(f'Run `caster-bench recover {args.bag_path}` to save the readable part into a '
              'new bag (this one stays as it is).', file=sys.stderr)
    return DAMAGED if d['damage'] else 0


def _absolute(topic: str) -> str:
    return topic if topic.startswith('/') else '/' + topic


def recorder_command(args) -> list[str]:
    """Return the recorder_node command line for ``ros2 bag record`` arguments (CommandError)."""
    from .run import executable_path
    topics = list(args.topics_positional or []) + list(args.topics or [])
    if not (args.all or args.all_topics or topics):
        raise CommandError('[ERROR] [ros2bag]: Need to specify at least one option out of '
                           '--all, --all-topics, --topics')
    if args.storage not in (None, 'mcap'):
        raise not_provided(f'ros2 bag record --storage {args.storage}', ['mcap'])
    if args.compression_mode not in (None, 'none'):
        raise not_provided('ros2 bag record --compression-mode '
                           f'{args.compression_mode} (MCAP chunks are zstd-compressed)')
    if args.all or args.all_topics:
        topics = []
    if args.output:
        out = os.path.abspath(args.output)
        if os.path.exists(out):
            raise CommandError(f"[ERROR] [ros2bag]: Output folder '{args.output}' already "
                               'exists.')
        output_dir, bag_name = os.path.dirname(out), os.path.basename(out)
    else:
        output_dir, bag_name = '.', ''
    params = {'output_dir': output_dir, 'bag_name': bag_name,
              'max_bag_duration': float(args.max_bag_duration),
              'max_bag_size': int(args.max_bag_size),
              'discovery_period': args.polling_interval / 1000.0,
              'include_hidden_topics': args.include_hidden_topics,
              'use_sim_time': args.use_sim_time}
    cmd = [executable_path('caster_bench', 'recorder_node'), '--ros-args',
           '-r', f'__node:={args.node_name}']
    from ..bench.definition import format_value
    for key, value in params.items():
        cmd += ['-p', f'{key}:={format_value(value)}']
    if topics:
        cmd += ['-p', 'topics:=[' + ','.join(f"'{_absolute(t)}'" for t in topics) + ']']
    if args.log_level:
        cmd += ['--log-level', args.log_level]
    return cmd


def _record(args) -> int:
    cmd = recorder_command(args)
    os.execv(cmd[0], cmd)
    return 1   # not reached


def register(commands) -> None:
    """Add ``bag`` and its verbs to the command parsers."""
    _, verbs = add_command(commands, 'bag', 'Various rosbag related sub-commands')
    v = verbs.add_parser('info', help='Print information about a bag to the screen')
    v.add_argument('bag_path', help='Bag to open')
    v.add_argument('-s', '--storage', help='Storage implementation of bag (only mcap here)')
    v.add_argument('-t', '--topic-name', action='store_true', help='Only display topic names.')
    v.add_argument('-v', '--verbose', action='store_true',
                   help='Display request/response information for services (not provided)')
    v.set_defaults(func=_info)

    v = verbs.add_parser('record', help='Record ROS data to a bag')
    v.add_argument('topics_positional', nargs='*', default=[], metavar='topics',
                   help='List of topics to record.')
    v.add_argument('--topics', nargs='+', default=[], metavar='Topic',
                   help='Space-delimited list of topics to record.')
    v.add_argument('-a', '--all', action='store_true', help='Record all topics (Exclude '
                   'hidden topics).')
    v.add_argument('--all-topics', action='store_true', help='Record all topics (Exclude '
                   'hidden topics).')
    v.add_argument('-o', '--output', help='Destination of the bagfile to create, defaults to '
                   'a timestamped folder in the current directory.')
    v.add_argument('-s', '--storage', help="Storage identifier to be used (only 'mcap' here)")
    v.add_argument('-d', '--max-bag-duration', type=unsigned_int, default=0,
                   help='Maximum duration in seconds before the bagfile will be split.')
    v.add_argument('-b', '--max-bag-size', type=unsigned_int, default=0,
                   help='Maximum size in bytes before the bagfile will be split.')
    v.add_argument('-p', '--polling-interval', type=unsigned_int, default=100,
                   help='Time in ms to wait between querying available topics for recording.')
    v.add_argument('--include-hidden-topics', action='store_true',
                   help='Discover and record hidden topics as well.')
    v.add_argument('--node-name', default=DEFAULT_NODE_NAME,
                   help='Specify the recorder node name. Default is %(default)s.')
    v.add_argument('--use-sim-time', action='store_true',
                   help='Use simulation time (subscribe /clock)')
    v.add_argument('--log-level', help='Logging level.')
    v.add_argument('--compression-mode', help="Only 'none' here (chunks are zstd-compressed)")
    v.add_argument('--disable-keyboard-controls', action='store_true',
                   help='There are no keyboard controls here: always the case')
    refuse_options(v, *[((name,), '?') for name in (
        '--services', '--all-services', '--topic-types', '--regex', '-e', '--exclude-regex',
        '--exclude-topic-types', '--exclude-topics', '--exclude-services',
        '--include-unpublished-topics', '--no-discovery', '--ignore-leaf-topics',
        '--qos-profile-overrides-path', '-f', '--serialization-format', '--max-cache-size',
        '--start-paused', '--custom-data', '--snapshot-mode', '--compression-queue-size',
        '--compression-threads', '--compression-threads-priority', '--compression-format',
        '--storage-config-file', '--storage-preset-profile')])
    v.set_defaults(func=_record)
    add_refused_verbs(verbs, 'ros2 bag', ('play', 'convert', 'reindex', 'burst', 'list'),
                      ['info', 'record'])
