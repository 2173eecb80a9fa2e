"""The recorder's engine: subscriptions, draining, loss accounting and writing of a bag.

A plain class (:class:`Recorder`) working on an rclpy node it is given (for the graph
queries, the logger and the handle the raw subscriptions are created on); the ROS node
``/mcap_recorder`` (:mod:`caster_bench.nodes.recorder_node`) only declares the parameters,
publishes the status and runs the life cycle.

Discovery: :meth:`Recorder.discover` (called by the node's timer) subscribes to each new
wanted topic once it has a publisher, with the publishers' reliability and durability
(reliable / transient-local only if every publisher offers it, as rosbag2 does), keep-last
``queue_depth``.

Hot path. The subscriptions are raw (CDR bytes, no deserialization) and are *not* served
by an rclpy executor: one dedicated thread waits on them with an rcl wait set and, for
each ready subscription, takes every queued message (``take_message`` gives the bytes and
the message info) and appends it to the open MCAP chunk. Measured on a 2-core machine:
about 25 % of a core for 10 kHz of Imu (some 20 µs of CPU per message, middleware
included), where a raw subscription spun by an executor topped out at 3 to 5 kHz.
(rclpy 7.1.6 has no public way to add a subscription to a wait set of one's own, so the
recording subscriptions are ``rclpy_implementation.Subscription`` objects created on the
node's handle, like ``Node.create_subscription`` does, without registering them with the
executor.)

Times: MCAP log time = ``received_timestamp`` of the message info (the middleware's
receive time, system clock, ns); publish time = ``source_timestamp`` (the sender's publish
time); MCAP sequence = the publisher's ``publication_sequence_number``.

Losses are counted, never silent, by :mod:`caster_bench.sample_loss` (the bench's one
count): per topic from the publication sequence numbers -- what each publisher sent
before the recorder subscribed, the gaps, a publisher that restarts -- and for every
``sensor_msgs/msg/Imu`` topic also the samples after the last one received, up to the
simulator's last ``/clock`` (when ``/clock`` is recorded; otherwise the end is said to be
unknown). The totals (:class:`LossTotals`) are computed once per flush and serve the log,
the node's ``/diagnostics`` status and ``custom_data`` of ``metadata.yaml``.

Durability: the open chunk is closed and handed to the OS every ``flush_period`` (and
whenever it reaches ``chunk_size``), ``metadata.yaml`` is rewritten every
``checkpoint_period``; a SIGKILL loses at most the last ``flush_period`` of data.
"""

from __future__ import annotations

import importlib
import json
import os
import struct
import sys
import threading
import time
from dataclasses import dataclass, replace

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.type_support import check_for_type_support

from caster_bench import sample_loss
from caster_bench.bag import metadata as md
from caster_bench.bag.schema import MessageDefinitions, SchemaError, split_type
from caster_bench.bag.writer import BagError, BagWriter

IMU_TYPE = 'sensor_msgs/msg/Imu'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
CLOCK_TOPIC = '/clock'
END_WAIT_S = 0.5       # at the stop, wall s to wait for the /clock of the last samples
COMPRESSIONS = ('zstd', 'lz4', 'none')
MIN_SPLIT_SIZE = 65536  # bytes: the smallest max_bag_size that splits


class ConfigError(ValueError):
    """A recorder setting or output path that cannot be used (one line, value and limit)."""


def default_bag_name() -> str:
    """Like rosbag2: ``rosbag2_YYYY_MM_DD-HH_MM_SS``."""
    return time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


