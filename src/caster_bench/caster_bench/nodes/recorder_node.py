"""``ros2 run caster_bench recorder_node``: node ``/mcap_recorder``, records topics to a bag.

Writes a rosbag2 bag directory (``<output_dir>/<bag_name>/<bag_name>_N.mcap`` +
``metadata.yaml``, see :mod:`caster_bench.bag.writer`). By default every topic of the graph
is recorded, also topics that appear later: a timer polls the graph every
``discovery_period`` and subscribes to each new topic once it has a publisher, with the
publishers' reliability and durability (reliable / transient-local only if every
publisher offers it, as rosbag2 does), keep-last ``queue_depth``.

Hot path. The subscriptions are raw (CDR bytes, no deserialization) and are *not* served
by an rclpy executor: one dedicated thread waits on them with an rcl wait set and, for
each ready subscription, takes every queued message (``take_message`` gives the bytes and
the message info) and appends it to the open MCAP chunk. Measured on a 2-core machine:
about 25 % of a core for 10 kHz of Imu (some 20 µs of CPU per message, middleware
included), where a raw subscription spun by an executor topped out at 3 to 5 kHz. The
node's own timers and parameter services run in a ``SingleThreadedExecutor`` in the main
thread. (rclpy 7.1.6 has no public way to add a subscription to a wait set of one's own,
so the recording subscriptions are ``rclpy_implementation.Subscription`` objects created
on the node's handle, like ``Node.create_subscription`` does, without registering them
with the executor.)

Times: MCAP log time = ``received_timestamp`` of the message info (the middleware's
receive time, system clock, ns); publish time = ``source_timestamp`` (the sender's publish
time); MCAP sequence = the publisher's ``publication_sequence_number``.

Losses are counted, never silent: per topic, gaps in the publication sequence numbers
(while the topic has exactly one publisher), and for every ``sensor_msgs/msg/Imu`` topic
gaps in the header stamps (a spacing of more than 1.5 sample periods, the period being a
low quantile of the spacings: round(spacing / period) - 1 samples missing). Both go to
the log, to ``/diagnostics`` (status ``mcap_recorder``) and to ``custom_data`` of
``metadata.yaml``. Samples lost after the last one received cannot be
seen from the data and are not counted.

Durability: the open chunk is closed and handed to the OS every ``flush_period`` (and
whenever it reaches ``chunk_size``), ``metadata.yaml`` is rewritten every
``checkpoint_period``; a SIGKILL loses at most the last ``flush_period`` of data.
SIGINT / SIGTERM finish the bag (summary, final ``metadata.yaml``) and exit 0.
Exit status 2: bad parameter or output path (existing bag, unwritable directory);
1: a write failed while recording (the bag keeps what was flushed before).
"""

from __future__ import annotations

import importlib
import json
import math
import os
import signal
import struct
import sys
import threading
import time

import numpy as np

IMU_TYPE = "sensor_msgs/msg/Imu"
NODE_NAME = "mcap_recorder"


class ConfigError(ValueError):
    pass


def default_bag_name() -> str:
    """Like rosbag2: ``rosbag2_YYYY_MM_DD-HH_MM_SS``."""
    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


