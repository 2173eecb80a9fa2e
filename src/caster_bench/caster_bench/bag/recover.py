"""Save what is readable of a damaged or unfinished bag into a new bag; never touch the old.

The input is only read. Every ``.mcap`` file of the bag directory (whatever its names:
renamed and copied bags work) is scanned with the damage-tolerant scanner
(:mod:`.scan`): past a bad magic, around damaged chunks (CRC), up to a cut-off end. A
file without damage is copied byte for byte; any other is rewritten with
``mcap.writer.Writer`` (same schemas, channels, messages, log and publish times,
sequence numbers) with summary and index. The new bag goes to ``<bag>.recovered/`` next
to the old one (or ``output``), which must not exist and must not lie inside the bag (the
paths compared with every symbolic link resolved); it is assembled in a hidden temporary
folder beside it and renamed when complete (caster_bench.outputs.new_dir: an interrupted
recover leaves nothing, and the next one is not blocked). Its ``metadata.yaml`` is rebuilt
from the data, keeping the ``custom_data`` of the old one when that is readable and saying
where the bag came from; its Imu loss counts are counted again from the saved data
(:mod:`caster_bench.sample_loss`, per simulator run: a killed recorder's last checkpoint
said less than the data shows, and its end is open), the recorder's own words kept next
to them.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field

from mcap.records import Channel, Message, Schema
from mcap.writer import CompressionType, Writer

from ..outputs import new_dir
from . import metadata as md
from .payloads import CLOCK_TYPE, DECODE_ERRORS, Undecodable, check
from .reader import END_CLEAN_KEY, Bag, BagInputError
from .scan import FileHealth, Scanner
from .writer import STATUS_KEY, _library, file_name

SUFFIX = '.recovered'


@dataclass
class RecoveredFile:
    """One recovered file: its source, path, counts per topic and what was skipped."""

    source: str
    path: str
    copied: bool                  # byte for byte (no damage found)
    health: FileHealth
    counts: dict[str, int] = field(default_factory=dict)   # messages kept per topic
    start: int = 0
    end: int = 0
    undecodable: Undecodable = field(default_factory=Undecodable)   # kept as they are

    @property
    def messages(self) -> int:
        """Count the messages saved."""
        return sum(self.counts.values())


@dataclass
class RecoverReport:
    """What ``recover`` did: the files written and the damage skipped."""

    source: str
    bag_dir: str
    files: list[RecoveredFile] = field(default_factory=list)
    unreadable: list[FileHealth] = field(default_factory=list)   # nothing saved from them
    metadata_note: str = ''

    @property
    def messages(self) -> int:
        """Count the messages saved in all files."""
        return sum(f.messages for f in self.files)

    def per_topic(self) -> dict[str, int]:
        """Count the messages saved per topic."""
        out: dict[str, int] = {}
        for f in self.files:
            for t, n in f.counts.items():
                out[t] = out.get(t, 0) + n
        return out

    @property
    def bytes_written(self) -> int:
        """Count the bytes written."""
        return sum(os.path.getsize(f.path) for f in self.files)


class RecoverError(BagInputError):
    """The bag cannot be recovered as asked (one-line reason)."""


def _rewrite(src: str, dst: str, rf: RecoveredFile, topics: dict) -> None:
    """Every readable record of ``src`` into a finished MCAP file ``dst``."""
    s = Scanner(src)
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    with open(dst, 'xb') as out:
        w = Writer(out, chunk_size=1024 * 1024, compression=CompressionType.ZSTD,
                   enable_data_crcs=True)
        w.start(profile='ros2', library=_library() + ' (recovered)')
        for rec in s.records():
            if isinstance(rec, Schema):
                schema_map[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                channel_map[rec.id] = w.register_channel(
                    rec.topic, rec.message_encoding, schema_map.get(rec.schema_id, 0),
                    dict(rec.metadata))
                _topic(topics, rec, s.schemas.get(rec.schema_id))
            elif isinstance(rec, Message):
                ch = s.channels[rec.channel_id]
                if rec.channel_id not in channel_map:
                    continue
                w.add_message(channel_map[rec.channel_id], rec.log_time, rec.data,
                              rec.publish_time, rec.sequence)
                _count(rf, ch.topic, rec.log_time)
        w.finish()
        out.flush()
        os.fsync(out.fileno())
    rf.health = s.health


def _topic(topics: dict, ch: Channel, sc: Schema | None) -> None:
    if ch.topic not in topics:
        topics[ch.topic] = (sc.name if sc else '',
                            md.parse_qos_yaml(ch.metadata.get('offered_qos_profiles', '')),
                            ch.metadata.get('topic_type_hash', ''))


def _count(rf: RecoveredFile, topic: str, log_time: int) -> None:
    rf.counts[topic] = rf.counts.get(topic, 0) + 1
    if rf.messages == 1:
        rf.start = rf.end = log_time
    else:
        rf.start, rf.end = min(rf.start, log_time), max(rf.end, log_time)


def default_output(bag_dir: str) -> str:
    """Return the default output of ``bag_dir``: ``BAG.recovered``."""
    return os.path.abspath(bag_dir).rstrip(os.sep) + SUFFIX


def recover(bag_dir: str, output: str | None = None) -> RecoverReport:
    """Write the readable content of ``bag_dir`` into the new bag ``output``."""
    src_dir = os.path.abspath(bag_dir)
    if not os.path.isdir(src_dir):
        if os.path.exists(src_dir):
            raise RecoverError(f'{bag_dir}: not a directory (recover takes a bag directory)')
        raise RecoverError(f'{bag_dir}: no such bag directory')
    bag = Bag(src_dir)             # BagInputError: no .mcap files
    target = os.path.abspath(output) if output else default_output(src_dir)
    real_src, real_target = os.path.realpath(src_dir), os.path.realpath(target)
    if real_target == real_src or real_target.startswith(real_src.rstrip(os.sep) + os.sep):
        how = '' if real_target == target and real_src == src_dir else \
            f' (following the symbolic links: {real_target})'
        raise RecoverError(f'output {target} lies inside the bag {src_dir}{how}; choose '
                           'another')
    if os.path.lexists(target):
        raise RecoverError(f'{target} exists already; it is never overwritten (remove it or '
                           'give another output with -o)')
    parent = os.path.dirname(target)
    if not os.path.isdir(parent) or not os.access(parent, os.W_OK | os.X_OK):
        raise RecoverError(f'cannot write the recovered bag into {parent} (missing or not '
                           'writable); give another output with -o')
    name = os.path.basename(target)
    report = RecoverReport(src_dir, target)
    topics: dict[str, tuple] = {}
    streams = _Streams()
    with new_dir(target) as partial:
        for src in bag.files:
            i = len(report.files)
            dst = os.path.join(partial, file_name(name, i))
            rf = RecoveredFile(src, os.path.join(target, file_name(name, i)), False,
                               FileHealth(src))
            # one scan to learn whether the file is intact (and to count it)
            s = Scanner(src)
            for rec in s.records():
                if isinstance(rec, Message):
                    ch = s.channels[rec.channel_id]
                    _count(rf, ch.topic, rec.log_time)
                    if _check_payload(rf, ch, s.schemas.get(ch.schema_id), rec.data):
                        streams.add(rec, ch, s.schemas.get(ch.schema_id))
                elif isinstance(rec, Channel):
                    _topic(topics, rec, s.schemas.get(rec.schema_id))
            rf.health = s.health
            if not s.health.damaged:
                rf.copied = True
                shutil.copyfile(src, dst)
            elif s.health.messages or s.channels:
                rf.counts, rf.start, rf.end = {}, 0, 0
                _rewrite(src, dst, rf, topics)
            else:
                report.unreadable.append(s.health)   # nothing readable: no file for it
                continue
            report.files.append(rf)
        if not report.files:
            raise RecoverError(f'{bag_dir}: nothing readable ('
                               + '; '.join(f'{os.path.basename(h.path)}: {h.summary()}'
                                           for h in report.unreadable) + '); nothing written')
        _write_metadata(bag, report, topics, str(partial), streams)
    return report


def _check_payload(rf: RecoveredFile, ch: Channel, sc: Schema | None, data: bytes) -> bool:
    """Tell whether a message decodes as its type; count it if not (kept as it is)."""
    type_name = sc.name if sc is not None else ''
    try:
        check(type_name, data)
    except DECODE_ERRORS as exc:
        rf.undecodable.add(ch.topic, type_name, exc)
        return False
    return True


class _Streams:
    """The Imu and /clock numbers of the saved messages, for their loss counts."""

    def __init__(self):
        self.imu: dict[str, tuple[list, list, list]] = {}
        self.clock: tuple[list, list, list] = ([], [], [])

    def add(self, rec: Message, ch: Channel, sc: Schema | None) -> None:
        from .. import sample_loss
        if sc is not None and sc.name == 'sensor_msgs/msg/Imu':
            seq, st, pub = self.imu.setdefault(ch.topic, ([], [], []))
        elif ch.topic == '/clock' and sc is not None and sc.name == CLOCK_TYPE:
            seq, st, pub = self.clock
        else:
            return
        seq.append(rec.sequence)
        st.append(sample_loss.stamp_ns(rec.data))
        pub.append(rec.publish_time)

    def custom_data(self, end_clean: bool) -> dict[str, str]:
        """Return the loss keys of ``custom_data`` (as the recorder names them)."""
        import json

        from .. import sample_loss
        losses = {t: sample_loss.count(*v, clocks=self.clock if self.clock[0] else None,
                                       end_clean=end_clean) for t, v in self.imu.items()}
        return {'caster_bench.imu_loss': '; '.join(
                    f'{t}: {loss.describe()}' for t, loss in losses.items())
                or 'no Imu topic recorded',
                'caster_bench.imu_missing': str(sum(x.known for x in losses.values())),
                'caster_bench.loss': json.dumps({t: x.as_dict() for t, x in losses.items()},
                                                sort_keys=True),
                END_CLEAN_KEY: 'true' if end_clean else 'false'}


def _write_metadata(bag: Bag, report: RecoverReport, topics: dict, out_dir: str,
                    streams: _Streams) -> None:
    old = bag.metadata
    if old is None:
        report.metadata_note = (f'{md.METADATA_FILE} rebuilt from the data (the original: '
                                f'{bag.metadata_error})')
    else:
        report.metadata_note = (f'{md.METADATA_FILE} rebuilt from the data (custom_data '
                                'kept from the original)')
    old_topics = {}
    entries = (old or {}).get('topics_with_message_count')
    for t in entries if isinstance(entries, list) else []:
        tm = t.get('topic_metadata', {}) if isinstance(t, dict) else {}
        if isinstance(tm, dict) and isinstance(tm.get('name'), str):
            old_topics[tm['name']] = tm
    per_topic = report.per_topic()
    entries = []
    for topic, (type_name, qos, type_hash) in topics.items():
        prev = old_topics.get(topic, {})
        if not qos and isinstance(prev.get('offered_qos_profiles'), list):
            qos = prev['offered_qos_profiles']
        entries.append(md.topic_entry(topic, type_name or str(prev.get('type', '')), qos,
                                      type_hash or str(prev.get('type_description_hash', '')),
                                      per_topic.get(topic, 0)))
    files = [md.file_entry(os.path.basename(f.path), f.start, f.end, f.messages)
             for f in report.files]
    custom = old.get('custom_data') if isinstance(old, dict) else None
    custom = dict(custom) if isinstance(custom, dict) else {}
    for key in ('caster_bench.imu_loss', 'caster_bench.loss'):   # what the recorder said
        if key in custom:
            custom[key + '_recorded'] = custom[key]
    custom.update(streams.custom_data(bag.end_clean()[0]))
    custom[STATUS_KEY] = 'recovered'
    custom['caster_bench.recovered_from'] = report.source
    custom['caster_bench.recovery'] = '; '.join(
        f'{os.path.basename(f.source)}: ' + ('copied' if f.copied else f.health.summary())
        for f in report.files) or 'nothing readable'
    md.write(out_dir, md.bag_metadata(files, entries, custom))