@dataclass(frozen=True)
class RecorderConfig:
    """What to record and how (the node's parameters, already range-checked)."""

    output_dir: str = '.'
    bag_name: str = ''
    topics: frozenset = frozenset()   # fully qualified; empty: every topic
    include_hidden_topics: bool = False
    queue_depth: int = 10
    chunk_size: int = 64 * 1024        # bytes
    compression: str = 'zstd'
    max_bag_duration: float = 0.0      # s, 0: no split
    max_bag_size: int = 0              # bytes, 0: no split
    flush_period: float = 0.5          # s
    checkpoint_period: float = 2.0     # s

    def checked(self) -> RecorderConfig:
        """Return this configuration with the bag name and output directory resolved.

        Raises :class:`ConfigError` naming the value and the limit.
        """
        bag_name = self.bag_name or default_bag_name()
        checks = [
            (self.compression in COMPRESSIONS,
             f'compression={self.compression!r} must be one of {", ".join(COMPRESSIONS)}'),
            (self.max_bag_size == 0 or self.max_bag_size >= MIN_SPLIT_SIZE,
             f'max_bag_size={self.max_bag_size} bytes must be 0 or >= {MIN_SPLIT_SIZE}'),
            ('/' not in bag_name and bag_name not in ('.', '..'),
             f'bag_name={bag_name!r} must be a plain directory name'),
        ]
        for ok, why in checks:
            if not ok:
                raise ConfigError(why)
        out = os.path.abspath(os.path.expanduser(self.output_dir))
        if not os.path.isdir(out):
            raise ConfigError(f'output_dir={self.output_dir!r} does not exist or is not '
                              'a directory')
        if not os.access(out, os.W_OK | os.X_OK):
            raise ConfigError(f'output_dir={self.output_dir!r} is not writable')
        topics = frozenset(t if t.startswith('/') else '/' + t for t in self.topics if t)
        return replace(self, output_dir=out, bag_name=bag_name, topics=topics)

    def wanted(self, name: str) -> bool:
        """Tell whether topic ``name`` is to be recorded."""
        if self.topics:
            return name in self.topics
        if not self.include_hidden_topics and any(
                part.startswith('_') for part in name.split('/')):
            return False
        return True

    def reader_qos(self, offered: list) -> QoSProfile:
        """Return the recording QoS for publishers offering ``offered`` (rclpy profiles)."""
        reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
        latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.queue_depth,
                          reliability=(ReliabilityPolicy.RELIABLE if reliable
                                       else ReliabilityPolicy.BEST_EFFORT),
                          durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                      else DurabilityPolicy.VOLATILE))


def import_message(type_name: str):
    """Return the rclpy message class of ``pkg/msg/Name`` (ImportError if there is none)."""
    pkg, ns, name = split_type(type_name)
    cls = getattr(importlib.import_module(f'{pkg}.{ns}'), name)
    check_for_type_support(cls)
    return cls


class RecordedTopic:
    """One recorded topic (owned by the recording thread)."""

    __slots__ = ('name', 'type', 'msg_class', 'handle', 'topic_id', 'count', 'qos',
                 'publishers', 'max_publishers', 'counter', 'seqs', 'stamps')

    def __init__(self, name, type_name, msg_class, topic_id, qos):
        self.name = name
        self.type = type_name
        self.msg_class = msg_class
        self.handle = None
        self.topic_id = topic_id
        self.count = 0
        self.publishers: tuple = ()  # endpoint GIDs at the last graph poll
        self.max_publishers = 0
        self.counter = sample_loss.SequenceCounter()
        self.seqs: list[int] = []    # since the last count (hot path appends)
        # header stamps [ns] (Imu: samples; Clock: the simulator's time), else None
        self.stamps: list[int] | None = [] if type_name in (IMU_TYPE, CLOCK_TYPE) else None
        self.qos = qos