class StampGaps:
    """Gaps in the header stamps of one Imu stream (batched, numpy)."""

    MAX_EVENTS = 50

    def __init__(self):
        self.pending: list[int] = []   # stamps [ns] since the last analysis (hot path appends)
        self.last: int | None = None
        self.expected: float | None = None   # sample period [ns]
        self.samples = 0
        self.missing = 0
        self.gaps = 0
        self.backwards = 0
        self.events: list[tuple[float, float, int]] = []   # (after_s, before_s, missing)
        # Every spacing seen [ns] -> how often: the loss is counted again from it with the
        # latest period, so an early period estimate (from a batch where most samples were
        # lost) cannot bias the count.
        self.spacings: dict[int, int] = {}

    def analyze(self) -> list[tuple[float, float, int]]:
        """Digest the pending stamps; returns the new gap events."""
        if not self.pending:
            return []
        st = np.asarray(self.pending, dtype=np.int64)
        self.pending = []
        if self.last is not None:
            st = np.concatenate([[self.last], st])
        self.samples += st.size - (1 if self.last is not None else 0)
        self.last = int(st[-1])
        d = np.diff(st)
        if not d.size:
            return []
        pos = d[d > 0]
        values, counts = np.unique(pos, return_counts=True)
        for v, c in zip(values.tolist(), counts.tolist()):
            self.spacings[v] = self.spacings.get(v, 0) + c
        self.backwards += int(np.count_nonzero(d <= 0))
        if not self.spacings:
            return []
        # The sample period: the shortest spacing seen (two samples in a row kept once is
        # enough), so it stays right even when most samples are lost.
        self.expected = float(min(self.spacings))
        sp = np.fromiter(self.spacings, dtype=np.float64)
        cnt = np.fromiter(self.spacings.values(), dtype=np.int64)
        lost = np.where(sp > 1.5 * self.expected, np.rint(sp / self.expected) - 1, 0)
        self.missing = int(np.sum(lost * cnt))
        self.gaps = int(np.sum(cnt[lost > 0]))
        new = []
        for i in np.nonzero(d > 1.5 * self.expected)[0]:
            n = int(round(d[i] / self.expected)) - 1
            ev = (st[i] * 1e-9, st[i + 1] * 1e-9, n)
            new.append(ev)
            if len(self.events) < self.MAX_EVENTS:
                self.events.append(ev)
        return new

    def as_dict(self) -> dict:
        return {"samples": self.samples, "missing": self.missing, "gaps": self.gaps,
                "non_monotonic": self.backwards,
                "expected_period_s": (self.expected * 1e-9) if self.expected else None,
                "first_gaps": [[round(a, 6), round(b, 6), n] for a, b, n in self.events]}


class _Sub:
    """One recorded topic (owned by the recording thread)."""

    __slots__ = ("name", "type", "msg_class", "handle", "topic_id", "count", "last_seq",
                 "lost_seq", "first_seq", "single_publisher", "imu", "qos", "seq_gaps",
                 "publishers")

    def __init__(self, name, type_name, msg_class, topic_id, qos):
        self.name = name
        self.type = type_name
        self.msg_class = msg_class
        self.handle = None
        self.topic_id = topic_id
        self.count = 0
        self.last_seq = 0
        self.lost_seq = 0            # committed: seen while the topic had one publisher
        self.seq_gaps: list[int] = []   # pending, committed or dropped by the graph poll
        self.first_seq = None
        self.single_publisher = True
        self.publishers: tuple = ()  # endpoint GIDs at the last graph poll
        self.imu = StampGaps() if type_name == IMU_TYPE else None
        self.qos = qos


def import_message(type_name: str):
    from caster_bench.bag.schema import split_type
    from rclpy.type_support import check_for_type_support
    pkg, ns, name = split_type(type_name)
    cls = getattr(importlib.import_module(f"{pkg}.{ns}"), name)
    check_for_type_support(cls)
    return cls


def main(argv=None):  # noqa: C901 - one place for the node's life cycle
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    args = sys.argv if argv is None else argv
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def on_signal(signum, _frame):
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        node = RecorderNode()
    except ConfigError as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    status = 0
    try:
        while not stop.is_set() and not node.failed.is_set():
            executor.spin_once(timeout_sec=0.1)
    finally:
        status = node.finish()
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return status


