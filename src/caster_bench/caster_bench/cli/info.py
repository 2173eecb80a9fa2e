"""`caster-bench info BAG`: what a bag holds, like `ros2 bag info`, and what is wrong with it.

Prints the files, size, duration, start and end, message count and, per topic, type,
count and serialization format. Every file is read whole with every CRC checked: counts
come from the data itself, and so do the Imu samples missing from the bag
(caster_bench.sample_loss, per simulator run: sequence numbers, the end against the run's
last /clock, "end unknown" for a recording that did not end cleanly); what the recorder
said about its losses is shown next to it. Damage is listed one line each (bad
magic, damaged chunks, a cut-off or unfinished file, an empty file, metadata.yaml missing,
unreadable or disagreeing with the files), with a hint to run `caster-bench recover` when
that would save a cleaner bag. ``--json`` prints the same as one object.
Exit code 0: no damage found; 3: the bag is damaged (what is readable is shown);
2: BAG is not a bag (missing, not MCAP, no .mcap files) or nothing in it is readable.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import sys

DAMAGED = 3


def register(subparsers) -> None:
    """Add ``caster-bench info`` to the sub-command parsers."""
    p = subparsers.add_parser(
        'info', help='topics, types, counts and duration of a bag (like ros2 bag info), '
        'and any damage', description=__doc__.split('\n\n', 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bag', metavar='BAG', help='bag directory (or one .mcap file)')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=info)


def _size(n: int) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if n < 1024 or unit == 'GiB':
            return f'{n:.1f} {unit}' if unit != 'B' else f'{n} B'
        n /= 1024.0
    return f'{n} B'


def _when(ns: int) -> str:
    try:
        t = _dt.datetime.fromtimestamp(ns / 1e9)
    except (OverflowError, OSError, ValueError):     # a log time no calendar holds
        return f'{ns} ns (not a date)'
    return f'{t:%b %d %Y %H:%M:%S}.{int(ns % 10**9):09d} ({ns / 1e9:.9f})'


IMU_TYPE = 'sensor_msgs/msg/Imu'
CLOCK_TOPIC = '/clock'


def describe(bag) -> dict:
    """Everything `info` prints, from an opened :class:`caster_bench.bag.reader.Bag`."""
    from .. import sample_loss
    from ..bag.payloads import CLOCK_TYPE, DECODE_ERRORS, Undecodable, check
    imu: dict[str, tuple[list, list, list]] = {}
    clock: tuple[list, list, list] = ([], [], [])
    undecodable = Undecodable()

    def collect(m, ch, sc):
        type_name = sc.name if sc is not None else ''
        try:
            check(type_name, m.data)
            if type_name == IMU_TYPE:
                seq, st, pub = imu.setdefault(ch.topic, ([], [], []))
            elif ch.topic == CLOCK_TOPIC and type_name == CLOCK_TYPE:
                seq, st, pub = clock
            else:
                return
            stamp = sample_loss.stamp_ns(m.data)
        except DECODE_ERRORS as exc:
            undecodable.add(ch.topic, type_name, exc)
            return
        seq.append(m.sequence)
        st.append(stamp)
        pub.append(m.publish_time)

    bag.scan(collect)
    clean, _ = bag.end_clean()
    # the bench's one definition: per simulator run, the end against each run's /clock
    losses = {t: sample_loss.count(*v, clocks=clock if clock[0] else None, end_clean=clean)
              for t, v in imu.items()}
    topics = bag.topics()
    start, end = bag.time_range()
    meta = bag.metadata or {}
    custom = meta.get('custom_data') if isinstance(meta.get('custom_data'), dict) else {}
    problems = bag.problems() + undecodable.problems()
    return {
        'bag': bag.path,
        'files': [os.path.basename(f) for f in bag.files],
        'size_bytes': sum(os.path.getsize(f) for f in bag.files),
        'storage_identifier': meta.get('storage_identifier', 'mcap'),
        'metadata_version': meta.get('version'),
        'ros_distro': meta.get('ros_distro'),
        'status': custom.get('caster_bench.status'),
        'start_ns': start, 'end_ns': end, 'duration_s': (end - start) / 1e9,
        'message_count': sum(t.count for t in topics.values()),
        'topics': [{'name': t.name, 'type': t.type, 'count': t.count,
                    'serialization_format': 'cdr'} for t in topics.values()],
        'damage': problems,
        'chunks': sum(h.chunks for h in bag.health.values()),
        'chunks_damaged': sum(h.chunks_bad for h in bag.health.values()),
        # recover saves what the files hold; it cannot make a message decode
        'recover_would_help': bool(bag.problems()) and not bag.unusable,
        'imu_loss': {t: loss.as_dict() for t, loss in losses.items()},
        'imu_loss_text': {t: loss.describe() for t, loss in losses.items()},
        'custom_data': custom,
    }


def info(args) -> int:
    """Run ``caster-bench info``; return the exit status."""
    from ..bag.reader import Bag, BagInputError
    try:
        bag = Bag(args.bag)
        d = describe(bag)
    except BagInputError as exc:
        print(f'caster-bench info: error: {exc}', file=sys.stderr, flush=True)
        return 2
    if bag.unusable:
        print(f'caster-bench info: error: {args.bag}: nothing readable ('
              + '; '.join(d['damage'][:3]) + ')', file=sys.stderr, flush=True)
        return 2
    code = DAMAGED if d['damage'] else 0
    if args.json:
        print(json.dumps(d, indent=2, sort_keys=False))
        return code
    width = max([len(t['name']) for t in d['topics']] + [10])
    lines = [
        f"Files:             {', '.join(d['files'])}",
        f"Bag size:          {_size(d['size_bytes'])}",
        f"Storage id:        {d['storage_identifier']}",
        f"ROS Distro:        {d['ros_distro'] or 'unknown'}",
        f"Duration:          {d['duration_s']:.9f}s",
    ]
    if d['message_count']:
        lines += [f"Start:             {_when(d['start_ns'])}",
                  f"End:               {_when(d['end_ns'])}"]
    lines.append(f"Messages:          {d['message_count']}")
    for i, t in enumerate(d['topics']):
        head = 'Topic information: ' if i == 0 else ' ' * 19
        lines.append(f"{head}Topic: {t['name']:<{width}} | Type: {t['type']} | "
                     f"Count: {t['count']} | Serialization Format: cdr")
    if d['status']:
        lines.append(f"Recording status:  {d['status']}")
    for topic, text in d['imu_loss_text'].items():
        lines.append(f'Imu in the bag:    {topic}: {text}')
    said = d['custom_data'].get('caster_bench.imu_loss')
    if said:
        lines.append(('Recovery counted:  ' if d['status'] == 'recovered'
                      else 'Recorder said:     ') + said)
    for p in d['damage']:
        lines.append(f'DAMAGE: {p}')
    if d['recover_would_help']:
        lines.append(f'Run `caster-bench recover {args.bag}` to save the readable part into '
                     'a new bag (this one stays as it is).')
    print('\n'.join(lines), flush=True)
    return code
