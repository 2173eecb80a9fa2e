"""`caster-bench recover BAG`: save what is readable of a damaged or unfinished bag.

BAG is only read, never changed. Every .mcap file of the directory (any names: renamed
or copied bags work) is read past a bad magic, around damaged chunks (their CRC fails:
they are skipped, the others kept) and up to a cut-off end; the readable messages go to
a new bag, BAG.recovered/ next to BAG (or -o OUT), which must not exist nor lie inside BAG
(symbolic links followed). Files without damage are copied as they are. metadata.yaml is
rebuilt from the data (missing or unreadable ones too), keeping the recorder's loss counts
when the old one is readable. Prints per file what was saved and skipped, and per topic the
messages saved. An interrupted recover (Ctrl-C, SIGTERM) leaves nothing behind.
Exit code 0; 2 when BAG is not a bag directory, holds nothing readable, or OUT exists or
lies inside BAG; 1 when the new bag cannot be written (a full disk).
"""

from __future__ import annotations

import argparse
import os
import sys

from ..outputs import check_path
from ._common import argument_type


def register(subparsers) -> None:
    """Add ``caster-bench recover`` to the sub-command parsers."""
    p = subparsers.add_parser(
        'recover', help='save the readable part of a damaged or unfinished bag into a new '
        'bag (BAG.recovered/)', description=__doc__.split('\n\n', 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bag', metavar='BAG', help='bag directory (only read)')
    p.add_argument('-o', '--output', metavar='OUT', default=None,
                   type=argument_type(lambda text: str(check_path(text, '-o'))),
                   help='the new bag directory (default: BAG.recovered next to BAG); '
                   'must not exist')
    p.set_defaults(func=recover)


def _say(text: str) -> None:
    print(text, flush=True)


def recover(args) -> int:
    """Run ``caster-bench recover``; return the exit status."""
    from ..bag.reader import BagInputError
    from ..bag.recover import recover as _recover
    try:
        report = _recover(args.bag, args.output)
    except BagInputError as exc:
        print(f'caster-bench recover: error: {exc}', file=sys.stderr, flush=True)
        return 2
    except OSError as exc:
        where = f'{exc.filename}: ' if exc.filename else ''
        print(f'caster-bench recover: error: {where}{exc.strerror} (nothing was written; '
              f'{args.bag} is unchanged)', file=sys.stderr, flush=True)
        return 1
    for h in report.unreadable:
        _say(f'nothing readable in {h.path}: {h.summary()}')
    for f in report.files:
        h = f.health
        notes = f.undecodable.problems()
        if f.copied:
            _say(f'copied    {os.path.basename(f.source)} -> {f.path}: {f.messages} messages '
                 + ('(no damage in the file)' if notes else '(no damage found)'))
            for n in notes:
                _say(f'  kept as they are: {n}')
            continue
        _say(f'recovered {os.path.basename(f.source)} -> {f.path}: {f.messages} messages; '
             f'{h.chunks_bad} of {h.chunks} chunks skipped as damaged, '
             f'{h.skipped_bytes} bytes skipped')
        for d in h.damage:
            _say(f'  {d}')
        for n in notes:
            _say(f'  kept as they are: {n}')
    for topic, n in sorted(report.per_topic().items()):
        _say(f'  {topic}: {n} messages saved')
    _say(report.metadata_note)
    _say(f'bag {report.bag_dir}: {report.messages} messages in {len(report.files)} file(s), '
         f'{report.bytes_written} bytes; {args.bag} is unchanged')
    return 0
