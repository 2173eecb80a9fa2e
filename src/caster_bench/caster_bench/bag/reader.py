"""Reading rosbag2 MCAP bags, finished, unfinished or damaged.

Every file is read with the damage-tolerant scanner (:mod:`.scan`): all CRCs checked,
damaged chunks skipped, the rest kept, whatever the magic or the end of the file looks
like. :attr:`Bag.health` holds what each file's scan found and :meth:`Bag.problems`
lists, one line each, everything wrong with the bag (its files and its metadata.yaml).

A bag is a directory with ``.mcap`` files (any names: a renamed or copied bag is still a
bag; the order is that of metadata.yaml where it lists them, else by the number at the
end of the name) or one ``.mcap`` file. Input that is no bag at all raises
:class:`BagInputError` with a one-line reason.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from typing import Iterable, Iterator

from mcap.records import Message

from . import metadata as md
from .scan import MAGIC, FileHealth, Scanner
from .writer import STATUS_KEY

END_CLEAN_KEY = 'caster_bench.end_clean'   # recover: whether the source ended cleanly


class BagInputError(ValueError):
    """The path is not a bag (missing, not MCAP, no .mcap files): a one-line reason."""


@dataclass(frozen=True)
class BagMessage:
    """One message read from a bag: topic, type, times, sequence and CDR bytes."""

    topic: str
    type: str
    log_time: int        # ns, receive time
    publish_time: int    # ns, send time
    sequence: int
    data: bytes          # CDR


@dataclass
class TopicSummary:
    """One topic of a bag: name, type, message count and QoS."""

    name: str
    type: str
    count: int = 0
    qos: str = ''
    type_hash: str = ''


def _natural(name: str):
    m = re.search(r'(\d+)\.mcap$', name)
    return (int(m.group(1)) if m else -1, name)


def mcap_files(bag_dir: str, listed: Iterable[str] = ()) -> list[str]:
    """List every ``.mcap`` file of ``bag_dir``.

    Those ``listed`` (metadata.yaml) first, in that order, then the others by the number at
    the end of their name.
    """
    present = sorted((e for e in os.listdir(bag_dir) if e.endswith('.mcap')
                      and os.path.isfile(os.path.join(bag_dir, e))), key=_natural)
    first = [r for r in listed if r in present]
    return [os.path.join(bag_dir, e) for e in first + [e for e in present if e not in first]]


def _is_mcap(path: str) -> bool:
    try:
        with open(path, 'rb') as f:
            return f.read(8) == MAGIC
    except OSError:
        return False


class Bag:
    """A bag directory (or one ``.mcap`` file) opened for reading."""

    def __init__(self, path: str):
        self.path = os.path.abspath(path)
        self.metadata: dict | None = None
        self.metadata_error: str | None = None
        self.health: dict[str, FileHealth] = {}
        self._topics: dict[str, TopicSummary] | None = None
        self._range = (0, 0)
        if os.path.isdir(self.path):
            self.dir = self.path
            meta_path = os.path.join(self.path, md.METADATA_FILE)
            if os.path.exists(meta_path):
                try:
                    self.metadata = md.read(self.path)
                except md.MetadataError as exc:
                    self.metadata_error = str(exc)
            else:
                self.metadata_error = f'no {md.METADATA_FILE}'
            listed = (self.metadata or {}).get('relative_file_paths')
            listed = listed if isinstance(listed, list) else []
            self.files = mcap_files(self.path, [r for r in listed if isinstance(r, str)])
            if not self.files:
                why = f' ({self.metadata_error})' if self.metadata_error and \
                    self.metadata_error != f'no {md.METADATA_FILE}' else ''
                raise BagInputError(f'{path}: no .mcap files in this directory, not a bag'
                                    + why)
        elif os.path.isfile(self.path):
            if not (self.path.endswith('.mcap') or _is_mcap(self.path)):
                raise BagInputError(f'{path}: not an MCAP file (no .mcap name, no MCAP magic) '
                                    'and not a bag directory')
            self.dir = os.path.dirname(self.path)
            self.files = [self.path]
        elif os.path.exists(self.path):
            raise BagInputError(f'{path}: not a bag directory or .mcap file')
        else:
            raise BagInputError(f'{path}: no such bag directory or file')

    # -- messages ------------------------------------------------------------------------
    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Every readable message, file by file, in file order (receive order per topic)."""
        wanted = set(topics) if topics is not None else None
        for path in self.files:
            for rec, ch, sc in self._file_records(path):
                if isinstance(rec, Message) and (wanted is None or ch.topic in wanted):
                    yield BagMessage(ch.topic, sc.name if sc else '', rec.log_time,
                                     rec.publish_time, rec.sequence, rec.data)

    def _file_records(self, path: str):
        s = Scanner(path)
        for rec in s.records():
            if isinstance(rec, Message):
                ch = s.channels[rec.channel_id]
                yield rec, ch, s.schemas.get(ch.schema_id)
            else:
                yield rec, None, None
        self.health[path] = s.health

    # -- summary -------------------------------------------------------------------------
    def scan(self, on_message=None) -> 'Bag':
        """Read every file once: per-topic counts, time range, health (cached).

        ``on_message(message, channel, schema)`` sees every readable message on the way
        (only on the first, reading call).
        """
        if self._topics is not None:
            return self
        topics: dict[str, TopicSummary] = {}
        start = end = None
        for path in self.files:
            for rec, ch, sc in self._file_records(path):
                if not isinstance(rec, Message):
                    continue
                if on_message is not None:
                    on_message(rec, ch, sc)
                t = topics.get(ch.topic)
                if t is None:
                    t = topics[ch.topic] = TopicSummary(
                        ch.topic, sc.name if sc else '',
                        0, ch.metadata.get('offered_qos_profiles', ''),
                        ch.metadata.get('topic_type_hash', ''))
                t.count += 1
                lt = rec.log_time
                start = lt if start is None or lt < start else start
                end = lt if end is None or lt > end else end
        self._topics = topics
        self._range = (start or 0, end or 0)
        return self

    def topics(self) -> dict[str, TopicSummary]:
        """Per topic: type, message count (from the files themselves), QoS, type hash."""
        return self.scan()._topics

    def time_range(self) -> tuple[int, int]:
        """Return the first and last log time [ns] of the messages."""
        return self.scan()._range

    @property
    def message_count(self) -> int:
        """Count the messages of all topics."""
        return sum(t.count for t in self.topics().values())

    @property
    def unusable(self) -> bool:
        """No file holds a readable MCAP structure (empty, garbage)."""
        self.scan()
        return all(h.messages == 0 and h.damaged for h in self.health.values())

    def end_clean(self) -> tuple[bool, str]:
        """Tell whether the recording ended cleanly (its last samples provably all there).

        Our recorder says so in ``metadata.yaml`` (status ``finished``, or ``recovered``
        with the source's verdict); a bag of another recorder must have every file
        finished. An unfinished file (cut off, killed) leaves the end open; damage inside
        does not (the sequence numbers show what it took).
        """
        self.scan()
        custom = (self.metadata or {}).get('custom_data')
        custom = custom if isinstance(custom, dict) else {}
        status = custom.get(STATUS_KEY)
        unfinished = [os.path.basename(p) for p, h in self.health.items() if not h.finished]
        if unfinished:
            return False, f'{unfinished[0]} is unfinished'
        if status == 'recovered':
            ok = custom.get(END_CLEAN_KEY) == 'true'
            return ok, 'recovered from a bag that ' + ('ended' if ok else 'did not end') \
                + ' cleanly'
        if status not in (None, 'finished'):
            return False, f'the recorder left its status {status!r} (it did not finish)'
        if self.metadata is None and os.path.isdir(self.path):
            return False, f'no readable {md.METADATA_FILE}'
        return True, 'finished'

    def problems(self) -> list[str]:
        """Everything wrong with the bag, one line each (empty: nothing found)."""
        self.scan()
        out = []
        for path in self.files:
            h = self.health[path]
            name = os.path.basename(path)
            for d in h.damage:
                out.append(f'{name}: {d}')
        if os.path.isdir(self.path):
            out += self._metadata_problems()
        return out

    def _metadata_problems(self) -> list[str]:
        if self.metadata is None:
            return [f'{md.METADATA_FILE}: {self.metadata_error}']
        out = []
        listed = self.metadata.get('relative_file_paths')
        listed = [r for r in listed if isinstance(r, str)] if isinstance(listed, list) else []
        names = [os.path.basename(f) for f in self.files]
        for r in listed:
            if r not in names:
                out.append(f'{md.METADATA_FILE} lists {r}, which is not in the directory')
        for n in names:
            if n not in listed:
                out.append(f'{n} is not listed in {md.METADATA_FILE}')
        counts = {}
        entries = self.metadata.get('topics_with_message_count')
        for t in entries if isinstance(entries, list) else []:
            try:
                counts[t['topic_metadata']['name']] = int(t['message_count'])
            except (KeyError, TypeError, ValueError):
                out.append(f'{md.METADATA_FILE}: a topic entry is malformed')
        for name, t in self.topics().items():
            if counts.get(name) != t.count:
                out.append(f'{name}: {t.count} messages in the files, {counts.get(name)} in '
                           f'{md.METADATA_FILE}')
        return out
