"""Reading rosbag2 MCAP bags: finished ones and ones whose writer was killed.

A finished file (with summary) is read through its index with CRC checks; a file without
summary (killed writer, full disk) is read linearly up to its last complete, CRC-valid
record, and :attr:`Bag.incomplete` says which files ended early and why.
"""

from __future__ import annotations

import os
import struct
import re
from dataclasses import dataclass, field
from typing import Iterable, Iterator

from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import CRCValidationError, StreamReader

from . import metadata as md


@dataclass(frozen=True)
class BagMessage:
    topic: str
    type: str
    log_time: int        # ns, receive time
    publish_time: int    # ns, send time
    sequence: int
    data: bytes          # CDR


@dataclass
class TopicSummary:
    name: str
    type: str
    count: int = 0
    qos: str = ""
    type_hash: str = ""


@dataclass
class FileScan:
    """What one MCAP file holds (a linear scan when it has no summary)."""

    path: str
    has_summary: bool
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    start: int = 0
    end: int = 0
    error: str | None = None     # why a linear scan stopped before the end


def is_bag_file(name: str, bag_name: str) -> int | None:
    m = re.fullmatch(re.escape(bag_name) + r"_(\d+)\.mcap", name)
    return int(m.group(1)) if m else None


def bag_files(bag_dir: str) -> list[str]:
    """``<bag>_N.mcap`` in ``bag_dir``, by N (what ``ros2 bag reindex`` finds)."""
    name = os.path.basename(os.path.abspath(bag_dir))
    found = []
    for entry in os.listdir(bag_dir):
        n = is_bag_file(entry, name)
        if n is not None:
            found.append((n, entry))
    return [os.path.join(bag_dir, e) for _, e in sorted(found)]


def iter_file_records(path: str, scan: FileScan | None = None) -> Iterator:
    """Every record of an MCAP file in file order, chunks opened, CRCs checked.

    Stops quietly at a truncated or corrupt end (the reason goes to ``scan.error``).
    """
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True)
        try:
            yield from reader.records
        except (McapError, CRCValidationError, ValueError, EOFError, OSError,
                struct.error) as exc:
            if scan is not None:
                scan.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def has_summary(path: str) -> bool:
    try:
        with open(path, "rb") as f:
            reader = SeekingReader(f, validate_crcs=True)
            return reader.get_summary() is not None
    except (McapError, ValueError, OSError, EOFError):
        return False


class Bag:
    """A bag directory (or one ``.mcap`` file) opened for reading."""

    def __init__(self, path: str):
        path = os.path.abspath(path)
        if os.path.isdir(path):
            self.dir = path
            try:
                self.metadata = md.read(path)
            except md.MetadataError:
                self.metadata = None
            rel = (self.metadata or {}).get("relative_file_paths") or []
            files = [os.path.join(path, r) for r in rel if os.path.exists(os.path.join(path, r))]
            if not files:
                files = bag_files(path)
            if not files:
                raise FileNotFoundError(f"{path}: no <bag>_N.mcap files and no metadata.yaml")
        elif os.path.isfile(path):
            self.dir = os.path.dirname(path)
            self.metadata = None
            files = [path]
        else:
            raise FileNotFoundError(f"{path}: no such bag directory or file")
        self.files = files
        self.incomplete: dict[str, str] = {}

    # -- messages ------------------------------------------------------------------------
    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Every message, file by file, in file order (= receive order within a file)."""
        wanted = set(topics) if topics is not None else None
        for path in self.files:
            if has_summary(path):
                with open(path, "rb") as f:
                    reader = SeekingReader(f, validate_crcs=True)
                    for schema, channel, msg in reader.iter_messages(
                            topics=list(wanted) if wanted is not None else None,
                            log_time_order=False):
                        yield BagMessage(channel.topic, schema.name if schema else "",
                                         msg.log_time, msg.publish_time, msg.sequence, msg.data)
            else:
                scan = FileScan(path, False)
                channels: dict[int, Channel] = {}
                schemas: dict[int, Schema] = {}
                for rec in iter_file_records(path, scan):
                    if isinstance(rec, Message):
                        ch = channels.get(rec.channel_id)
                        if ch is None or (wanted is not None and ch.topic not in wanted):
                            continue
                        sc = schemas.get(ch.schema_id)
                        yield BagMessage(ch.topic, sc.name if sc else "", rec.log_time,
                                         rec.publish_time, rec.sequence, rec.data)
                    elif isinstance(rec, Channel):
                        channels[rec.id] = rec
                    elif isinstance(rec, Schema):
                        schemas[rec.id] = rec
                self.incomplete[path] = scan.error or "no summary (writer did not finish)"

    # -- summary -------------------------------------------------------------------------
    def scan_file(self, path: str) -> FileScan:
        """Schemas, channels, per-channel counts and time range of one file."""
        if has_summary(path):
            with open(path, "rb") as f:
                s = SeekingReader(f, validate_crcs=True).get_summary()
            scan = FileScan(path, True, dict(s.schemas), dict(s.channels))
            if s.statistics is not None:
                scan.counts = dict(s.statistics.channel_message_counts)
                scan.start = s.statistics.message_start_time
                scan.end = s.statistics.message_end_time
            return scan
        scan = FileScan(path, False)
        first = True
        for rec in iter_file_records(path, scan):
            if isinstance(rec, Message):
                scan.counts[rec.channel_id] = scan.counts.get(rec.channel_id, 0) + 1
                if first:
                    scan.start = scan.end = rec.log_time
                    first = False
                else:
                    scan.start = min(scan.start, rec.log_time)
                    scan.end = max(scan.end, rec.log_time)
            elif isinstance(rec, Channel):
                scan.channels[rec.id] = rec
            elif isinstance(rec, Schema):
                scan.schemas[rec.id] = rec
        if scan.error is None:
            scan.error = "no summary (writer did not finish)"
        self.incomplete[path] = scan.error
        return scan

    def topics(self) -> dict[str, TopicSummary]:
        """Per topic: type, message count (from the files themselves), QoS, type hash."""
        out: dict[str, TopicSummary] = {}
        for path in self.files:
            scan = self.scan_file(path)
            for cid, ch in scan.channels.items():
                sc = scan.schemas.get(ch.schema_id)
                t = out.setdefault(ch.topic, TopicSummary(
                    ch.topic, sc.name if sc else "", 0, ch.metadata.get("offered_qos_profiles", ""),
                    ch.metadata.get("topic_type_hash", "")))
                t.count += scan.counts.get(cid, 0)
        return out

    def time_range(self) -> tuple[int, int]:
        starts, ends = [], []
        for path in self.files:
            scan = self.scan_file(path)
            if scan.counts:
                starts.append(scan.start)
                ends.append(scan.end)
        return (min(starts), max(ends)) if starts else (0, 0)


def open_bag(path: str) -> Bag:
    return Bag(path)