@dataclass(frozen=True)
class LossTotals:
    """The loss totals of a recording, computed once (:meth:`of`) for every report."""

    per_topic: dict          # name -> sample_loss report
    imu: dict                # the Imu topics of per_topic
    approximate: list        # topics seen with several publishers at once
    publishers: dict         # name -> most publishers seen at once
    imu_text: str
    imu_missing: int         # Imu samples known missing, end included
    imu_so_far: int          # Imu samples missing at the start and in gaps (live)
    other_missing: int       # messages missing on the other topics (exact counts only)
    received: int            # messages received on all topics

    @classmethod
    def of(cls, topics: list[RecordedTopic], last_clock: int | None) -> LossTotals:
        """Compute the totals of ``topics`` up to the simulator's last ``/clock`` [ns]."""
        clock_known = any(s.name == CLOCK_TOPIC for s in topics)
        per = {}
        for s in topics:
            if s.type == IMU_TYPE:
                per[s.name] = s.counter.report(last_clock, clock_known)
            else:
                per[s.name] = s.counter.report(None, False)
        imu = {s.name: per[s.name] for s in topics if s.type == IMU_TYPE}
        # Several publishers at once: their numbers are told apart only approximately
        # (the message info carries no publisher id).
        multi = sorted(s.name for s in topics if s.max_publishers > 1)
        return cls(
            per_topic=per, imu=imu, approximate=multi,
            publishers={s.name: s.max_publishers for s in topics},
            imu_text='; '.join(
                f'{n}: {loss.describe()}'
                + (' (several publishers seen at once: approximate)' if n in multi else '')
                for n, loss in imu.items()) or 'no Imu topic recorded',
            imu_missing=sum(loss.known for loss in imu.values()),
            imu_so_far=sum((loss.at_start or 0) + loss.in_gaps for loss in imu.values()),
            other_missing=sum(loss.known for n, loss in per.items()
                              if n not in imu and n not in multi),
            received=sum(loss.received for loss in per.values()))

    @property
    def imu_complete(self) -> bool:
        """True when every Imu sample is in the bag (the end included)."""
        return all(loss.total == 0 for loss in self.imu.values())

    def custom_data(self, recorder: str, error: str | None) -> dict[str, str]:
        """Return the ``custom_data`` of ``metadata.yaml``.

        After a failed write (``error``) the bag ends at its last flush before the failure:
        the counts are of what was received until then, and no total is claimed.
        """
        detail = {n: dict(loss.as_dict(), publishers_seen=self.publishers.get(n, 0))
                  for n, loss in self.per_topic.items()}
        data = {
            'caster_bench.recorder': recorder,
            'caster_bench.received': json.dumps(
                {n: loss.received for n, loss in self.per_topic.items()}, sort_keys=True),
            'caster_bench.imu_loss': self.imu_text,
            'caster_bench.imu_missing': str(self.imu_missing),
            'caster_bench.lost_by_sequence': str(self.imu_missing + self.other_missing),
            'caster_bench.loss': json.dumps(detail, sort_keys=True),
        }
        if error:
            data['caster_bench.error'] = error
            data['caster_bench.imu_loss'] = (
                'not counted to the end: the recording failed, the bag ends at its last '
                f'flush before the failure (as received until the failure: {self.imu_text})')
            data['caster_bench.imu_missing'] = 'unknown'
            data['caster_bench.lost_by_sequence'] = 'unknown'
        return data

    def finish_message(self, bag_dir: str) -> str:
        """Return the one log line of a finished bag."""
        approx_other = [n for n in self.approximate if n not in self.imu]
        return (f'bag finished: {bag_dir}, {self.received} messages on '
                f'{len(self.per_topic)} topics; Imu: {self.imu_text}; other topics: '
                f'{self.other_missing} messages missing (published before the recorder '
                'subscribed, or lost)' + (
                    '; not counted exactly with several publishers at once: '
                    + ', '.join(approx_other) if approx_other else ''))


