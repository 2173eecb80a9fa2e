"""Make a proper bag out of one whose writer was killed (or ran out of disk).

Every ``<bag>_N.mcap`` without summary is read linearly up to its last complete,
CRC-valid record and rewritten with ``mcap.writer.Writer`` (same schemas, channels,
messages, log and publish times, sequence numbers) into a temporary file that then
replaces it atomically; files that are already complete are left alone. Finally
``metadata.yaml`` is rebuilt from the files, keeping the ``custom_data`` of the recorder's
last checkpoint (counts of gaps and the like) and adding ``caster_bench.status: recovered``.

With ``output`` the recovered bag is written to a new directory instead (``<out>/<out>_N.mcap``)
and the original stays untouched: the way to go when its disk is full.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field

from mcap.records import Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from . import metadata as md
from .reader import Bag, FileScan, bag_files, has_summary, iter_file_records
from .writer import STATUS_KEY, _library, file_name


@dataclass
class RecoveredFile:
    path: str
    rewritten: bool
    messages: int
    stopped_because: str | None = None


@dataclass
class RecoverReport:
    bag_dir: str
    files: list[RecoveredFile] = field(default_factory=list)

    @property
    def messages(self) -> int:
        return sum(f.messages for f in self.files)


def _rewrite(src: str, dst: str) -> tuple[FileScan, str | None]:
    """Copy every readable record of ``src`` into a finished MCAP file ``dst``."""
    scan = FileScan(src, False)
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    first = True
    with open(dst, "xb") as out:
        w = Writer(out, chunk_size=1024 * 1024, compression=CompressionType.ZSTD,
                   enable_data_crcs=True)
        w.start(profile="ros2", library=_library() + " (recovered)")
        for rec in iter_file_records(src, scan):
            if isinstance(rec, Schema):
                if rec.id not in schema_map:
                    schema_map[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                    scan.schemas[schema_map[rec.id]] = rec
            elif isinstance(rec, Channel):
                if rec.id not in channel_map:
                    cid = w.register_channel(rec.topic, rec.message_encoding,
                                             schema_map.get(rec.schema_id, 0), dict(rec.metadata))
                    channel_map[rec.id] = cid
                    scan.channels[cid] = Channel(cid, rec.topic, rec.message_encoding,
                                                 dict(rec.metadata), schema_map.get(rec.schema_id, 0))
            elif isinstance(rec, Message):
                cid = channel_map.get(rec.channel_id)
                if cid is None:
                    continue
                w.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
                scan.counts[cid] = scan.counts.get(cid, 0) + 1
                if first:
                    scan.start = scan.end = rec.log_time
                    first = False
                else:
                    scan.start = min(scan.start, rec.log_time)
                    scan.end = max(scan.end, rec.log_time)
            elif isinstance(rec, Metadata) and rec.name == "rosbag2":
                pass   # rewritten below with the recovered counts
        stopped = scan.error
        w.add_metadata("rosbag2", {"serialized_metadata": md.serialized_for_mcap(
            _file_document(os.path.basename(dst).removesuffix(".recovering"), scan))})
        w.finish()
        out.flush()
        os.fsync(out.fileno())
    return scan, stopped


def _file_document(name: str, scan: FileScan) -> dict:
    topics = {}
    for cid, ch in scan.channels.items():
        sc = scan.schemas.get(ch.schema_id)
        t = topics.setdefault(ch.topic, md.topic_entry(
            ch.topic, sc.name if sc else "",
            md.parse_qos_yaml(ch.metadata.get("offered_qos_profiles", "")),
            ch.metadata.get("topic_type_hash", ""), 0))
        t["message_count"] += scan.counts.get(cid, 0)
    n = sum(scan.counts.values())
    return md.bag_metadata([md.file_entry(name, scan.start, scan.end, n)], list(topics.values()),
                           {STATUS_KEY: "recovered"})


def recover(bag_dir: str, output: str | None = None) -> RecoverReport:
    bag_dir = os.path.abspath(bag_dir)
    if not os.path.isdir(bag_dir):
        raise FileNotFoundError(f"{bag_dir}: not a bag directory")
    try:
        old = md.read(bag_dir)
    except md.MetadataError:
        old = None
    files = bag_files(bag_dir)
    if not files:
        raise FileNotFoundError(f"{bag_dir}: no {os.path.basename(bag_dir)}_N.mcap files")

    if output is not None:
        target = os.path.abspath(output)
        os.mkdir(target)   # FileExistsError: never overwritten
    else:
        target = bag_dir
    name = os.path.basename(target)
    report = RecoverReport(target)
    scans: list[tuple[str, FileScan]] = []
    reader = Bag(bag_dir)
    for i, src in enumerate(files):
        dst_name = file_name(name, i) if output is not None else os.path.basename(src)
        dst = os.path.join(target, dst_name)
        if has_summary(src):
            if output is not None:
                shutil.copyfile(src, dst)
            scan = reader.scan_file(src)
            report.files.append(RecoveredFile(dst, False, sum(scan.counts.values())))
        else:
            tmp = dst + ".recovering"
            if os.path.exists(tmp):
                os.remove(tmp)
            try:
                scan, stopped = _rewrite(src, tmp)
                os.replace(tmp, dst)
            except BaseException:
                if os.path.exists(tmp):
                    os.remove(tmp)
                raise
            report.files.append(RecoveredFile(dst, True, sum(scan.counts.values()), stopped))
        scans.append((dst_name, scan))

    # metadata.yaml from what the files hold
    old_qos = {}
    old_hash = {}
    for t in (old or {}).get("topics_with_message_count", []) or []:
        tm = t.get("topic_metadata", {})
        old_qos[tm.get("name")] = tm.get("offered_qos_profiles")
        old_hash[tm.get("name")] = tm.get("type_description_hash")
    topics: dict[str, dict] = {}
    order: list[str] = []
    file_entries = []
    for dst_name, scan in scans:
        n = 0
        for cid, ch in scan.channels.items():
            sc = scan.schemas.get(ch.schema_id)
            if ch.topic not in topics:
                qos = old_qos.get(ch.topic)
                if not isinstance(qos, list):
                    qos = md.parse_qos_yaml(ch.metadata.get("offered_qos_profiles", ""))
                topics[ch.topic] = md.topic_entry(
                    ch.topic, sc.name if sc else "", qos,
                    ch.metadata.get("topic_type_hash") or old_hash.get(ch.topic) or "", 0)
                order.append(ch.topic)
            c = scan.counts.get(cid, 0)
            topics[ch.topic]["message_count"] += c
            n += c
        file_entries.append(md.file_entry(dst_name, scan.start, scan.end, n))
    custom = dict((old or {}).get("custom_data") or {})
    custom[STATUS_KEY] = "recovered"
    custom["caster_bench.recovered_files"] = ", ".join(
        os.path.basename(f.path) for f in report.files if f.rewritten) or "none"
    doc = md.bag_metadata(file_entries, [topics[t] for t in order], custom)
    md.write(target, doc)
    return report