def _lazy_node_class():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rcl_interfaces.msg import (FloatingPointRange, IntegerRange,
                                    ParameterDescriptor)
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                           ReliabilityPolicy)

    from caster_bench.bag import metadata as md
    from caster_bench.bag.schema import MessageDefinitions, SchemaError
    from caster_bench.bag.writer import BagError, BagWriter

    class _RecorderNode(Node):
        def __init__(self):
            super().__init__(NODE_NAME)
            self.failed = threading.Event()
            self._declare()
            self._defs = MessageDefinitions()
            bag_dir = os.path.join(self._output_dir, self._bag_name)
            self._subs: list[_Sub] = []
            self._known: dict[str, _Sub | None] = {}     # None: skipped (reason logged)
            self._pending: list[tuple] = []
            self._pending_lock = threading.Lock()
            self._write_error: str | None = None
            self._started = time.time()
            try:
                self.writer = BagWriter(
                    bag_dir, chunk_size=self._chunk_size, compression=self._compression,
                    max_duration_ns=int(self._max_duration * 1e9), max_size=self._max_size,
                    definitions=self._defs, custom_data=self._custom_data)
            except (BagError, OSError) as exc:
                self.destroy_node()
                raise ConfigError(str(exc)) from None
            self.bag_dir = self.writer.bag_dir
            self._wake = _rclpy.GuardCondition(self.context.handle)
            self._stop = False
            self._thread = threading.Thread(target=self._record_loop, name="mcap_recorder",
                                            daemon=True)
            self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
            self._thread.start()
            self._discover()
            self.create_timer(self._discovery_period, self._discover)
            self.create_timer(self._diag_period, self._publish_diagnostics)
            self.get_logger().info(
                f"recording to {self.bag_dir} ("
                + ("all topics" if not self._topics else ", ".join(sorted(self._topics)))
                + ")")
            print(f"{NODE_NAME}: recording to {self.bag_dir}", flush=True)

        # -- parameters ------------------------------------------------------------------
        def _declare(self):
            def p(name, default, desc, **kw):
                d = ParameterDescriptor(description=desc, read_only=True, **kw)
                return self.declare_parameter(name, default, d).value

            topics = p("topics", Parameter.Type.STRING_ARRAY,
                       "topics to record (fully qualified); empty: every topic, also those "
                       "that appear later")
            self._topics = {t if t.startswith("/") else "/" + t for t in (topics or []) if t}
            self._output_dir = p("output_dir", ".", "directory in which the bag directory is "
                                 "created (must exist and be writable)")
            self._bag_name = p("bag_name", "", "name of the bag directory (never overwritten); "
                               "empty: rosbag2_YYYY_MM_DD-HH_MM_SS") or default_bag_name()
            self._max_duration = p("max_bag_duration", 0.0,
                                   "s; split into <bag>_N.mcap files of this much recorded "
                                   "time (0: no split)",
                                   floating_point_range=[FloatingPointRange(
                                       from_value=0.0, to_value=1e9)])
            self._max_size = p("max_bag_size", 0, "bytes; split into files of about this size "
                               "(0: no split; at least 65536 otherwise)",
                               integer_range=[IntegerRange(from_value=0, to_value=2**62)])
            self._chunk_size = p("chunk_size", 64 * 1024, "bytes; MCAP chunk size",
                                 integer_range=[IntegerRange(from_value=1024, to_value=2**30)])
            self._compression = p("compression", "zstd", "chunk compression: zstd, lz4, none")
            self._flush_period = p("flush_period", 0.5, "s; the open chunk is handed to the OS "
                                   "at least this often (what a SIGKILL can lose)",
                                   floating_point_range=[FloatingPointRange(
                                       from_value=0.01, to_value=60.0)])
            self._checkpoint_period = p("checkpoint_period", 2.0,
                                        "s; metadata.yaml is rewritten this often",
                                        floating_point_range=[FloatingPointRange(
                                            from_value=0.1, to_value=3600.0)])
            self._discovery_period = p("discovery_period", 0.2,
                                       "s; how often the graph is polled for new topics",
                                       floating_point_range=[FloatingPointRange(
                                           from_value=0.01, to_value=60.0)])
            self._diag_period = p("diagnostics_period", 1.0,
                                  "s; period of the mcap_recorder status on /diagnostics",
                                  floating_point_range=[FloatingPointRange(
                                      from_value=0.05, to_value=3600.0)])
            self._queue_depth = p("queue_depth", 5000, "keep-last depth of every recording "
                                  "subscription (absorbs bursts)",
                                  integer_range=[IntegerRange(from_value=1, to_value=1000000)])
            self._hidden = p("include_hidden_topics", False, "also record topics whose name "
                             "has a part starting with '_'")
            checks = [
                (self._compression in ("zstd", "lz4", "none"),
                 f"compression={self._compression!r} must be one of zstd, lz4, none"),
                (math.isfinite(self._max_duration) and self._max_duration >= 0.0,
                 f"max_bag_duration={self._max_duration} s must be >= 0"),
                (self._max_size == 0 or self._max_size >= 65536,
                 f"max_bag_size={self._max_size} bytes must be 0 or >= 65536"),
                (self._chunk_size >= 1024, f"chunk_size={self._chunk_size} must be >= 1024"),
                (self._flush_period > 0.0, f"flush_period={self._flush_period} must be > 0"),
                (self._queue_depth >= 1, f"queue_depth={self._queue_depth} must be >= 1"),
                ("/" not in self._bag_name and self._bag_name not in (".", ".."),
                 f"bag_name={self._bag_name!r} must be a plain directory name"),
            ]
            for ok, why in checks:
                if not ok:
                    raise ConfigError(why)
            out = os.path.abspath(os.path.expanduser(self._output_dir))
            if not os.path.isdir(out):
                raise ConfigError(f"output_dir={self._output_dir!r} does not exist or is not "
                                  "a directory")
            if not os.access(out, os.W_OK | os.X_OK):
                raise ConfigError(f"output_dir={self._output_dir!r} is not writable")
            self._output_dir = out

        # -- discovery (executor thread) -------------------------------------------------
        def _wanted(self, name: str) -> bool:
            if self._topics:
                return name in self._topics
            if not self._hidden and any(part.startswith("_") for part in name.split("/")):
                return False
            return True

        def _discover(self):
            if self.failed.is_set():
                return
            try:
                self._discover_once()
            except Exception as exc:  # noqa: BLE001 - a graph query failed: try again later
                self.get_logger().warn(f"graph poll failed: {type(exc).__name__}: {exc}")

        def _discover_once(self):
            new = []
            for name, types in self.get_topic_names_and_types():
                if name in self._known:
                    sub = self._known[name]
                    if sub is not None:
                        self._update_publishers(sub)
                    continue
                if not self._wanted(name):
                    continue
                if len(types) != 1:
                    self.get_logger().warn(f"{name}: not recorded, it has several types "
                                           f"{types}")
                    self._known[name] = None
                    continue
                infos = self.get_publishers_info_by_topic(name)
                if not infos:
                    continue   # no publisher yet: no QoS to adapt to
                type_name = types[0]
                try:
                    cls = import_message(type_name)
                    schema_text = self._defs.full_text(type_name)
                except (ImportError, AttributeError, SchemaError) as exc:
                    self.get_logger().error(f"{name}: not recorded, type {type_name} is not "
                                            f"available here: {exc}")
                    self._known[name] = None
                    continue
                offered = []
                for info in infos:
                    q = md.qos_to_dict(info.qos_profile)
                    if q not in offered:
                        offered.append(q)
                reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                               for i in infos)
                latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                              for i in infos)
                qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self._queue_depth,
                                 reliability=(ReliabilityPolicy.RELIABLE if reliable
                                              else ReliabilityPolicy.BEST_EFFORT),
                                 durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                             else DurabilityPolicy.VOLATILE))
                type_hash = infos[0].topic_type_hash
                type_hash = str(type_hash) if type_hash is not None else ""
                if not type_hash.startswith("RIHS01_"):
                    type_hash = self._defs.type_hash(type_name)
                sub = _Sub(name, type_name, cls, -1, qos)
                sub.publishers = tuple(sorted(bytes(i.endpoint_gid) for i in infos))
                sub.single_publisher = len(infos) == 1
                self._known[name] = sub
                new.append((sub, offered, type_hash, schema_text))
            if new:
                with self._pending_lock:
                    self._pending.extend(new)
                self._wake.trigger_guard_condition()

        def _update_publishers(self, sub: _Sub):
            """Commit or drop the sequence gaps seen since the last poll.

            The message info has no publisher id, so sequence numbers only mean something
            while exactly one publisher (the same one) was there from one poll to the next;
            otherwise the interleaved numbers of several publishers would look like gaps.
            """
            infos = self.get_publishers_info_by_topic(sub.name)
            gids = tuple(sorted(bytes(i.endpoint_gid) for i in infos))
            gaps, sub.seq_gaps = sub.seq_gaps, []
            steady = len(gids) == 1 and gids == sub.publishers
            if steady:
                sub.lost_seq += sum(gaps)
            if gids != sub.publishers:
                new = [md.qos_to_dict(i.qos_profile) for i in infos]
                with self._pending_lock:
                    self._pending.append((sub, new, None, None))
                sub.last_seq = 0   # start over with the new set of publishers
            sub.publishers = gids
            sub.single_publisher = len(gids) == 1

        # -- recording thread ------------------------------------------------------------
        def _apply_pending(self):
            with self._pending_lock:
                pending, self._pending = self._pending, []
            changed = False
            for sub, offered, type_hash, schema_text in pending:
                if schema_text is None:           # more publishers on a recorded topic
                    if sub.topic_id >= 0:
                        self.writer.add_qos(sub.topic_id, offered)
                    continue
                sub.topic_id = self.writer.add_topic(sub.name, sub.type, offered, type_hash,
                                                     schema_text)
                with self.handle:
                    sub.handle = _rclpy.Subscription(self.handle, sub.msg_class, sub.name,
                                                     sub.qos.get_c_qos_profile())
                self._subs.append(sub)
                changed = True
                self.get_logger().info(
                    f"recording {sub.name} [{sub.type}] "
                    f"({'reliable' if sub.qos.reliability == ReliabilityPolicy.RELIABLE else 'best effort'}"
                    f", {'transient local' if sub.qos.durability == DurabilityPolicy.TRANSIENT_LOCAL else 'volatile'})")
            return changed

        def _drain(self, sub: _Sub, limit: int) -> int:
            """Take and write up to ``limit`` queued messages of one subscription."""
            take = sub.handle.take_message
            cls = sub.msg_class
            write = self.writer.write
            tid = sub.topic_id
            stamps = sub.imu.pending if sub.imu is not None else None
            unpack = struct.unpack_from
            last = sub.last_seq
            single = sub.single_publisher
            n = 0
            while n < limit:
                r = take(cls, True)
                if r is None:
                    break
                data, info = r
                seq = info["publication_sequence_number"] or 0
                log_time = info["received_timestamp"] or time.time_ns()
                write(tid, log_time, data, info["source_timestamp"] or log_time, seq)
                if seq != last + 1:
                    if last == 0:
                        if sub.first_seq is None and single:
                            sub.first_seq = seq
                    elif seq > last + 1 and single:
                        sub.seq_gaps.append(seq - last - 1)
                last = seq
                if stamps is not None:
                    if data[1] == 1:
                        s, ns = unpack("<iI", data, 4)
                    else:
                        s, ns = unpack(">iI", data, 4)
                    stamps.append(s * 1_000_000_000 + ns)
                n += 1
            sub.last_seq = last
            sub.count += n
            return n

        def _record_loop(self):
            ws = None
            subs_by_ptr: dict[int, _Sub] = {}
            next_flush = time.monotonic() + self._flush_period
            next_checkpoint = time.monotonic() + self._checkpoint_period
            wait_ns = int(min(self._flush_period, 0.1) * 1e9)
            try:
                while not self._stop:
                    if self._pending and self._apply_pending():
                        ws = None
                    if ws is None:
                        ws = _rclpy.WaitSet(len(self._subs), 1, 0, 0, 0, 0, self.context.handle)
                        subs_by_ptr = {s.handle.pointer: s for s in self._subs}
                    ws.clear_entities()
                    for s in self._subs:
                        ws.add_subscription(s.handle)
                    ws.add_guard_condition(self._wake)
                    ws.wait(wait_ns)
                    for ptr in ws.get_ready_entities("subscription"):
                        sub = subs_by_ptr.get(ptr)
                        if sub is not None:
                            self._drain(sub, 2000)
                    now = time.monotonic()
                    if now >= next_flush:
                        next_flush = now + self._flush_period
                        self._periodic(now >= next_checkpoint)
                        if now >= next_checkpoint:
                            next_checkpoint = now + self._checkpoint_period
                # stopping: take what is still queued, then finish the bag
                if self._pending:
                    self._apply_pending()
                for _ in range(100):
                    if not sum(self._drain(s, 100000) for s in self._subs):
                        break
                self._analyze_stamps()
            except BagError as exc:
                self._write_error = str(exc)
                self.get_logger().error(f"recording stopped: {exc}")
                self.failed.set()
            except Exception as exc:  # noqa: BLE001 - report, keep the bag readable
                self._write_error = f"{type(exc).__name__}: {exc}"
                self.get_logger().error(f"recording thread failed: {self._write_error}")
                self.failed.set()

        def _periodic(self, checkpoint: bool):
            self._analyze_stamps()
            if self.writer.flush():
                self.get_logger().info(f"split: now writing {self.writer.current_file}")
            if checkpoint:
                self.writer.checkpoint()

        def _analyze_stamps(self):
            for s in self._subs:
                if s.imu is None:
                    continue
                new = s.imu.analyze()
                if new:
                    missing = sum(n for _, _, n in new)
                    self.get_logger().warn(
                        f"{s.name}: {missing} Imu samples missing in {len(new)} gap(s) of the "
                        f"header stamps (first after t={new[0][0]:.6f} s); "
                        f"{s.imu.missing} missing in total")

        # -- reporting -------------------------------------------------------------------
        def _loss(self) -> dict:
            out = {}
            for s in list(self._subs):
                entry = {"received": s.count, "lost_by_sequence": s.lost_seq}
                if s.first_seq and s.first_seq > 1:
                    entry["published_before_subscription"] = s.first_seq - 1
                if s.imu is not None:
                    entry["imu_stamps"] = s.imu.as_dict()
                out[s.name] = entry
            return out

        def _custom_data(self) -> dict[str, str]:
            loss = self._loss()
            imu_missing = sum(e["imu_stamps"]["missing"] for e in loss.values()
                              if "imu_stamps" in e)
            seq_lost = sum(e["lost_by_sequence"] for e in loss.values())
            data = {
                "caster_bench.recorder": NODE_NAME,
                "caster_bench.received": json.dumps({k: v["received"] for k, v in loss.items()},
                                                    sort_keys=True),
                "caster_bench.lost_by_sequence": str(seq_lost),
                "caster_bench.imu_missing": str(imu_missing),
                "caster_bench.loss": json.dumps(loss, sort_keys=True),
            }
            if self._write_error:
                data["caster_bench.error"] = self._write_error
            return data

        def _publish_diagnostics(self):
            loss = self._loss()
            imu_missing = sum(e["imu_stamps"]["missing"] for e in loss.values()
                              if "imu_stamps" in e)
            seq_lost = sum(e["lost_by_sequence"] for e in loss.values())
            st = DiagnosticStatus(name=NODE_NAME, hardware_id=self.get_fully_qualified_name())
            if self.failed.is_set() or self.writer.failed:
                st.level = DiagnosticStatus.ERROR
                st.message = f"not recording: {self._write_error or self.writer.error}"
            elif imu_missing or seq_lost:
                st.level = DiagnosticStatus.WARN
                st.message = (f"recording, LOST: {imu_missing} Imu samples (stamps), "
                              f"{seq_lost} messages (sequence numbers)")
            else:
                st.level = DiagnosticStatus.OK
                st.message = "recording, no loss seen"
            values = [("bag", self.bag_dir), ("file", self.writer.current_file),
                      ("messages", str(sum(v["received"] for v in loss.values()))),
                      ("bytes", str(self.writer.bytes_written)),
                      ("imu_missing", str(imu_missing)), ("lost_by_sequence", str(seq_lost))]
            for name, e in sorted(loss.items()):
                values.append((f"received {name}", str(e["received"])))
                if e["lost_by_sequence"]:
                    values.append((f"lost_by_sequence {name}", str(e["lost_by_sequence"])))
                if "imu_stamps" in e:
                    values.append((f"imu_missing {name}", str(e["imu_stamps"]["missing"])))
            st.values = [KeyValue(key=k, value=v) for k, v in values]
            arr = DiagnosticArray(status=[st])
            arr.header.stamp = self.get_clock().now().to_msg()
            self._diag_pub.publish(arr)

        # -- end -------------------------------------------------------------------------
        def finish(self) -> int:
            """Stop the recording thread and finish the bag; the exit status."""
            self._stop = True
            try:
                self._wake.trigger_guard_condition()
            except Exception:  # noqa: BLE001
                pass
            self._thread.join(timeout=30.0)
            for sub in list(self._subs):     # the sequence gaps since the last poll
                try:
                    self._update_publishers(sub)
                except Exception:  # noqa: BLE001 - graph gone: leave them uncommitted
                    pass
            log = self.get_logger()
            if self.writer.failed:
                log.error(f"bag {self.bag_dir} is incomplete: {self.writer.error}")
                print(f"{NODE_NAME}: error: {self.writer.error}", file=sys.stderr, flush=True)
                return 1
            try:
                self.writer.close()
            except BagError as exc:
                log.error(f"could not finish the bag {self.bag_dir}: {exc}")
                print(f"{NODE_NAME}: error: {exc}", file=sys.stderr, flush=True)
                return 1
            if self._write_error:
                print(f"{NODE_NAME}: error: {self._write_error}", file=sys.stderr, flush=True)
                return 1
            loss = self._loss()
            total = sum(v["received"] for v in loss.values())
            imu_missing = sum(e["imu_stamps"]["missing"] for e in loss.values()
                              if "imu_stamps" in e)
            seq_lost = sum(e["lost_by_sequence"] for e in loss.values())
            msg = (f"bag finished: {self.bag_dir}, {total} messages on {len(loss)} topics; "
                   f"lost: {imu_missing} Imu samples (stamps), {seq_lost} messages "
                   f"(sequence numbers)")
            (log.warn if imu_missing or seq_lost else log.info)(msg)
            print(f"{NODE_NAME}: {msg}", flush=True)
            for s in self._subs:
                if s.handle is not None:
                    s.handle.destroy_when_not_in_use()
            return 0

    return _RecorderNode


def RecorderNode():  # noqa: N802 - a factory that looks like the class
    global _NODE_CLASS
    if _NODE_CLASS is None:
        _NODE_CLASS = _lazy_node_class()
    return _NODE_CLASS()


_NODE_CLASS = None


if __name__ == "__main__":
    sys.exit(main())