class Recorder:
    """Records the wanted topics of ``node``'s graph into one bag (see the module doc).

    Raises :class:`ConfigError` when the bag cannot be created. :meth:`start` starts the
    recording thread, :meth:`discover` polls the graph once, :meth:`finish` ends the bag.
    """

    def __init__(self, node, config: RecorderConfig, name: str):
        self._node = node
        self._log = node.get_logger()
        self._name = name
        self.config = config = config.checked()
        self.failed = threading.Event()
        self._defs = MessageDefinitions()
        self._subs: list[RecordedTopic] = []
        self._known: dict[str, RecordedTopic | None] = {}   # None: skipped (reason logged)
        self._pending: list[tuple] = []
        self._pending_lock = threading.Lock()
        self.write_error: str | None = None
        self._last_clock: int | None = None   # ns, the last /clock recorded
        self.totals = LossTotals.of([], None)
        try:
            self.writer = BagWriter(
                os.path.join(config.output_dir, config.bag_name),
                chunk_size=config.chunk_size, compression=config.compression,
                max_duration_ns=int(config.max_bag_duration * 1e9),
                max_size=config.max_bag_size, definitions=self._defs,
                custom_data=self._custom_data)
        except (BagError, OSError) as exc:
            raise ConfigError(str(exc)) from None
        self.bag_dir = self.writer.bag_dir
        self._wake = _rclpy.GuardCondition(node.context.handle)
        self._stop = False
        self._thread = threading.Thread(target=self._record_loop, name=name, daemon=True)

    def _custom_data(self) -> dict[str, str]:
        # the writer's own error is set before it writes the metadata of its failure
        writer = getattr(self, 'writer', None)   # None in the writer's first checkpoint
        return self.totals.custom_data(self._name, self.write_error or (
            writer.error if writer is not None else None))

    @property
    def error(self) -> str | None:
        """Why the recording stopped, or None while it runs."""
        if self.failed.is_set() or self.writer.failed:
            return self.write_error or self.writer.error
        return None

    @property
    def fault(self) -> str | None:
        """Why the recording stopped, or why its metadata.yaml is stale; None if all is well."""
        return self.error or self.writer.metadata_error

    def start(self) -> None:
        """Start the recording thread."""
        self._thread.start()

    # -- discovery (the caller's thread) --------------------------------------------------
    def discover(self) -> None:
        """Poll the graph once: subscribe to new wanted topics, note new publishers."""
        if self.failed.is_set():
            return
        try:
            self._discover_once()
        except Exception as exc:  # noqa: BLE001 - a graph query failed: try again later
            self._log.warn(f'graph poll failed: {type(exc).__name__}: {exc}')

    def _discover_once(self):
        new = []
        for name, types in self._node.get_topic_names_and_types():
            if name in self._known:
                sub = self._known[name]
                if sub is not None:
                    self._update_publishers(sub)
                continue
            if not self.config.wanted(name):
                continue
            if len(types) != 1:
                self._log.warn(f'{name}: not recorded, it has several types {types}')
                self._known[name] = None
                continue
            infos = self._node.get_publishers_info_by_topic(name)
            if not infos:
                continue   # no publisher yet: no QoS to adapt to
            type_name = types[0]
            try:
                cls = import_message(type_name)
                schema_text = self._defs.full_text(type_name)
            except (ImportError, AttributeError, SchemaError) as exc:
                self._log.error(f'{name}: not recorded, type {type_name} is not '
                                f'available here: {exc}')
                self._known[name] = None
                continue
            offered = []
            for info in infos:
                q = md.qos_to_dict(info.qos_profile)
                if q not in offered:
                    offered.append(q)
            qos = self.config.reader_qos([i.qos_profile for i in infos])
            type_hash = infos[0].topic_type_hash
            type_hash = str(type_hash) if type_hash is not None else ''
            if not type_hash.startswith('RIHS01_'):
                type_hash = self._defs.type_hash(type_name)
            sub = RecordedTopic(name, type_name, cls, -1, qos)
            sub.publishers = tuple(sorted(bytes(i.endpoint_gid) for i in infos))
            sub.max_publishers = len(infos)
            self._known[name] = sub
            new.append((sub, offered, type_hash, schema_text))
        if new:
            with self._pending_lock:
                self._pending.extend(new)
            self._wake.trigger_guard_condition()

    def _update_publishers(self, sub: RecordedTopic):
        """Note a new set of publishers: their QoS goes into metadata.yaml."""
        infos = self._node.get_publishers_info_by_topic(sub.name)
        gids = tuple(sorted(bytes(i.endpoint_gid) for i in infos))
        if gids != sub.publishers:
            new = [md.qos_to_dict(i.qos_profile) for i in infos]
            with self._pending_lock:
                self._pending.append((sub, new, None, None))
        sub.publishers = gids
        sub.max_publishers = max(sub.max_publishers, len(gids))

    # -- recording thread -----------------------------------------------------------------
    def _apply_pending(self):
        with self._pending_lock:
            pending, self._pending = self._pending, []
        changed = False
        handle = self._node.handle
        for sub, offered, type_hash, schema_text in pending:
            if schema_text is None:           # more publishers on a recorded topic
                if sub.topic_id >= 0:
                    self.writer.add_qos(sub.topic_id, offered)
                continue
            sub.topic_id = self.writer.add_topic(sub.name, sub.type, offered, type_hash,
                                                 schema_text)
            with handle:
                sub.handle = _rclpy.Subscription(handle, sub.msg_class, sub.name,
                                                 sub.qos.get_c_qos_profile())
            self._subs.append(sub)
            changed = True
            reliable = sub.qos.reliability == ReliabilityPolicy.RELIABLE
            latched = sub.qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
            self._log.info(
                f'recording {sub.name} [{sub.type}] '
                f"({'reliable' if reliable else 'best effort'}, "
                f"{'transient local' if latched else 'volatile'})")
        return changed

    def _drain(self, sub: RecordedTopic, limit: int) -> int:
        """Take and write up to ``limit`` queued messages of one subscription."""
        take = sub.handle.take_message
        cls = sub.msg_class
        write = self.writer.write
        tid = sub.topic_id
        seqs = sub.seqs
        stamps = sub.stamps
        unpack = struct.unpack_from
        n = 0
        while n < limit:
            r = take(cls, True)
            if r is None:
                break
            data, info = r
            seq = info['publication_sequence_number'] or 0
            log_time = info['received_timestamp'] or time.time_ns()
            write(tid, log_time, data, info['source_timestamp'] or log_time, seq)
            seqs.append(seq)
            if stamps is not None:   # the leading Time (sample_loss.stamp_ns), inlined
                s, ns = unpack('<iI' if data[1] == 1 else '>iI', data, 4)
                stamps.append(s * 1_000_000_000 + ns)
            n += 1
        sub.count += n
        return n

    def _record_loop(self):
        ws = None
        subs_by_ptr: dict[int, RecordedTopic] = {}
        flush_period = self.config.flush_period
        checkpoint_period = self.config.checkpoint_period
        next_flush = time.monotonic() + flush_period
        next_checkpoint = time.monotonic() + checkpoint_period
        wait_ns = int(min(flush_period, 0.1) * 1e9)
        context = self._node.context.handle
        try:
            while not self._stop:
                if self._pending and self._apply_pending():
                    ws = None
                if ws is None:
                    ws = _rclpy.WaitSet(len(self._subs), 1, 0, 0, 0, 0, context)
                    subs_by_ptr = {s.handle.pointer: s for s in self._subs}
                ws.clear_entities()
                for s in self._subs:
                    ws.add_subscription(s.handle)
                ws.add_guard_condition(self._wake)
                ws.wait(wait_ns)
                for ptr in ws.get_ready_entities('subscription'):
                    sub = subs_by_ptr.get(ptr)
                    if sub is not None:
                        self._drain(sub, 2000)
                now = time.monotonic()
                if now >= next_flush:
                    next_flush = now + flush_period
                    self._periodic(now >= next_checkpoint)
                    if now >= next_checkpoint:
                        next_checkpoint = now + checkpoint_period
            # stopping: take what is still queued, then finish the bag
            if self._pending:
                self._apply_pending()
            # The simulator publishes each chunk's samples, then its /clock: a stop
            # between the two would leave the end unknown, so wait briefly for it.
            deadline = time.monotonic() + END_WAIT_S
            while True:
                n = sum(self._drain(s, 100000) for s in self._subs)
                self._count_losses()
                if not n and (self._clock_covers() or time.monotonic() > deadline):
                    break
                if not n:
                    time.sleep(0.01)
        except BagError as exc:
            self.write_error = str(exc)
            self._log.error(f'recording stopped: {exc}')
            self.failed.set()
        except Exception as exc:  # noqa: BLE001 - report, keep the bag readable
            self.write_error = f'{type(exc).__name__}: {exc}'
            self._log.error(f'recording thread failed: {self.write_error}')
            self.failed.set()

    def _periodic(self, checkpoint: bool):
        self._count_losses()
        stale = self.writer.metadata_error
        if self.writer.flush():
            self._log.info(f'split: now writing {self.writer.current_file}')
        if checkpoint or self.writer.metadata_error:
            self.writer.checkpoint()
        now = self.writer.metadata_error
        if now and not stale:
            self._log.error(now)
        elif stale and not now:
            self._log.info(f'metadata.yaml in {self.bag_dir} written again')

    def _count_losses(self):
        """Feed what was taken since the last count to each topic's counter, then the totals.

        Runs in the recording thread; the totals are computed here once for every report.
        """
        for s in list(self._subs):
            if not s.seqs:
                continue
            seqs, s.seqs = s.seqs, []
            stamps = None
            if s.stamps is not None:
                stamps, s.stamps = s.stamps, []
            if s.type == CLOCK_TYPE:
                if s.name == CLOCK_TOPIC:
                    self._last_clock = stamps[-1]
                stamps = None      # a clock may repeat a time: not a sample stream
            new = s.counter.feed(seqs, stamps)
            if new and (s.max_publishers <= 1 or s.type == IMU_TYPE):
                self._log.warn(
                    f'{s.name}: {new} messages missing (sequence numbers: '
                    f'{s.counter.at_start} before the first of each publisher, '
                    f'{s.counter.in_gaps} in gaps so far)')
        self.totals = LossTotals.of(list(self._subs), self._last_clock)

    def _clock_covers(self) -> bool:
        """Tell whether /clock is not recorded or has reached every Imu sample."""
        if not any(s.name == CLOCK_TOPIC for s in self._subs):
            return True
        last = [s.counter.last_stamp for s in self._subs if s.type == IMU_TYPE]
        return self._last_clock is not None and all(
            t is None or t <= self._last_clock for t in last)

    # -- end ------------------------------------------------------------------------------
    def finish(self) -> int:
        """Stop the recording thread and finish the bag; the exit status (0 or 1)."""
        self._stop = True
        try:
            self._wake.trigger_guard_condition()
        except Exception:  # noqa: BLE001 - the context may already be gone
            pass
        if self._thread.is_alive():
            self._thread.join(timeout=30.0)
        self.totals = LossTotals.of(list(self._subs), self._last_clock)
        if self.writer.failed:
            self._log.error(f'bag {self.bag_dir} is incomplete: {self.writer.error}')
            print(f'{self._name}: error: {self.writer.error}', file=sys.stderr, flush=True)
            return 1
        try:
            self.writer.close()
        except BagError as exc:
            self._log.error(f'could not finish the bag {self.bag_dir}: {exc}')
            print(f'{self._name}: error: {exc}', file=sys.stderr, flush=True)
            return 1
        if self.write_error:
            print(f'{self._name}: error: {self.write_error}', file=sys.stderr, flush=True)
            return 1
        t = self.totals
        (self._log.info if t.imu_complete else self._log.warn)(
            t.finish_message(self.bag_dir))
        for s in self._subs:
            if s.handle is not None:
                s.handle.destroy_when_not_in_use()
        return 0
